//! `refspread sweep` on a tiny range.

use crate::util::{refspread, scratch};

#[test]
fn sweep_writes_csv_and_png_and_reports_the_breakdown() {
    let dir = scratch("sweep");
    let d = dir.to_str().unwrap();
    let r = refspread(&[
        "sweep",
        "--case",
        "case1",
        "--eps-range",
        "1e-3:1e-1:3",
        "--out",
        d,
    ])
    .ok();
    assert!(r.stdout.contains("exceeds 10%"), "{}", r.stdout);
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("eps,t,valid,abs_x_minus_alphabar,abs_eps_z"));
    assert_eq!(lines.len(), 1 + 3 * 4, "3 eps x 4 times");
    let eps: Vec<&str> = lines[1..]
        .iter()
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!((eps[0], eps[4], eps[8]), ("0.001", "0.01", "0.1"));
    // At eps = 0.1 open loop the block slides off before 3 s: marked invalid with the reason.
    let last = lines.last().unwrap();
    assert!(last.starts_with("0.1,3,0,"), "{last}");
    assert!(last.contains("not on the plank"), "{last}");
    let png = std::fs::read(dir.join("sweep.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
}

#[test]
fn sweep_json_reports_breakdown_per_time() {
    let dir = scratch("sweep-json");
    let d = dir.to_str().unwrap();
    let v = refspread(&[
        "sweep",
        "--case",
        "case1",
        "--eps-range",
        "0.01:1:3",
        "--ignore-domain",
        "--json",
        "--out",
        d,
    ])
    .ok()
    .json();
    let b = v["breakdown_eps"].as_array().unwrap();
    assert_eq!(b.len(), 4);
    assert_eq!(v["invalid_points"].as_u64(), Some(0));
    // case1 open loop: first-order accurate at every time at eps = 0.01.
    assert!(b.iter().all(|x| x["eps"].as_f64().is_none_or(|e| e > 0.01)));
}

#[test]
fn sweep_refuses_a_bad_range() {
    let dir = scratch("sweep-bad");
    let d = dir.to_str().unwrap();
    refspread(&[
        "sweep",
        "--case",
        "case1",
        "--eps-range",
        "0:1:5",
        "--out",
        d,
    ])
    .refused(&["--eps-range", "> 0"]);
    refspread(&[
        "sweep",
        "--case",
        "case1",
        "--eps-range",
        "1:1e-2:5",
        "--out",
        d,
    ])
    .refused(&["HI must be >= LO"]);
    refspread(&[
        "sweep",
        "--case",
        "case1",
        "--eps-range",
        "1e-3:1",
        "--out",
        d,
    ])
    .refused(&["LO:HI:N"]);
}
