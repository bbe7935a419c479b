//! Helpers: run the binary, parse its JSON, make scratch directories and
//! scenario files.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

/// What one invocation produced.
#[derive(Debug)]
pub struct Run {
    /// Exit code (-1 when killed by a signal).
    pub code: i32,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

impl Run {
    /// stdout parsed as exactly one JSON object.
    pub fn json(&self) -> Value {
        let v: Value = serde_json::from_str(&self.stdout)
            .unwrap_or_else(|e| panic!("stdout is not one JSON value ({e}):\n{}", self.stdout));
        assert!(v.is_object(), "stdout is not a JSON object: {v}");
        v
    }

    /// Assert success.
    pub fn ok(self) -> Self {
        assert_eq!(
            self.code, 0,
            "exit code {}; stderr:\n{}",
            self.code, self.stderr
        );
        self
    }

    /// Assert a refused input: exit code 2, exactly one line on stderr that
    /// starts with `error:` and contains every one of `needles`, no panic.
    pub fn refused(self, needles: &[&str]) -> Self {
        assert_eq!(
            self.code, 2,
            "expected exit code 2, got {}; stdout:\n{}\nstderr:\n{}",
            self.code, self.stdout, self.stderr
        );
        let lines: Vec<&str> = self.stderr.lines().collect();
        assert_eq!(lines.len(), 1, "stderr is not one line:\n{}", self.stderr);
        assert!(lines[0].starts_with("error: "), "{}", lines[0]);
        assert!(!self.stderr.contains("panicked"), "{}", self.stderr);
        for n in needles {
            assert!(
                self.stderr.contains(n),
                "stderr does not mention `{n}`: {}",
                self.stderr
            );
        }
        self
    }
}

/// Run `refspread args...`.
pub fn refspread(args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_refspread"))
        .args(args)
        .output()
        .expect("start the refspread binary");
    Run {
        code: out.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// A fresh, empty directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("e2e-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// The built-in scenario's TOML with some lines replaced: each `(from, to)`
/// replaces the first line that starts with `from` by `to`. Written to
/// `dir/name.toml`; returns the path as a string.
pub fn scenario_file(dir: &std::path::Path, name: &str, edits: &[(&str, &str)]) -> String {
    edited_file(refspread::scenario::THESIS_TOML, dir, name, edits)
}

/// The built-in `tripod` scenario's TOML with lines replaced, as [`scenario_file`].
pub fn tripod_file(dir: &std::path::Path, name: &str, edits: &[(&str, &str)]) -> String {
    edited_file(refspread::scenario::TRIPOD_TOML, dir, name, edits)
}

fn edited_file(text: &str, dir: &std::path::Path, name: &str, edits: &[(&str, &str)]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for (from, to) in edits {
        let i = lines
            .iter()
            .position(|l| l.starts_with(from))
            .unwrap_or_else(|| panic!("no line starts with `{from}`"));
        lines[i] = (*to).to_owned();
    }
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, lines.join("\n")).expect("write scenario");
    path.to_string_lossy().into_owned()
}

/// (guard, mode, t) of every event of a `simulate --json`.
pub fn events(v: &Value) -> Vec<(u64, String, f64)> {
    v["events"]
        .as_array()
        .expect("events")
        .iter()
        .map(|e| {
            (
                e["guard"].as_u64().unwrap(),
                e["mode"].as_str().unwrap().to_owned(),
                e["t"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// A JSON array of numbers as a Vec.
pub fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}
