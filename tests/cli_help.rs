//! `--help` teaches: every subcommand and flag is documented with the
//! thesis equation or figure it relates to, and an example.

use crate::util::refspread;

#[test]
fn top_level_help_lists_every_command_with_examples() {
    let r = refspread(&["--help"]).ok();
    for cmd in [
        "reference",
        "simulate",
        "jump-gains",
        "sweep",
        "compare-timestep",
    ] {
        assert!(r.stdout.contains(cmd), "{cmd} missing from --help");
    }
    assert!(r.stdout.contains("Examples:"));
    assert!(r.stdout.contains("Exit codes"));
}

#[test]
fn each_command_help_cites_the_thesis_and_shows_an_example() {
    let cases: [(&str, &[&str]); 5] = [
        ("reference", &["(2.19)", "(E.1)", "Table 5.3", "--json"]),
        (
            "simulate",
            &[
                "--case",
                "--eps",
                "--engine",
                "--dt",
                "--loop",
                "--ignore-domain",
                "--out",
                "(3.18)",
                "(4.31)",
                "(F.2)",
            ],
        ),
        (
            "jump-gains",
            &["(4.49)", "(5.26)", "(E.5)", "--compare-thesis"],
        ),
        ("sweep", &["--eps-range", "Figure 5.12", "5.20", "--out"]),
        ("compare-timestep", &["(F.5)", "(F.2)", "--dt"]),
    ];
    for (cmd, needles) in cases {
        let r = refspread(&[cmd, "--help"]).ok();
        assert!(
            r.stdout.contains("Examples:"),
            "{cmd} --help has no example"
        );
        for n in needles {
            assert!(r.stdout.contains(n), "{cmd} --help does not mention {n}");
        }
    }
}
