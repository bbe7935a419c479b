//! The pipeline over zenoh (`--transport zenoh`, issue 17 phase B) on this
//! host: lockstep bit-identical to the in-process run, the handshake's
//! refusals over the network (scenario hash, schema), bad transport options
//! refused in one line, and a killed controller noticed through its zenoh
//! liveliness token, then a restart resuming closed loop. The launcher picks
//! free loopback ports itself; tests that start processes by hand take a
//! port from a socket bound to port 0, so parallel tests never collide.

use crate::pipeline_support::{Guard, assert_bit_identical, assert_run_gone};
use crate::util::refspread;
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

/// A loopback port free right now (bound to port 0, then released).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free loopback port")
        .port()
}

fn json_file(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report file")).expect("JSON")
}

#[test]
fn lockstep_over_zenoh_is_bit_identical_to_the_in_process_run_and_the_analyzer_sees_every_command()
{
    let mut g = Guard::new("zenoh-ls");
    let run = g.start_run("zls", &["--transport", "zenoh", "--json"]);
    let j = g.wait(run.index, Duration::from_secs(120)).ok().json();
    assert_eq!(j["transport"], "zenoh", "{j}");
    assert_eq!(j["pacing"], "lockstep");
    assert_eq!(j["bit_identical_to_in_process"], true, "{j}");
    assert_eq!(j["ticks"], 3001, "{j}");
    for key in ["late", "missed", "fallback", "sample_gaps", "command_gaps"] {
        assert_eq!(j[key], 0, "{key}: {j}");
    }
    // Checked here too, independently of the launcher's own comparison.
    assert_bit_identical(&run.out, 1);
    // The analyzer got sample k and command k-1 over two paths, and still
    // took every command in its episode, in order.
    let a = json_file(&run.out.join("summary.json"));
    assert_eq!(a["counters"]["commands"], 3000, "{a}");
    assert_eq!(a["counters"]["rejected"], 0, "{a}");
    assert_eq!(a["stray_commands"], 0, "{a}");
    assert_run_gone(&run.id);
}

#[test]
fn a_killed_controller_over_zenoh_is_seen_by_its_token_and_a_restart_resumes_closed_loop() {
    crate::pipeline_faults::killed_controller_in_lockstep(
        "zenoh-ctl-ls",
        6,
        &["--transport", "zenoh"],
    );
}

#[test]
fn bad_transport_options_are_refused_in_one_line() {
    refspread(&["run", "--transport", "carrier-pigeon"]).refused(&[
        "--transport",
        "carrier-pigeon",
        "iceoryx2 or zenoh",
    ]);
    for bad in [
        "tcp/localhost",
        "udp/127.0.0.1:7447",
        "tcp/127.0.0.1:0",
        "127.0.0.1:7447",
    ] {
        refspread(&["run", "--transport", "zenoh", "--connect", bad]).refused(&[
            "--connect",
            bad,
            "malformed locator",
            "tcp/HOST:PORT",
        ]);
        refspread(&["plant", "--run-id", "x", "--bundle", "b", "--listen", bad]).refused(&[
            "--listen",
            bad,
            "malformed locator",
        ]);
    }
    refspread(&["run", "--listen", "tcp/127.0.0.1:7447"])
        .refused(&["--listen/--connect", "--transport zenoh"]);
}

#[test]
fn a_port_in_use_is_refused_in_one_line_and_the_launcher_reaps_every_process() {
    let mut g = Guard::new("zenoh-port");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a port");
    let locator = format!("tcp/{}", taken.local_addr().expect("address"));
    let prepared = g.prepare("zport", &[]);
    // One process: one line, exit 2.
    let plant = prepared.args(
        "plant",
        &[
            "--transport",
            "zenoh",
            "--listen",
            &locator,
            "--out",
            &prepared.out_s,
        ],
    );
    let plant: Vec<&str> = plant.iter().map(String::as_str).collect();
    refspread(&plant).refused(&[&locator, "the port is in use"]);
    // The launcher: the plant's line, exit 2, nothing of the run left.
    let run = g.start_run(
        "zport",
        &[
            "--transport",
            "zenoh",
            "--listen",
            &locator,
            "--connect-timeout",
            "20",
        ],
    );
    let f = g.wait(run.index, Duration::from_secs(60));
    assert_eq!(f.code, 2, "{}", f.stderr);
    assert!(
        f.stderr
            .contains(&format!("--listen {locator}: the port is in use")),
        "{}",
        f.stderr
    );
    assert_run_gone(&run.id);
}

/// `refspread prepare --out <dir>/<name> extra... --json`.
fn prepare(g: &mut Guard, name: &str, extra: &[&str]) -> Value {
    let out = g.dir.join(name).to_string_lossy().into_owned();
    let mut args = vec!["prepare", "--out", &out, "--json"];
    args.extend_from_slice(extra);
    g.run(name, &args, Duration::from_secs(120)).ok().json()
}

#[test]
fn over_zenoh_a_peer_with_another_scenario_or_schema_is_refused_naming_both_values() {
    let mut g = Guard::new("zenoh-hs");
    let id = g.run_id("zhs");
    let ours = prepare(&mut g, "ours", &[]);
    let other = prepare(&mut g, "other", &["--case", "case2"]);
    let hash = |b: &Value| {
        b["scenario_hash"]
            .as_str()
            .expect("scenario_hash")
            .to_owned()
    };
    let (own_hash, other_hash) = (hash(&ours), hash(&other));
    assert_ne!(own_hash, other_hash);

    let listen = format!("tcp/127.0.0.1:{}", free_port());
    let out = g.dir.join("out").to_string_lossy().into_owned();
    let process = |role: &str, bundle: &Value, flag: &str| -> Vec<String> {
        let bundle = bundle["path"].as_str().expect("path");
        [
            role,
            "--run-id",
            &id,
            "--bundle",
            bundle,
            "--out",
            &out,
            "--transport",
            "zenoh",
            flag,
            &listen,
            "--connect-timeout",
            "30",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    g.start("plant", &process("plant", &ours, "--listen"));

    // Each refused controller exits 2 naming both sides.
    let refused = |g: &mut Guard, i: usize, says: String| {
        let f = g.wait(i, Duration::from_secs(40));
        assert_eq!(f.code, 2, "{}", f.stderr);
        assert!(f.stderr.contains(&says), "{}", f.stderr);
    };
    // A controller with the other scenario's Bundle.
    let i = g.start(
        "controller-other",
        &process("controller", &other, "--connect"),
    );
    refused(
        &mut g,
        i,
        format!("scenario hash differs: plant {own_hash}, controller {other_hash}"),
    );
    // A controller of another wire schema (the test hook of the Hello).
    let schema = refspread::wire::SCHEMA_VERSION;
    let i = g.start_env(
        "controller-schema",
        &process("controller", &ours, "--connect"),
        &[("REFSPREAD_TEST_SCHEMA", "99")],
    );
    refused(
        &mut g,
        i,
        format!("wire schema version differs: plant {schema}, controller 99"),
    );
}
