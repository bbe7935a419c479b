//! `--help` teaches: every subcommand and flag is documented with the
//! thesis equation or figure it relates to, and an example. And the README
//! tells the truth about the commands: its command table, its "every command
//! takes" sentence and its example command lines are parsed from README.md
//! and checked against `refspread help` and `refspread help <command>`, and
//! the JSON keys the table promises against what the commands print.

use crate::pipeline_support::Guard;
use crate::util::refspread;
use std::collections::BTreeSet;
use std::time::Duration;

/// The README, as a user reads it.
const README: &str = include_str!("../README.md");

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

/// The README's "## Commands" section.
fn commands_section() -> &'static str {
    let start = README.find("\n## Commands").expect("a Commands section");
    let rest = &README[start + 1..];
    let end = rest[3..].find("\n## ").map_or(rest.len(), |e| e + 3);
    &rest[..end]
}

/// A flag named in the README: `--name`, and whether it sits in `[...]`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Flag {
    name: String,
    optional: bool,
}

/// The flags of a usage string such as `--case C --eps-range LO:HI:N [--loop L]`.
fn flags_of(usage: &str) -> Vec<Flag> {
    let (mut depth, mut flags) = (0i32, vec![]);
    let b = usage.as_bytes();
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'[' => depth += 1,
            b']' => depth -= 1,
            b'-' if b.get(i + 1) == Some(&b'-')
                && (i == 0 || !b[i - 1].is_ascii_alphanumeric() && b[i - 1] != b'-') =>
            {
                let end = (i + 2..b.len())
                    .find(|&j| !(b[j].is_ascii_alphanumeric() || b[j] == b'-'))
                    .unwrap_or(b.len());
                if end > i + 2 {
                    flags.push(Flag {
                        name: usage[i..end].to_owned(),
                        optional: depth > 0,
                    });
                }
                i = end;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    flags
}

/// The backticked spans of `text` outside parentheses (a parenthesis holds
/// what is conditional or an aside), and those inside.
fn code_spans(text: &str) -> (Vec<&str>, Vec<&str>) {
    let (mut outside, mut inside) = (vec![], vec![]);
    let mut depth = 0i32;
    let mut rest = text;
    while let Some(c) = rest.find(['(', ')', '`']) {
        match rest.as_bytes()[c] {
            b'(' => depth += 1,
            b')' => depth -= 1,
            _ => {
                let Some(len) = rest[c + 1..].find('`') else {
                    break;
                };
                let span = &rest[c + 1..c + 1 + len];
                if depth > 0 { &mut inside } else { &mut outside }.push(span);
                rest = &rest[c + 2 + len..];
                continue;
            }
        }
        rest = &rest[c + 1..];
    }
    (outside, inside)
}

/// One row of the README's command table.
#[derive(Debug)]
struct Row {
    /// `plant|controller|analyzer` is three commands.
    commands: Vec<String>,
    flags: Vec<Flag>,
    /// JSON keys the row promises outside parentheses: `--json` prints them
    /// whatever the other options.
    keys: Vec<String>,
}

fn command_table() -> Vec<Row> {
    let rows: Vec<Row> = commands_section()
        .lines()
        .filter(|l| l.starts_with("| `refspread "))
        .map(|line| {
            // `\|` is a `|` inside a cell.
            let line = line.replace("\\|", "\u{1}");
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let usage = cells[1].trim_matches('`').replace('\u{1}', "|");
            let prints = cells[2].replace('\u{1}', "|");
            let mut words = usage.split_whitespace().skip(1);
            let commands = words
                .next()
                .expect("a command after `refspread`")
                .split('|')
                .map(str::to_owned)
                .collect();
            let keys = code_spans(&prints)
                .0
                .into_iter()
                .filter(|s| {
                    s.starts_with(|c: char| c.is_ascii_lowercase())
                        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                })
                .map(str::to_owned)
                .collect();
            Row {
                commands,
                flags: flags_of(&usage),
                keys,
            }
        })
        .collect();
    assert!(rows.len() >= 10, "the README's command table: {rows:?}");
    rows
}

/// The sentence "Every command takes `--a` and `--b` ..., except ... (`x`,
/// `y`, ...)": the flags (outside parentheses) and the commands excepted.
fn every_command_takes(commands: &BTreeSet<String>) -> (Vec<String>, Vec<String>) {
    let s = commands_section();
    let start = s
        .find("Every command takes")
        .expect("the README says which flags every command takes");
    let end = start + s[start..].find(". ").expect("the sentence ends");
    let (outside, inside) = code_spans(&s[start..end]);
    let flags: Vec<String> = outside
        .iter()
        .filter(|c| c.starts_with("--"))
        .map(|c| (*c).to_owned())
        .collect();
    assert!(!flags.is_empty(), "no flags in: {}", &s[start..end]);
    let except = outside
        .iter()
        .chain(&inside)
        .filter(|c| commands.contains(**c))
        .map(|c| (*c).to_owned())
        .collect();
    (flags, except)
}

/// Every command line of the README's `sh` blocks and inline code spans
/// (`cargo run ... -- ARGS` counts as `refspread ARGS`): command and flags.
fn readme_command_lines() -> Vec<(String, Vec<String>)> {
    let mut lines: Vec<String> = vec![];
    let mut in_sh = false;
    for l in README.lines() {
        if l.starts_with("```") {
            in_sh = l == "```sh";
            continue;
        }
        if in_sh {
            lines.push(l.split(" #").next().unwrap_or("").trim().to_owned());
        }
    }
    for l in README.lines() {
        let (outside, inside) = code_spans(l);
        lines.extend(
            outside
                .into_iter()
                .chain(inside)
                .filter(|c| c.starts_with("refspread ") && !c.contains('['))
                .map(str::to_owned),
        );
    }
    lines
        .iter()
        .filter_map(|l| {
            let args = l
                .strip_prefix("refspread ")
                .or_else(|| l.split_once("--bin refspread -- ").map(|(_, a)| a))?;
            let mut words = args.split_whitespace();
            let cmd = words.next()?;
            // `refspread --help`, `refspread help <command>`, `plant|controller|...`.
            if cmd.starts_with('-') || cmd == "help" || cmd.contains('|') {
                return None;
            }
            let flags = words
                .filter(|w| w.starts_with("--"))
                .map(|w| w.split('=').next().unwrap_or(w).to_owned())
                .collect();
            Some((cmd.to_owned(), flags))
        })
        .collect()
}

/// The subcommands `refspread help` lists (without `help` itself).
fn help_commands() -> BTreeSet<String> {
    let r = refspread(&["help"]).ok();
    let list = r
        .stdout
        .split("Commands:")
        .nth(1)
        .and_then(|s| s.split("\n\n").next())
        .expect("a Commands: list in `refspread help`")
        .to_owned();
    // `  name  about` (a wrapped about would be indented further).
    list.lines()
        .filter(|l| l.starts_with("  ") && !l.starts_with("   "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_owned)
        .collect()
}

/// The options `refspread help <cmd>` documents: lines `  -s, --name <N>`
/// or `      --name` (descriptions are indented further).
fn documented_flags(cmd: &str) -> BTreeSet<String> {
    let r = refspread(&["help", cmd]).ok();
    r.stdout
        .lines()
        .filter(|l| {
            let indent = l.len() - l.trim_start().len();
            (2..=6).contains(&indent) && l.trim_start().starts_with('-')
        })
        .filter_map(|l| l.split_whitespace().find(|w| w.starts_with("--")))
        .map(|w| w.trim_end_matches(',').to_owned())
        .collect()
}

#[test]
fn the_readmes_command_table_lists_exactly_the_commands_of_refspread_help() {
    let table: BTreeSet<String> = command_table()
        .into_iter()
        .flat_map(|r| r.commands)
        .collect();
    assert_eq!(
        table,
        help_commands(),
        "the README's command table and `refspread help`"
    );
}

#[test]
fn every_command_documents_the_flags_the_readme_promises() {
    let commands = help_commands();
    let (everywhere, except) = every_command_takes(&commands);
    assert!(
        everywhere.contains(&"--json".to_owned()) && everywhere.contains(&"--scenario".to_owned()),
        "{everywhere:?}"
    );
    let documented: std::collections::BTreeMap<&str, BTreeSet<String>> = commands
        .iter()
        .map(|c| (c.as_str(), documented_flags(c)))
        .collect();
    let mut missing = vec![];
    let mut check = |cmd: &str, flag: &str, claim: &str| {
        if !documented.get(cmd).is_some_and(|d| d.contains(flag)) {
            missing.push(format!("`refspread help {cmd}` lacks {flag} ({claim})"));
        }
    };
    for cmd in commands.iter().filter(|c| !except.contains(c)) {
        for flag in &everywhere {
            check(cmd, flag, "\"Every command takes\"");
        }
    }
    for row in command_table() {
        for cmd in &row.commands {
            for flag in &row.flags {
                check(cmd, &flag.name, "the command table");
            }
        }
    }
    let lines = readme_command_lines();
    assert!(lines.len() >= 20, "{lines:?}");
    for (cmd, flags) in &lines {
        assert!(
            commands.contains(cmd),
            "the README runs `refspread {cmd}`, which `refspread help` does not list"
        );
        for flag in flags {
            check(cmd, flag, "a command line of the README");
        }
    }
    assert!(missing.is_empty(), "{}", missing.join("\n"));
}

#[test]
fn the_json_keys_the_readmes_command_table_promises_are_printed() {
    let mut g = Guard::new("help-keys");
    let mut checked = 0;
    for row in command_table().into_iter().filter(|r| !r.keys.is_empty()) {
        for cmd in &row.commands {
            let required: Vec<&Flag> = row.flags.iter().filter(|f| !f.optional).collect();
            assert!(
                required.is_empty(),
                "{cmd}: the README promises JSON keys but needs {required:?} to run"
            );
            // Files and iceoryx2 resources go where the guard cleans up.
            let documented = documented_flags(cmd);
            let out = g.dir.join(cmd).to_string_lossy().into_owned();
            let id = g.run_id(cmd);
            let mut args = vec![cmd.as_str(), "--json"];
            if documented.contains("--out") {
                args.extend(["--out", out.as_str()]);
            }
            if documented.contains("--run-id") {
                args.extend(["--run-id", id.as_str()]);
            }
            let f = g.run(cmd, &args, Duration::from_secs(120)).ok();
            let j = f.json();
            for key in &row.keys {
                assert!(
                    j.get(key).is_some(),
                    "`refspread {cmd} --json` lacks `{key}` that the README promises: {j}"
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 3, "only {checked} commands promise JSON keys");
}
