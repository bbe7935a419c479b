use proptest::prelude::*;

use super::*;

fn thesis() -> Scenario {
    Scenario::builtin("thesis").expect("built-in thesis parses")
}

/// The thesis TOML with `from` (which must occur) replaced by `to`.
fn edited(from: &str, to: &str) -> String {
    assert!(
        THESIS_TOML.contains(from),
        "test edit: {from:?} not in thesis.toml"
    );
    THESIS_TOML.replacen(from, to, 1)
}

/// Parses `text`, expects a refusal naming `key`, returns the display line.
fn refused(text: &str, key: Option<&str>) -> String {
    let err = Scenario::from_toml_str(text, "t.toml").expect_err("must be refused");
    assert_eq!(err.key.as_deref(), key, "wrong key for error: {err}");
    let line = err.to_string();
    assert!(!line.contains('\n'), "multi-line error: {line:?}");
    assert!(line.starts_with("scenario t.toml: "), "{line}");
    if let Some(k) = key {
        assert!(line.contains(&format!("key {k}: ")), "{line}");
    }
    line
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

#[test]
fn builtin_thesis_is_tables_5_1_to_5_3() {
    let s = thesis();
    assert_eq!(s.name, "thesis");
    assert_eq!(s.gravity, 9.81);
    assert_eq!(s.model, ModelVariant::PlankBlock);
    // Table 5.1
    assert_eq!(
        (s.block.length, s.block.height, s.block.mass),
        (0.6, 0.2, 2.0)
    );
    // Table 5.2
    let p = s.plank;
    assert_eq!((p.length, p.height, p.mass), (3.0, 0.1, 1.5));
    assert_eq!((p.damping, p.stiffness), (500.0, 500.0));
    // Table 5.3
    let r = s.reference;
    assert_eq!((r.t0, r.tau, r.tf), (0.0, 1.0, 3.0));
    assert_eq!(
        r.start,
        Start {
            x: 0.8,
            y: 2.0,
            theta: 0.3,
            phi: -0.2
        }
    );
    assert_eq!(
        r.impact,
        Impact {
            x: 0.8,
            xdot: 0.0,
            ydot: -3.0,
            thetadot: 0.0
        }
    );
    assert_eq!(r.end.x, 2.6);
    assert!(close(r.end.phi_drop, std::f64::consts::FRAC_PI_6));
    // Control and perturbation defaults.
    let c = s.control;
    assert_eq!(c.rate_hz, 1000.0);
    assert_eq!(c.free, Gains { kp: 0.0, kd: 0.0 });
    assert_eq!(c.contact, Gains { kp: 40.0, kd: 40.0 });
    assert_eq!(c.unspecified, UnspecifiedStrategy::Feedforward);
    assert_eq!(c.contact_mapping, ContactMapping::Corrected);
    assert_eq!(
        s.perturbation.direction,
        [0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0]
    );
    assert_eq!(s.perturbation.eps, 0.01);
}

#[test]
fn default_inertias() {
    let s = thesis();
    assert!(
        close(s.block.inertia, 0.066_666_666_666_7),
        "{}",
        s.block.inertia
    );
    assert!(close(s.block.inertia, 2.0 / 12.0 * (0.04 + 0.36)));
    assert!(close(s.plank.inertia, 1.126_25), "{}", s.plank.inertia);
}

#[test]
fn embedded_file_is_the_contract_block() {
    // The contract's TOML block, if the shared docs are present.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/SCENARIO.md");
    let Ok(doc) = std::fs::read_to_string(path) else {
        return;
    };
    let block: String = doc
        .split("```toml\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .unwrap_or_default()
        .to_owned();
    assert_eq!(block, THESIS_TOML);
}

#[test]
fn builtins_and_load() {
    assert_eq!(Scenario::builtin_names(), &["thesis", "ground"]);
    for name in Scenario::builtin_names() {
        let s = Scenario::builtin(name).expect("built-in parses");
        assert_eq!(Scenario::load(name).expect("load built-in"), s);
        assert_eq!(&s.name, name);
    }
    let g = Scenario::builtin("ground").unwrap();
    assert_eq!(g.model, ModelVariant::Ground);
    assert_eq!(
        Scenario {
            name: "thesis".into(),
            model: ModelVariant::PlankBlock,
            ..g
        },
        thesis()
    );
    assert_eq!(Scenario::builtin("nope"), None);
}

#[test]
fn load_missing_file_names_path_and_builtins() {
    let err = Scenario::load("/nonexistent/dir/foo.toml").unwrap_err();
    let line = err.to_string();
    assert_eq!(err.key, None);
    assert!(line.contains("/nonexistent/dir/foo.toml"), "{line}");
    assert!(line.contains("thesis") && line.contains("ground"), "{line}");
}

#[test]
fn load_file_uses_stem_as_default_name() {
    let dir = std::env::temp_dir().join(format!("refspread-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("my_case.toml");
    std::fs::write(&path, edited("name = \"thesis\"\n", "")).unwrap();
    let s = Scenario::load(path.to_str().unwrap()).unwrap();
    assert_eq!(s.name, "my_case");
    assert_eq!(
        Scenario {
            name: "thesis".into(),
            ..s
        },
        thesis()
    );
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, edited("mass = 2.0", "mass = -1")).unwrap();
    let err = Scenario::load(bad.to_str().unwrap()).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "scenario {}: key block.mass: must be > 0 (got -1)",
            bad.display()
        )
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_key_uncommented_parses() {
    let full = THESIS_TOML
        .replace("# inertia = 0.0666666666667", "inertia = 0.07")
        .replace("# inertia = 1.12625", "inertia = 1.2")
        .replace("gravity = 9.81 ", "model = \"ground\"\ngravity = 9.81 ")
        .replace(
            "unspecified = \"feedforward\"",
            "unspecified = \"hold-feedback\"\ncontact_mapping = \"printed\"",
        );
    let s = Scenario::from_toml_str(&full, "full.toml").unwrap();
    assert_eq!(s.block.inertia, 0.07);
    assert_eq!(s.plank.inertia, 1.2);
    assert_eq!(s.model, ModelVariant::Ground);
    assert_eq!(s.control.unspecified, UnspecifiedStrategy::HoldFeedback);
    assert_eq!(s.control.contact_mapping, ContactMapping::Printed);
    assert_eq!(s.name, "thesis");
}

#[test]
fn minimal_file_takes_defaults() {
    let minimal = r#"
[block]
length = 0.6
height = 0.2
mass = 2
[plank]
length = 3
height = 0.1
mass = 1.5
damping = 500
stiffness = 500
[reference]
t0 = 0
tau = 1
tf = 3
[reference.start]
x = 0.8
y = 2
theta = 0.3
phi = -0.2
[reference.impact]
x = 0.8
xdot = 0
ydot = -3
thetadot = 0
[reference.end]
x = 2.6
phi_drop = 0.5235987755982988
"#;
    let s = Scenario::from_toml_str(minimal, "dir/thesis.toml").unwrap();
    assert_eq!(s, thesis());
    assert_eq!(s.hash64(), thesis().hash64());
}

#[test]
fn partial_control_and_perturbation_tables() {
    let text = format!(
        "{}\n",
        edited("contact = { kp = 40.0, kd = 40.0 }", "contact = { kd = 7 }")
            .replace("eps = 0.01\n", "")
    );
    let s = Scenario::from_toml_str(&text, "t.toml").unwrap();
    assert_eq!(s.control.contact, Gains { kp: 40.0, kd: 7.0 });
    assert_eq!(s.perturbation.eps, 0.01);
}

#[test]
fn unknown_keys_are_refused_with_dotted_path() {
    let line = refused(&format!("colour = 1\n{THESIS_TOML}"), Some("colour"));
    assert!(line.contains("unknown key `colour`"), "{line}");
    let line = refused(
        &edited("mass = 2.0", "mass = 2.0\ncolour = \"red\""),
        Some("block.colour"),
    );
    assert!(line.contains("unknown key `block.colour`"), "{line}");
    let line = refused(
        &edited("theta = 0.3, phi", "theta = 0.3, z = 1, phi"),
        Some("reference.start.z"),
    );
    assert!(line.contains("unknown key `reference.start.z`"), "{line}");
    refused(
        &edited("{ kp = 0.0,", "{ ki = 1, kp = 0.0,"),
        Some("control.free.ki"),
    );
    refused(&format!("{THESIS_TOML}[extra]\na = 1\n"), Some("extra"));
    // A misspelt required key is reported as unknown, not as missing.
    refused(&edited("mass = 2.0", "mas = 2.0"), Some("block.mas"));
    // Quoted keys stay on one line.
    refused(
        &edited("mass = 2.0", "mass = 2.0\n\"a\\nb\" = 1"),
        Some("block.\"a\\nb\""),
    );
}

#[test]
fn missing_required_keys_are_refused() {
    let line = refused(&edited("mass = 2.0 ", "# mass = 2.0 "), Some("block.mass"));
    assert!(line.contains("missing required key `block.mass`"), "{line}");
    refused(&edited("damping = 500.0", ""), Some("plank.damping"));
    refused(&edited("tau = 1.0", ""), Some("reference.tau"));
    refused(&edited(", phi = -0.2", ""), Some("reference.start.phi"));
    refused(
        &edited("end    = { x = 2.6, phi_drop = 0.5235987755982988 }", ""),
        Some("reference.end"),
    );
    let line = refused(&edited("[block]", "[blocks]"), Some("blocks"));
    assert!(line.contains("unknown key"), "{line}");
    let no_plank = THESIS_TOML.split("[plank]").next().unwrap().to_owned()
        + &THESIS_TOML[THESIS_TOML.find("[reference]").unwrap()..];
    let line = refused(&no_plank, Some("plank"));
    assert!(line.contains("missing required table `[plank]`"), "{line}");
}

#[test]
fn wrong_types_are_refused() {
    refused(&edited("mass = 2.0", "mass = \"2.0\""), Some("block.mass"));
    refused(
        &edited("start  = {", "start  = 3 #"),
        Some("reference.start"),
    );
    refused(&edited("name = \"thesis\"", "name = 3"), Some("name"));
    refused(
        &edited("[0.0, 0.0, 0.3,", "[0.0, 0.3,"),
        Some("perturbation.direction"),
    );
    refused(
        &edited("[0.0, 0.0, 0.3,", "[0.0, true, 0.3,"),
        Some("perturbation.direction[1]"),
    );
}

#[test]
fn non_physical_values_are_refused() {
    let line = refused(&edited("mass = 2.0", "mass = -1"), Some("block.mass"));
    assert_eq!(
        line,
        "scenario t.toml: key block.mass: must be > 0 (got -1)"
    );
    let line = refused(&edited("mass = 1.5", "mass = nan"), Some("plank.mass"));
    assert!(line.contains("finite"), "{line}");
    refused(&edited("gravity = 9.81", "gravity = -inf"), Some("gravity"));
    refused(
        &edited("damping = 500.0", "damping = -0.1"),
        Some("plank.damping"),
    );
    refused(
        &edited("# inertia = 1.12625", "inertia = 0"),
        Some("plank.inertia"),
    );
    refused(&edited("tf = 3.0", "tf = 1.0"), Some("reference.tf"));
    refused(&edited("tau = 1.0", "tau = 5.0"), Some("reference.tf"));
    refused(&edited("t0 = 0.0", "t0 = 1.0"), Some("reference.tau"));
    let line = refused(&edited("y = 2.0", "y = 0.15"), Some("reference.start.y"));
    assert!(line.contains("above the plank"), "{line}");
    let line = refused(
        &edited("impact = { x = 0.8", "impact = { x = 2.9"),
        Some("reference.impact.x"),
    );
    assert!(line.contains("[0.3, 2.7]"), "{line}");
    refused(
        &edited("end    = { x = 2.6", "end    = { x = 0.1"),
        Some("reference.end.x"),
    );
    refused(
        &edited("ydot = -3.0", "ydot = 0.0"),
        Some("reference.impact.ydot"),
    );
    refused(
        &edited("theta = 0.3", "theta = 1.6"),
        Some("reference.start.theta"),
    );
    refused(
        &edited("phi = -0.2", "phi = -1.6"),
        Some("reference.start.phi"),
    );
    refused(
        &edited("phi_drop = 0.5235987755982988", "phi_drop = inf"),
        Some("reference.end.phi_drop"),
    );
    refused(
        &edited("rate_hz = 1000.0", "rate_hz = 0.5"),
        Some("control.rate_hz"),
    );
    refused(
        &edited("rate_hz = 1000.0", "rate_hz = 2e6"),
        Some("control.rate_hz"),
    );
    refused(
        &edited("kp = 40.0", "kp = -40.0"),
        Some("control.contact.kp"),
    );
    refused(
        &edited("eps = 0.01", "eps = -0.01"),
        Some("perturbation.eps"),
    );
    refused(
        &edited("0.0, 0.0, 0.0, 0.0]", "0.0, 0.0, 0.0, nan]"),
        Some("perturbation.direction[7]"),
    );
    refused(
        &edited("length = 3.0", "length = 0.5"),
        Some("plank.length"),
    );
    refused(&edited("name = \"thesis\"", "name = \" \""), Some("name"));
}

#[test]
fn bad_enum_strings_are_refused() {
    let line = refused(
        &edited("\"feedforward\"", "\"feed-forward\""),
        Some("control.unspecified"),
    );
    assert!(line.contains("\"hold-feedback\""), "{line}");
    refused(&format!("model = \"plank\"\n{THESIS_TOML}"), Some("model"));
    refused(
        &edited("unspecified", "contact_mapping = \"fixed\"\nunspecified"),
        Some("control.contact_mapping"),
    );
}

#[test]
fn syntax_errors_name_line_and_column() {
    let err = Scenario::from_toml_str(&edited("mass = 2.0", "mass = = 2.0"), "t.toml").unwrap_err();
    assert_eq!(err.key, None);
    let line = err.to_string();
    assert!(line.contains("line 7, column"), "{line}");
    assert!(!line.contains('\n'), "{line:?}");
    let err = Scenario::from_toml_str("a = 1\na = 2\n", "t.toml").unwrap_err();
    assert!(err.to_string().contains("line 2"), "{err}");
}

#[test]
fn cases() {
    for case in Case::ALL {
        assert_eq!(case.to_string().parse::<Case>(), Ok(case));
        assert_eq!(
            thesis().with_case(case).perturbation.direction,
            case.direction()
        );
    }
    assert_eq!(Case::Case1.direction(), thesis().perturbation.direction);
    assert_eq!(
        Case::Case2.direction(),
        [
            -0.0216, -0.1384, -0.1538, -0.1551, -0.0166, -0.0473, -0.1074, -0.0929
        ]
    );
    assert_eq!(
        Case::Case3.direction(),
        [0.1, 0.2, 0.3, 0.0, 0.05, 0.1, 0.2, 0.0]
    );
    assert!("case4".parse::<Case>().is_err());
    assert!("Case1".parse::<Case>().is_err());
    let s = thesis().with_case(Case::Case3);
    assert_eq!(s.perturbation.eps, 0.01);
}

#[test]
fn fnv_reference_values() {
    assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
    assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
}

#[test]
fn hash_is_stable_and_sensitive() {
    let s = thesis();
    assert_eq!(s.hash64(), thesis().hash64());
    assert_eq!(s.canonical_json(), thesis().canonical_json());
    assert!(s.canonical_json().contains("\"model\":\"plank-block\""));
    assert!(
        s.canonical_json()
            .contains("\"unspecified\":\"feedforward\"")
    );
    let mut changed = s.clone();
    changed.plank.stiffness = 501.0;
    assert_ne!(changed.hash64(), s.hash64());
    assert_ne!(s.clone().with_case(Case::Case2).hash64(), s.hash64());
    assert_ne!(Scenario::builtin("ground").unwrap().hash64(), s.hash64());
    let edited_file =
        Scenario::from_toml_str(&edited("eps = 0.01", "eps = 0.02"), "thesis").unwrap();
    assert_ne!(edited_file.hash64(), s.hash64());
    // -0.0 is normalised, so it hashes like 0.0.
    let neg_zero = Scenario::from_toml_str(&edited("t0 = 0.0", "t0 = -0.0"), "thesis").unwrap();
    assert_eq!(neg_zero.hash64(), s.hash64());
    // Pinned: the canonical form must not drift silently (cached bundles
    // are named by it). Update deliberately if the format changes.
    assert_eq!(
        s.canonical_json(),
        concat!(
            r#"{"name":"thesis","gravity":9.81,"model":"plank-block","#,
            r#""block":{"length":0.6,"height":0.2,"mass":2.0,"inertia":0.06666666666666667},"#,
            r#""plank":{"length":3.0,"height":0.1,"mass":1.5,"damping":500.0,"stiffness":500.0,"inertia":1.12625},"#,
            r#""reference":{"t0":0.0,"tau":1.0,"tf":3.0,"start":{"x":0.8,"y":2.0,"theta":0.3,"phi":-0.2},"#,
            r#""impact":{"x":0.8,"xdot":0.0,"ydot":-3.0,"thetadot":0.0},"#,
            r#""end":{"x":2.6,"phi_drop":0.5235987755982988}},"#,
            r#""control":{"rate_hz":1000.0,"free":{"kp":0.0,"kd":0.0},"contact":{"kp":40.0,"kd":40.0},"#,
            r#""unspecified":"feedforward","contact_mapping":"corrected"},"#,
            r#""perturbation":{"direction":[0.0,0.0,0.3,0.0,0.0,0.0,0.0,0.0],"eps":0.01}}"#
        )
    );
}

/// Replacement values for numbers in the mutation test.
fn replacement() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_owned()),
        Just("-nan".to_owned()),
        Just("inf".to_owned()),
        Just("-inf".to_owned()),
        Just("-1".to_owned()),
        Just("0".to_owned()),
        Just("-0.0".to_owned()),
        Just("1e308".to_owned()),
        Just("-1e308".to_owned()),
        Just("9223372036854775807".to_owned()),
        Just("\"x\"".to_owned()),
        Just("true".to_owned()),
        Just("[1, 2]".to_owned()),
        Just("{ a = 1 }".to_owned()),
        Just("".to_owned()),
        any::<f64>().prop_map(|x| format!("{x:?}")),
        (-10.0..10.0f64).prop_map(|x| format!("{x}")),
    ]
}

/// Byte ranges of the numeric literals of `text`.
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = bytes[i].is_ascii_digit()
            || (bytes[i] == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
        let after_ident = i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_');
        if starts && !after_ident {
            let start = i;
            i += 1;
            while i < bytes.len()
                && (bytes[i].is_ascii_digit()
                    || matches!(bytes[i], b'.' | b'e' | b'E' | b'-' | b'+'))
            {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

#[derive(Debug, Clone)]
enum Mutation {
    DeleteLine(usize),
    ReplaceNumber(usize, String),
    DuplicateLine(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::DeleteLine),
        (any::<usize>(), replacement()).prop_map(|(i, v)| Mutation::ReplaceNumber(i, v)),
        any::<usize>().prop_map(Mutation::DuplicateLine),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    match m {
        Mutation::DeleteLine(i) | Mutation::DuplicateLine(i) => {
            let mut lines: Vec<&str> = text.lines().collect();
            if lines.is_empty() {
                return String::new();
            }
            let k = i % lines.len();
            if matches!(m, Mutation::DeleteLine(_)) {
                lines.remove(k);
            } else {
                lines.insert(k, lines[k]);
            }
            lines.join("\n")
        }
        Mutation::ReplaceNumber(i, v) => {
            let spans = number_spans(text);
            if spans.is_empty() {
                return text.to_owned();
            }
            let (a, b) = spans[i % spans.len()];
            format!("{}{v}{}", &text[..a], &text[b..])
        }
    }
}

#[test]
fn number_spans_find_the_thesis_numbers() {
    let spans = number_spans("a = 1.5\nb = { x = -3.0, y2 = 4e-3 }");
    assert_eq!(spans, vec![(4, 7), (18, 22), (29, 33)]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn arbitrary_text_never_panics(text in any::<String>()) {
        let _ = Scenario::from_toml_str(&text, "fuzz.toml");
    }

    #[test]
    fn tomlish_text_never_panics(text in "[\\[\\]{}=,.\"'a-z0-9 \n#-]{0,200}") {
        let _ = Scenario::from_toml_str(&text, "fuzz.toml");
    }

    #[test]
    fn mutated_thesis_never_panics(mutations in prop::collection::vec(mutation(), 1..6)) {
        let text = mutations.iter().fold(THESIS_TOML.to_owned(), |t, m| apply(&t, m));
        match Scenario::from_toml_str(&text, "fuzz.toml") {
            Ok(s) => {
                // Accepted scenarios are fully valid and hash deterministically.
                prop_assert!(s.gravity.is_finite() && s.block.mass > 0.0);
                prop_assert_eq!(s.hash64(), s.clone().hash64());
            }
            Err(e) => {
                let line = e.to_string();
                prop_assert!(!line.contains('\n'));
                prop_assert!(line.starts_with("scenario fuzz.toml: "));
            }
        }
    }
}
