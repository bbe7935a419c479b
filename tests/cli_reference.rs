//! `refspread reference`.

use crate::util::{nums, refspread, scratch, tripod_file};

#[test]
fn reference_json_has_every_key_and_psi_from_the_models_mass_matrix() {
    let v = refspread(&["reference", "--json"]).ok().json();
    assert_eq!(v["tau"].as_f64(), Some(1.0));
    for (key, n) in [
        ("pre", 8),
        ("post", 8),
        ("mu_pre", 3),
        ("mu_post", 3),
        ("psi_gradient", 8),
    ] {
        assert_eq!(nums(&v[key]).len(), n, "{key}");
    }
    let psi = v["psi"].as_f64().unwrap();
    assert!((psi - 1.941).abs() < 1e-3, "psi = {psi}");
    assert!(psi > std::f64::consts::FRAC_PI_2);
    let pre = nums(&v["pre"]);
    // Table 5.3 at tau-: x_l = 0.8, y_l = (l_P + l_B)/2 = 0.15, ydot_l = -3.
    assert!(
        (pre[0] - 0.8).abs() < 1e-9 && (pre[1] - 0.15).abs() < 1e-9 && (pre[5] + 3.0).abs() < 1e-9
    );
    assert_eq!(v["phi_tau"].as_f64(), Some(pre[3]));
    assert_eq!(v["phidot_tau"].as_f64(), Some(pre[7]));
    // After the simultaneous impact both corners rest: ydot_l = thetadot_l = 0.
    let post = nums(&v["post"]);
    assert!(post[5].abs() < 1e-9 && post[6].abs() < 1e-9);
}

#[test]
fn reference_text_explains_the_thesis_psi() {
    let r = refspread(&["reference"]).ok();
    assert!(r.stdout.contains("1.9414"), "{}", r.stdout);
    assert!(r.stdout.contains("1.9843"));
    assert!(r.stdout.contains("counted twice"));
}

#[test]
fn reference_of_the_tripod_reports_the_three_impulses_and_the_smallest_contact_force() {
    let v = refspread(&["reference", "--scenario", "tripod", "--json"])
        .ok()
        .json();
    assert_eq!(v["tau"].as_f64(), Some(1.0));
    assert_eq!(v["system"], "tripod");
    for (key, n) in [
        ("pre", 14),
        ("post", 14),
        ("mu_pre", 6),
        ("mu_post", 6),
        ("impulses", 3),
    ] {
        assert_eq!(nums(&v[key]).len(), n, "{key}");
    }
    let pre = nums(&v["pre"]);
    // Landing flat at (x, y, alpha) = (0.8, 0.15, 0.1), z_l = (l_P + l_B)/2, zdot = -3.
    for (k, want) in [
        (0, 0.8),
        (1, 0.15),
        (2, 0.15),
        (3, 0.1),
        (4, 0.0),
        (5, 0.0),
        (9, -3.0),
    ] {
        assert!((pre[k] - want).abs() < 1e-9, "pre[{k}] = {}", pre[k]);
    }
    let post = nums(&v["post"]);
    assert!(post[9].abs() < 1e-9 && post[11].abs() < 1e-9 && post[12].abs() < 1e-9);
    assert!(nums(&v["impulses"]).iter().all(|&p| p > 0.0));
    assert!(v["min_contact_force"].as_f64().unwrap() > 0.0);
    assert_eq!(v["phi_tau"].as_f64(), Some(pre[6]));
    assert_eq!(v["phidot_tau"].as_f64(), Some(pre[13]));
}

#[test]
fn bad_tripod_scenarios_are_refused_in_one_line_naming_the_key() {
    let dir = scratch("tripod-refusals");
    let collinear = tripod_file(
        &dir,
        "collinear",
        &[(
            "# feet",
            "feet = [[-0.3, 0.0, -0.1], [0.0, 0.0, -0.1], [0.3, 0.0, -0.1]]",
        )],
    );
    refspread(&["reference", "--scenario", &collinear]).refused(&["key body.feet:", "collinear"]);
    let floating = tripod_file(
        &dir,
        "floating",
        &[(
            "# feet",
            "feet = [[-0.3, -0.2, -0.1], [-0.3, 0.2, -0.05], [0.3, 0.0, -0.1]]",
        )],
    );
    refspread(&["reference", "--scenario", &floating])
        .refused(&["key body.feet[1]:", "bottom face"]);
    let off = tripod_file(
        &dir,
        "off",
        &[(
            "impact",
            "impact = { x = 2.8, y = 0.15, alpha = 0.1, xdot = 0.0, ydot = 0.0, zdot = -3.0, alphadot = 0.0, betadot = 0.0, gammadot = 0.0 }",
        )],
    );
    refspread(&["reference", "--scenario", &off])
        .refused(&["key reference.impact.x:", "foot 3 is off the plank"]);
    let pulling = tripod_file(
        &dir,
        "pulling",
        &[
            ("tf =", "tf = 1.4"),
            (
                "end",
                "end    = { x = 2.4, y = -0.1, alpha = 0.3, phi_drop = -0.3 }",
            ),
        ],
    );
    refspread(&["reference", "--scenario", &pulling])
        .refused(&["turns negative at t = 1.065", "reference.end"]);
    // Every command the registry lists as plank-block only (the lists the
    // plank-block-only refusal prints) refuses the tripod naming `system`;
    // every command it lists as generic gets past the system check (probed
    // with one bad flag it checks after loading the scenario).
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    let refusal = refspread(&["compare-timestep", "--scenario", "tripod"])
        .refused(&["key system:", "plank-block state"])
        .stderr;
    let names = |l: &[&str]| -> Vec<String> { l.iter().map(|s| s.to_string()).collect() };
    let (exist, missing) = (
        names(refspread::scenario::GENERIC_COMMANDS),
        names(refspread::scenario::PLANK_BLOCK_ONLY_COMMANDS),
    );
    let probes: Vec<(&str, Vec<&str>)> = vec![
        (
            "reference",
            vec!["reference", "--scenario", "tripod", "--json"],
        ),
        (
            "jump-gains",
            vec!["jump-gains", "--scenario", "tripod", "--json"],
        ),
        (
            "simulate",
            vec!["simulate", "--scenario", "tripod", "--eps", "-1"],
        ),
        (
            "sweep",
            vec![
                "sweep",
                "--scenario",
                "tripod",
                "--case",
                "tcase1",
                "--eps-range",
                "0.01:0.1:2",
                "--times",
                "9",
                "--out",
                out,
            ],
        ),
        (
            "reproduce",
            vec![
                "reproduce",
                "--scenario",
                "tripod",
                "--out",
                out,
                "--only",
                "5.10",
            ],
        ),
        (
            "compare-timestep",
            vec!["compare-timestep", "--scenario", "tripod"],
        ),
        (
            "run",
            vec!["run", "--scenario", "tripod", "--case", "case1"],
        ),
        (
            "prepare",
            vec!["prepare", "--scenario", "tripod", "--case", "case1"],
        ),
        (
            "latency",
            vec!["latency", "--scenario", "tripod", "--case", "case1"],
        ),
        (
            "soak",
            vec!["soak", "--scenario", "tripod", "--case", "case1"],
        ),
        (
            "timing",
            vec![
                "timing",
                "--scenario",
                "tripod",
                "--case",
                "tcase1",
                "--eps",
                "-1",
            ],
        ),
        ("replay", vec!["replay", "--from", out]),
    ];
    for name in exist.iter().chain(&missing) {
        assert!(probes.iter().any(|(p, _)| p == name), "{name} has no probe");
    }
    for (name, args) in &probes {
        let r = refspread(args);
        let system_refused = r.code == 2 && r.stderr.contains("key system:");
        if missing.iter().any(|m| m == name) {
            assert!(system_refused, "{name} is listed as missing: {}", r.stderr);
        } else {
            assert!(
                exist.iter().any(|e| e == name),
                "{name} is in neither list: {refusal}"
            );
            assert!(
                !system_refused,
                "{name} is listed as existing: {}",
                r.stderr
            );
        }
    }
}
