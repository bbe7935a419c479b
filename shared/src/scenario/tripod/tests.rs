use super::*;
use crate::scenario::{Scenario, SystemScenario};

/// The built-in TOML with `from` (which must occur) replaced by `to`.
fn edited(from: &str, to: &str) -> String {
    assert!(
        TRIPOD_TOML.contains(from),
        "test edit: {from:?} not in tripod.toml"
    );
    TRIPOD_TOML.replacen(from, to, 1)
}

/// Parses `text`, expects a refusal naming `key`, returns the display line.
fn refused(text: &str, key: &str) -> String {
    let err = TripodScenario::from_toml_str(text, "t.toml").expect_err("must be refused");
    let line = err.to_string();
    assert_eq!(err.key.as_deref(), Some(key), "wrong key: {line}");
    assert!(!line.contains('\n'), "multi-line error: {line:?}");
    assert!(
        line.starts_with(&format!("scenario t.toml: key {key}: ")),
        "{line}"
    );
    line
}

#[test]
fn builtin_tripod_is_the_file_of_tripod_md() {
    let s = TripodScenario::builtin();
    assert_eq!(
        (s.name.as_str(), s.system, s.gravity),
        ("tripod", "tripod", 9.81)
    );
    let b = s.body;
    assert_eq!((b.length, b.width, b.height, b.mass), (0.6, 0.4, 0.2, 2.0));
    // Box inertia m/12 (W^2 + l^2, L^2 + l^2, L^2 + W^2) and TRIPOD.md's feet.
    let want = [2.0 / 12.0 * 0.2, 2.0 / 12.0 * 0.4, 2.0 / 12.0 * 0.52];
    for (got, want) in b.inertia.iter().zip(want) {
        assert!((got - want).abs() < 1e-15, "{:?}", b.inertia);
    }
    assert_eq!(
        b.feet,
        [[-0.3, -0.2, -0.1], [-0.3, 0.2, -0.1], [0.3, 0.0, -0.1]]
    );
    let p = s.plank;
    assert_eq!((p.length, p.width, p.height, p.mass), (3.0, 1.0, 0.1, 1.5));
    assert_eq!((p.damping, p.stiffness), (500.0, 500.0));
    assert!((p.inertia[1] - 1.5 / 12.0 * (9.0 + 0.01)).abs() < 1e-15);
    let r = s.reference;
    assert_eq!((r.t0, r.tau, r.tf), (0.0, 1.0, 3.0));
    assert_eq!(
        r.start,
        Start {
            x: 0.8,
            y: 0.1,
            z: 2.0,
            alpha: 0.2,
            beta: 0.3,
            gamma: -0.2,
            phi: -0.2
        }
    );
    assert_eq!(
        (r.impact.x, r.impact.y, r.impact.alpha, r.impact.zdot),
        (0.8, 0.15, 0.1, -3.0)
    );
    assert_eq!((r.end.x, r.end.y, r.end.alpha), (2.4, -0.1, 0.3));
    assert!((r.end.phi_drop - std::f64::consts::FRAC_PI_6).abs() < 1e-15);
    let c = s.control;
    assert_eq!((c.rate_hz, c.free.kp, c.contact.kd), (1000.0, 0.0, 100.0));
    assert_eq!(c.unspecified, UnspecifiedStrategy::Feedforward);
    assert_eq!(s.perturbation.direction, TripodCase::TCase1.direction());
    assert_eq!(s.perturbation.eps, 0.01);
}

#[test]
fn cases_follow_the_table_of_tripod_md() {
    assert_eq!(TripodCase::TCase1.direction()[5], 0.2);
    assert_eq!(TripodCase::TCase2.direction()[4], 0.2);
    assert_eq!(
        TripodCase::TCase2
            .direction()
            .iter()
            .filter(|&&v| v != 0.0)
            .count(),
        1
    );
    assert_eq!(TripodCase::TCase3.direction()[11], 0.1);
    assert_eq!("tcase2".parse::<TripodCase>(), Ok(TripodCase::TCase2));
    let e = "case2".parse::<TripodCase>().unwrap_err().to_string();
    assert!(e.contains("tcase1, tcase2 or tcase3"), "{e}");
    let s = TripodScenario::builtin().with_case(TripodCase::TCase3);
    assert_eq!(s.perturbation.direction, TripodCase::TCase3.direction());
}

#[test]
fn canonical_json_parses_back_to_the_same_scenario() {
    let s = TripodScenario::builtin().with_case(TripodCase::TCase3);
    let json: serde_json::Value = serde_json::from_str(&s.canonical_json()).unwrap();
    let text = toml::to_string(&toml::Value::try_from(&json).unwrap()).unwrap();
    match SystemScenario::from_toml_str(&text, "round-trip").unwrap() {
        SystemScenario::Tripod(back) => {
            assert_eq!(*back, s);
            assert_eq!(back.hash64(), s.hash64());
        }
        other => panic!("{other:?}"),
    }
    assert_ne!(s.hash64(), TripodScenario::builtin().hash64());
}

#[test]
fn the_system_key_selects_the_parser_and_plank_block_files_stay_valid() {
    assert!(matches!(
        SystemScenario::load("tripod").unwrap(),
        SystemScenario::Tripod(_)
    ));
    let thesis = Scenario::builtin("thesis").unwrap();
    assert!(matches!(
        SystemScenario::load("thesis").unwrap(),
        SystemScenario::PlankBlock(ref s) if **s == thesis
    ));
    // `system = "plank-block"` is the default, spelt out.
    let explicit = format!("system = \"plank-block\"\n{}", crate::scenario::THESIS_TOML);
    assert_eq!(
        Scenario::from_toml_str(&explicit, "thesis").unwrap(),
        thesis
    );
    // A plank-block command given a tripod: one line naming `system`.
    let e = Scenario::load("tripod").unwrap_err();
    assert_eq!(e.key.as_deref(), Some("system"), "{e}");
    let e = SystemScenario::from_toml_str("system = \"quadruped\"", "q.toml").unwrap_err();
    assert_eq!(e.key.as_deref(), Some("system"));
    assert!(e.to_string().contains("\"plank-block\", \"tripod\""), "{e}");
}

#[test]
fn unknown_keys_and_wrong_shapes_name_the_key() {
    refused(
        &edited("mass = 2.0", "mass = 2.0\ncolour = 1"),
        "body.colour",
    );
    refused(
        &edited("mass = 2.0", "mass = 2.0\ninertia = [1, 2]"),
        "body.inertia",
    );
    refused(
        &edited(
            "mass = 2.0",
            "mass = 2.0\nfeet = [[0, 0, -0.1], [0.1, 0, -0.1]]",
        ),
        "body.feet",
    );
    refused(
        &edited(
            "mass = 2.0",
            "mass = 2.0\nfeet = [[0, 0, -0.1], [0.1, 0, -0.1], [0.1, \"a\", -0.1]]",
        ),
        "body.feet[2][1]",
    );
    refused(&edited("zdot = -3.0, ", ""), "reference.impact.zdot");
    refused(
        &edited(
            "direction = [0, 0, 0, 0, 0, 0.2, 0, 0,",
            "direction = [0, 0, 0, 0, 0, 0.2, 0,",
        ),
        "perturbation.direction",
    );
    refused(
        &edited(
            "system = \"tripod\"",
            "system = \"tripod\"\nmodel = \"ground\"",
        ),
        "model",
    );
}

#[test]
fn feet_that_are_duplicate_collinear_or_off_the_bottom_are_refused() {
    let feet = |f: &str| edited("mass = 2.0", &format!("mass = 2.0\nfeet = {f}"));
    let line = refused(
        &feet("[[-0.3, -0.2, -0.1], [-0.3, -0.2, -0.1], [0.3, 0.0, -0.1]]"),
        "body.feet[1]",
    );
    assert!(line.contains("same point"), "{line}");
    let line = refused(
        &feet("[[-0.3, 0.0, -0.1], [0.0, 0.0, -0.1], [0.3, 0.0, -0.1]]"),
        "body.feet",
    );
    assert!(line.contains("collinear"), "{line}");
    let line = refused(
        &feet("[[-0.3, -0.2, -0.1], [-0.3, 0.2, 0.0], [0.3, 0.0, -0.1]]"),
        "body.feet[1]",
    );
    assert!(line.contains("bottom face"), "{line}");
    refused(
        &feet("[[-0.3, -0.2, -0.1], [-0.3, 0.25, -0.1], [0.3, 0.0, -0.1]]"),
        "body.feet[1]",
    );
    // Any three non-collinear points of the bottom face are fine.
    let ok = TripodScenario::from_toml_str(
        &feet("[[-0.2, -0.1, -0.1], [-0.1, 0.2, -0.1], [0.3, -0.2, -0.1]]"),
        "t.toml",
    )
    .unwrap();
    assert_eq!(ok.body.feet[2], [0.3, -0.2, -0.1]);
}

#[test]
fn poses_with_a_foot_off_the_plank_are_refused() {
    // Landing at x = 2.8: foot 3 at x = 2.8 + 0.3 cos(0.1) > 3.
    let line = refused(
        &edited("impact = { x = 0.8,", "impact = { x = 2.8,"),
        "reference.impact.x",
    );
    assert!(
        line.contains("foot 3 is off the plank") && line.contains("lands"),
        "{line}"
    );
    let line = refused(
        &edited("y = 0.15, alpha = 0.1", "y = 0.45, alpha = 0.1"),
        "reference.impact.y",
    );
    assert!(line.contains("foot 2"), "{line}");
    refused(
        &edited("end    = { x = 2.4,", "end    = { x = 0.1,"),
        "reference.end.x",
    );
    refused(
        &edited("y = -0.1, alpha = 0.3", "y = -0.4, alpha = 0.3"),
        "reference.end.y",
    );
}

#[test]
fn non_physical_values_are_refused() {
    refused(&edited("mass = 2.0", "mass = -2.0"), "body.mass");
    refused(
        &edited("mass = 2.0", "mass = 2.0\ninertia = [0.01, 0.01, 0.05]"),
        "body.inertia",
    );
    refused(
        &edited("mass = 2.0", "mass = 2.0\ninertia = [0.01, 0.0, 0.01]"),
        "body.inertia[1]",
    );
    refused(&edited("tau = 1.0", "tau = 4.0"), "reference.tf");
    refused(&edited("z = 2.0", "z = 0.1"), "reference.start.z");
    refused(&edited("beta = 0.3", "beta = 1.6"), "reference.start.beta");
    let line = refused(
        &edited(
            "zdot = -3.0, alphadot = 0.0, betadot = 0.0",
            "zdot = -3.0, alphadot = 0.0, betadot = 20.0",
        ),
        "reference.impact.zdot",
    );
    assert!(line.contains("foot 1"), "{line}");
    refused(
        &edited("rate_hz = 1000.0", "rate_hz = 0.0"),
        "control.rate_hz",
    );
    refused(&edited("kp = 100.0", "kp = -1.0"), "control.contact.kp");
    refused(&edited("eps = 0.01", "eps = -0.01"), "perturbation.eps");
    refused(
        &edited("[0, 0, 0, 0, 0, 0.2,", "[0, 0, 0, 0, 0, nan,"),
        "perturbation.direction[5]",
    );
}
