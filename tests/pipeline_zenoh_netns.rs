//! The pipeline over a real network path (issue 17 phase B): two network
//! namespaces joined by a veth pair, the plant in one, the controller and
//! the analyzer in the other, talking zenoh over TCP across the veth. All
//! traffic stays inside the namespaces (nothing is routed to the host).
//!
//! Needs root (CI runs as root) and `ip` (iproute2; `.ci/run` installs it
//! when missing). A machine that cannot create the namespaces makes the
//! test fail and say why: it never passes silently.

use crate::pipeline_support::{Guard, assert_bit_identical};
use serde_json::Value;
use std::process::Command;
use std::time::Duration;

/// The plant's address on the veth (in its namespace); the other end has `.2`.
const PLANT_ADDR: &str = "10.203.0.1";
const PEER_ADDR: &str = "10.203.0.2";

/// Two network namespaces joined by a veth pair; deleted on drop (which
/// deletes the veth too).
struct Netns {
    plant: String,
    peers: String,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().unwrap_or_else(|e| {
        panic!(
            "cannot run `ip` ({e}): the netns tests need iproute2 (.ci/run installs it) and root"
        )
    });
    assert!(
        out.status.success(),
        "`ip {}` failed: {}; the netns tests need root (CAP_NET_ADMIN) and network namespaces",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr).trim()
    );
}

impl Netns {
    fn new(tag: &str) -> Netns {
        let id = std::process::id();
        let n = Netns {
            plant: format!("rs{id}{tag}a"),
            peers: format!("rs{id}{tag}b"),
        };
        ip(&["netns", "add", &n.plant]);
        ip(&["netns", "add", &n.peers]);
        // Created inside the plant's namespace, so the names are local to the pair.
        n.exec_ip(
            &n.plant,
            &[
                "link", "add", "va", "type", "veth", "peer", "name", "vb", "netns", &n.peers,
            ],
        );
        n.exec_ip(
            &n.plant,
            &["addr", "add", &format!("{PLANT_ADDR}/30"), "dev", "va"],
        );
        n.exec_ip(
            &n.peers,
            &["addr", "add", &format!("{PEER_ADDR}/30"), "dev", "vb"],
        );
        for (ns, dev) in [(&n.plant, "va"), (&n.peers, "vb")] {
            n.exec_ip(ns, &["link", "set", dev, "up"]);
            n.exec_ip(ns, &["link", "set", "lo", "up"]);
        }
        n
    }

    fn exec_ip(&self, ns: &str, args: &[&str]) {
        let mut v = vec!["netns", "exec", ns, "ip"];
        v.extend_from_slice(args);
        ip(&v);
    }

    /// The arguments of `ip` for `ip netns exec <ns> refspread args...`.
    fn command(ns: &str, args: &[String]) -> Vec<String> {
        let mut v: Vec<String> = ["netns", "exec", ns, crate::pipeline_support::EXE]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend_from_slice(args);
        v
    }

    /// Bytes and packets the plant's end of the veth sent: (tx_bytes, tx_packets).
    fn plant_tx(&self) -> (u64, u64) {
        let out = Command::new("ip")
            .args([
                "netns",
                "exec",
                &self.plant,
                "cat",
                "/sys/class/net/va/statistics/tx_bytes",
                "/sys/class/net/va/statistics/tx_packets",
            ])
            .output()
            .expect("read the veth's counters");
        let v: Vec<u64> = String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        (v[0], v[1])
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        for ns in [&self.plant, &self.peers] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

fn json_file(path: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report file")).expect("JSON")
}

#[test]
fn lockstep_across_two_network_namespaces_over_a_veth_is_bit_identical_to_the_in_process_run() {
    let net = Netns::new("ls");
    let mut g = Guard::new("netns-ls");
    let run = g.prepare("nls", &[]);
    let plant_at = format!("tcp/{PLANT_ADDR}:7447");
    let controller_at = "tcp/127.0.0.1:7448";
    let common = [
        "--out",
        run.out_s.as_str(),
        "--connect-timeout",
        "60",
        "--transport",
        "zenoh",
    ];
    let with = |role: &str, extra: &[&str]| {
        let mut a: Vec<&str> = common.to_vec();
        a.extend_from_slice(extra);
        run.args(role, &a)
    };
    let plant = g.start_program(
        "plant",
        "ip",
        &Netns::command(&net.plant, &with("plant", &["--listen", &plant_at])),
        &[],
    );
    let controller = g.start_program(
        "controller",
        "ip",
        &Netns::command(
            &net.peers,
            &with(
                "controller",
                &["--listen", controller_at, "--connect", &plant_at],
            ),
        ),
        &[],
    );
    let analyzer = g.start_program(
        "analyzer",
        "ip",
        &Netns::command(
            &net.peers,
            &with(
                "analyzer",
                &[
                    "--connect",
                    &plant_at,
                    "--connect",
                    controller_at,
                    "--no-plot",
                ],
            ),
        ),
        &[],
    );
    for (i, who) in [
        (plant, "plant"),
        (controller, "controller"),
        (analyzer, "analyzer"),
    ] {
        let f = g.wait(i, Duration::from_secs(120));
        assert_eq!(f.code, 0, "{who}: {}", f.stderr);
    }
    assert_bit_identical(&run.out, 1);
    let p = json_file(&run.out.join("plant.json"));
    assert_eq!(p["samples"], 3001, "{p}");
    assert_eq!(p["missed"], 0, "{p}");
    let a = json_file(&run.out.join("summary.json"));
    assert_eq!(a["counters"]["commands"], 3000, "{a}");
    assert_eq!(a["stray_commands"], 0, "{a}");
    // Every sample crossed the veth (twice: to the controller and the analyzer).
    let (bytes, packets) = net.plant_tx();
    let sample = std::mem::size_of::<refspread::wire::StateSample<8, 3>>() as u64;
    assert!(
        bytes > 2 * 3001 * sample && packets > 3001,
        "the plant's veth sent {bytes} bytes in {packets} packets for 3001 samples of {sample} bytes"
    );
}
