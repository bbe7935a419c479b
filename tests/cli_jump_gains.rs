//! `refspread jump-gains`.

use crate::util::{nums, refspread};

#[test]
fn jump_gains_json_has_sequences_a_vectors_and_the_shaping_of_5_26() {
    let v = refspread(&["jump-gains", "--json"]).ok().json();
    assert_eq!(v["tau"].as_f64(), Some(1.0));
    let seq = v["sequences"].as_array().unwrap();
    assert_eq!(seq.len(), 2);
    assert_eq!(seq[0]["modes"], serde_json::json!(["00", "01", "11"]));
    assert_eq!(seq[1]["modes"], serde_json::json!(["00", "10", "11"]));
    for s in seq {
        let g = s["G"].as_array().unwrap();
        assert_eq!(g.len(), 8);
        assert!(g.iter().all(|row| nums(row).len() == 8));
    }
    // (E.5) row 1: (1, 0.041, 0.0017, 0, ...).
    let row1 = nums(&seq[0]["G"][0]);
    assert!((row1[0] - 1.0).abs() < 1e-4 && (row1[1] - 0.041).abs() < 5e-4);
    for key in ["01<-00", "10<-00"] {
        assert_eq!(nums(&v["a"][key]).len(), 8, "{key}");
    }
    let shaping = nums(&v["shaping"]);
    let want = [0.0, 0.0, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0];
    for (s, w) in shaping.iter().zip(want) {
        assert!((s - w).abs() < 1e-9, "{shaping:?}");
    }
    let a1 = nums(&v["a"]["01<-00"]);
    let a2 = nums(&v["a"]["10<-00"]);
    for k in 0..8 {
        assert!((a1[k] - a2[k] - shaping[k]).abs() < 1e-12);
    }
}

#[test]
fn compare_thesis_prints_all_128_entries_with_verdicts() {
    let r = refspread(&["jump-gains", "--compare-thesis"]).ok();
    let rows: Vec<&str> = r
        .stdout
        .lines()
        .filter(|l| l.starts_with("| (E."))
        .collect();
    assert_eq!(rows.len(), 128);
    assert!(
        rows.iter().all(|l| !l.ends_with("| mismatch |")),
        "unexplained mismatch"
    );
    assert_eq!(
        rows.iter().filter(|l| l.contains("typo (ERRATA)")).count(),
        1
    );
    let unstated = rows
        .iter()
        .filter(|l| l.contains("unstated contact-phase"))
        .count();
    assert!(unstated > 0 && unstated <= 8, "{unstated}");
    assert!(
        r.stdout
            .contains("| matrix | row | col | printed | computed | difference | verdict |")
    );
}

#[test]
fn jump_gains_of_the_tripod_has_six_sequences_twelve_a_vectors_and_the_shaping_cones() {
    let v = refspread(&["jump-gains", "--scenario", "tripod", "--json"])
        .ok()
        .json();
    assert_eq!(v["system"], "tripod");
    let seq = v["sequences"].as_array().unwrap();
    assert_eq!(seq.len(), 6);
    assert_eq!(
        seq[0]["modes"],
        serde_json::json!(["000", "001", "011", "111"])
    );
    for s in seq {
        let g = s["G"].as_array().unwrap();
        assert_eq!(g.len(), 14);
        assert!(g.iter().all(|row| nums(row).len() == 14));
    }
    let a = v["a"].as_object().unwrap();
    assert_eq!(a.len(), 12);
    for key in [
        "001<-000", "010<-000", "100<-000", "011<-001", "111<-011", "111<-110",
    ] {
        assert_eq!(nums(&v["a"][key]).len(), 14, "{key}");
    }
    let cones = v["shaping"].as_array().unwrap();
    assert_eq!(cones.len(), 6);
    assert!(
        cones
            .iter()
            .all(|c| c["normals"].as_array().unwrap().len() == 3)
    );
    // The first normal of each cone compares its first foot with another:
    // a^{first} - a^{other}, from the a-vectors of the first step.
    let n0 = nums(&cones[0]["normals"][0]);
    let (a1, a2) = (nums(&v["a"]["001<-000"]), nums(&v["a"]["010<-000"]));
    for k in 0..14 {
        assert!((n0[k] - (a1[k] - a2[k])).abs() < 1e-12);
    }
    // tcase1 (the default direction, rolled): the selected sequence and its margin.
    let sel = &v["selection"];
    assert_eq!(sel["modes"].as_array().unwrap().len(), 4);
    assert!(sel["margin"].as_f64().unwrap() > 0.0);
    assert!(sel["min_margin"].as_f64().unwrap() <= sel["margin"].as_f64().unwrap());
}
