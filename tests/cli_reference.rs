//! `refspread reference`.

use crate::util::{nums, refspread};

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
