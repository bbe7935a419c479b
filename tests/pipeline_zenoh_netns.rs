//! The pipeline over a real network path (issue 17 phase B): two network
//! namespaces joined by a veth pair, the plant in one, the controller and
//! the analyzer in the other, talking zenoh over TCP across the veth. All
//! traffic stays inside the namespaces (nothing is routed to the host).
//!
//! Three checks: lockstep is bit-identical; a link set down for 200 ms
//! gives fallback, then closed loop again, with the lost commands counted
//! and none applied twice or to another tick; a path delayed by a
//! user-space relay ([`crate::pipeline_zenoh_relay`]; the kernel here has
//! no `netem`) grows the round trip by the delay, and the realtime plant
//! counts its missed ticks and integrates with the delayed commands.
//!
//! Needs root (CI runs as root) and `ip` (iproute2; `.ci/run` installs it
//! when missing). A machine that cannot create the namespaces makes the
//! test fail and say why: it never passes silently.

use crate::pipeline_support::{Guard, Prepared, TraceRow, assert_bit_identical, plant_trace};
use crate::pipeline_zenoh_relay::Relay;
use refspread::wire::{flags, monotonic_ns};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// One netns run at a time: two realtime runs side by side on this 2-core
/// machine miss so many ticks that the latency-faithful plank-block can
/// leave the plank (seen under the full suite: a domain exit ends the run).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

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

    /// Set the plant's end of the veth `up` or `down` (the other end loses
    /// its carrier with it).
    fn set_link(&self, state: &str) {
        self.exec_ip(&self.plant, &["link", "set", "va", state]);
    }

    /// Wait until the plant's veth has sent `packets` packets (the ticks flow).
    fn wait_for_packets(&self, packets: u64, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while self.plant_tx().1 < packets {
            assert!(
                Instant::now() < deadline,
                "the plant's veth sent {} packets in {timeout:?}: the run did not start",
                self.plant_tx().1
            );
            std::thread::sleep(Duration::from_millis(10));
        }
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

fn json_file(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report file")).expect("JSON")
}

/// The three processes of one run across the namespaces.
struct Three {
    procs: [usize; 3],
    out: PathBuf,
}

/// Start the plant in `net.plant` listening on `plant_listen` (with
/// `plant_extra`), the controller (listening on `controller_at`) and the
/// analyzer in `net.peers`, both connecting to the plant at `plant_at`;
/// every file goes to `out`.
fn start_three(
    g: &mut Guard,
    net: &Netns,
    run: &Prepared,
    out: &Path,
    [plant_listen, plant_at, controller_at]: [&str; 3],
    plant_extra: &[&str],
) -> Three {
    std::fs::create_dir_all(out).expect("out dir");
    let out_s = out.to_string_lossy().into_owned();
    let common = [
        "--out",
        out_s.as_str(),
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
    let mut plant_args = vec!["--listen", plant_listen];
    plant_args.extend_from_slice(plant_extra);
    let plant = g.start_program(
        "plant",
        "ip",
        &Netns::command(&net.plant, &with("plant", &plant_args)),
        &[],
    );
    let controller = g.start_program(
        "controller",
        "ip",
        &Netns::command(
            &net.peers,
            &with(
                "controller",
                &["--listen", controller_at, "--connect", plant_at],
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
                    plant_at,
                    "--connect",
                    controller_at,
                    "--no-plot",
                ],
            ),
        ),
        &[],
    );
    Three {
        procs: [plant, controller, analyzer],
        out: out.to_owned(),
    }
}

/// [`start_three`] on the direct path: the plant listens on its veth
/// address, the controller and the analyzer connect to it there.
fn start_direct(
    g: &mut Guard,
    net: &Netns,
    run: &Prepared,
    out: &Path,
    plant_extra: &[&str],
) -> Three {
    let plant_at = format!("tcp/{PLANT_ADDR}:7447");
    start_three(
        g,
        net,
        run,
        out,
        [&plant_at, &plant_at, "tcp/127.0.0.1:7448"],
        plant_extra,
    )
}

impl Three {
    /// Wait for all three; each must exit 0. Returns plant.json.
    fn finish(&self, g: &mut Guard) -> Value {
        for (i, who) in self.procs.iter().zip(["plant", "controller", "analyzer"]) {
            let f = g.wait(*i, Duration::from_secs(120));
            assert_eq!(f.code, 0, "{who}: {}", f.stderr);
        }
        json_file(&self.out.join("plant.json"))
    }
}

#[test]
fn lockstep_across_two_network_namespaces_over_a_veth_is_bit_identical_to_the_in_process_run() {
    let _serial = one_at_a_time();
    let net = Netns::new("ls");
    let mut g = Guard::new("netns-ls");
    let run = g.prepare("nls", &[]);
    let three = start_direct(&mut g, &net, &run, &run.out, &[]);
    let p = three.finish(&mut g);
    assert_bit_identical(&run.out, 1);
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

/// A realtime plant holds a missing command at most this many ticks, then
/// runs on the feedforward (`SILENT_TICKS` in plant/src/shell/peers.rs).
const SILENT_TICKS: i64 = 10;

/// The fault `event` of plant.json (its first one at or after `after_ns`).
fn fault_after(p: &Value, event: &str, after_ns: u64) -> Value {
    p["faults"]
        .as_array()
        .and_then(|f| {
            f.iter()
                .find(|x| x["event"] == event && x["at_ns"].as_u64().unwrap_or(0) >= after_ns)
        })
        .cloned()
        .unwrap_or_else(|| panic!("no {event} fault after {after_ns}: {}", p["faults"]))
}

/// What step `r.tick - 1` did, from its sample: its own command applied
/// (`Some(true)`), the last one held or the feedforward (`Some(false)`),
/// or a command of another tick (`None`, never allowed).
fn applied_own_command(r: &TraceRow) -> Option<bool> {
    let step = r.tick as i64 - 1;
    if r.flags & flags::FALLBACK != 0 {
        return (r.command_tick == -1).then_some(false);
    }
    if r.flags & flags::MISSED != 0 {
        // Held: an older command, at most SILENT_TICKS - 1 ticks old.
        let age = step - r.command_tick;
        return (r.command_tick >= 0 && (1..SILENT_TICKS).contains(&age)).then_some(false);
    }
    (r.command_tick == step).then_some(true)
}

/// Set the link down for `ms` milliseconds: (going, down, up), the
/// monotonic ns before `ip` sets it down, after `ip` returned (it is down),
/// and before `ip` sets it up again (under load `ip` takes tens of ms).
fn cut(net: &Netns, ms: u64) -> (u64, u64, u64) {
    let going = monotonic_ns();
    net.set_link("down");
    let down = monotonic_ns();
    std::thread::sleep(Duration::from_millis(ms));
    let up = monotonic_ns();
    net.set_link("up");
    (going, down, up)
}

/// Issue 17 item 4: a link set down for 200 ms in a realtime run, and later
/// for 450 ms. A cut path closes no socket (zenoh's lease is 10 s), so the
/// plant sees a live controller whose commands stop: it holds the last one
/// for `SILENT_TICKS` - 1 missed ticks, then runs on the extended
/// feedforward (`controller_silent`, FALLBACK) until a command for the
/// current tick comes again (`closed_loop_resumed`; TCP retransmits after
/// its backoff, up to about a second after the link is up). With
/// `--apply-at tick-start` every command acts in its own tick or not at
/// all: those that come after their tick are counted stale and dropped.
/// The 450 ms cut outlasts zenoh's queue and TCP's send buffer (a blocking
/// publisher stalled the plant from ~250 ms on): the realtime plant's
/// samples must be dropped there, not block the plant (it keeps its rate: a
/// sample per period through the cut). It was 600 ms until the plant kept
/// its deadline grid through missed ticks (session H): then all 600 ticks
/// of the cut, plus the resume, ran on the feedforward, and under the full
/// suite's load the plank-block once left the plank 0.2 s after the cut.
#[test]
fn a_link_set_down_for_200_ms_gives_fallback_then_closed_loop_and_no_command_acts_twice_or_late() {
    let _serial = one_at_a_time();
    let net = Netns::new("cut");
    let mut g = Guard::new("netns-cut");
    let run = g.prepare("ncut", &[]);
    let three = start_direct(
        &mut g,
        &net,
        &run,
        &run.out,
        &[
            "--pacing",
            "realtime",
            "--apply-at",
            "tick-start",
            "--episodes",
            "2",
        ],
    );
    // ~2 packets per tick leave the plant's veth: cut ~0.5 s into the run,
    // and again 1 s after the first cut.
    net.wait_for_packets(1000, Duration::from_secs(60));
    let first = cut(&net, 200);
    std::thread::sleep(Duration::from_millis(1000));
    let second = cut(&net, 450);
    let p = three.finish(&mut g);
    let c = json_file(&run.out.join("controller.json"));
    let rows = plant_trace(&run.out);
    assert_eq!(p["samples"], 2 * 3001, "{p}");
    // Every step applied its own command or none; count what each did.
    let mut applied = 0;
    for r in rows.iter().filter(|r| r.tick > 0) {
        match applied_own_command(r) {
            Some(own) => applied += own as u64,
            None => panic!(
                "episode {} step {}: flags {:#x}, command {} in force",
                r.episode,
                r.tick - 1,
                r.flags,
                r.command_tick
            ),
        }
    }
    let (missed, stale) = (
        p["missed"].as_u64().unwrap(),
        p["stale_commands"].as_u64().unwrap(),
    );
    assert_eq!(
        applied + missed + p["refused_by_controller"].as_u64().unwrap(),
        2 * 3000,
        "every step had its command or counted it missed: {p}"
    );
    let fallback = rows
        .iter()
        .filter(|r| r.flags & flags::FALLBACK != 0)
        .count() as u64;
    assert_eq!(p["fallback"].as_u64(), Some(fallback), "{p}");
    for (going, down, up) in [first, second] {
        let ms = |ns: u64| ns as f64 / 1e6;
        // The plant kept its rate through the cut, and no step whose sample
        // went out while the link was down had its command. (Row r's flags
        // say what step r.tick - 1 did: the step answering the sample before r.)
        let in_cut: Vec<&TraceRow> = rows
            .windows(2)
            .filter(|w| w[0].episode == w[1].episode && w[0].sent_ns > down && w[0].sent_ns < up)
            .map(|w| &w[1])
            .collect();
        assert!(
            in_cut.len() as f64 > 0.8 * ms(up - down),
            "{} samples sent during the {:.0} ms cut: the plant did not keep its rate",
            in_cut.len(),
            ms(up - down)
        );
        assert!(
            in_cut.iter().all(|r| r.flags & flags::MISSED != 0),
            "a sample sent while the link was down got its command"
        );
        // Held, then the feedforward, then closed loop again.
        let silent = fault_after(&p, "controller_silent", going);
        let resumed = fault_after(&p, "closed_loop_resumed", silent["at_ns"].as_u64().unwrap());
        assert!(
            resumed["at_ns"].as_u64().unwrap() > up,
            "closed loop resumed before the link came back: {resumed}"
        );
        let fallback_in_cut = in_cut
            .iter()
            .filter(|r| r.flags & flags::FALLBACK != 0)
            .count();
        assert!(
            fallback_in_cut as i64 >= in_cut.len() as i64 - SILENT_TICKS,
            "{fallback_in_cut} of {} steps in the cut ran on the feedforward",
            in_cut.len()
        );
        // The half second after the resume is mostly closed loop.
        let resumed_ns = resumed["at_ns"].as_u64().unwrap();
        let after: Vec<&TraceRow> = rows
            .iter()
            .filter(|r| r.sent_ns > resumed_ns && r.sent_ns < resumed_ns + 500_000_000)
            .collect();
        let closed = after
            .iter()
            .filter(|r| applied_own_command(r) == Some(true));
        assert!(
            closed.count() > after.len() / 2,
            "after the resume most steps have their command again: {p}"
        );
        eprintln!(
            "link cut {:.0} ms: {} samples in the cut, {fallback_in_cut} on the feedforward; silent {:.1} ms after `ip link set down` began, closed loop {:.1} ms after up",
            ms(up - down),
            in_cut.len(),
            ms(silent["at_ns"].as_u64().unwrap() - going),
            ms(resumed["at_ns"].as_u64().unwrap() - up)
        );
    }
    eprintln!(
        "both cuts: missed {missed}, fallback {fallback}, held {}, stale {stale}, overruns {}",
        p["held"], p["overruns"]
    );
    // The commands the controller sent: applied in their tick, or counted
    // (stale: came after their tick; refused by the plant's checks), or
    // still in flight when an episode ended (at most one per episode).
    let sent = c["commands"].as_u64().unwrap();
    let rejected = p["rejected"].as_u64().unwrap();
    let counted = applied + stale + rejected;
    assert!(
        counted <= sent && sent - counted <= 2,
        "controller sent {sent}, plant applied {applied}, stale {stale}, rejected {rejected}: {p}"
    );
}

/// Every `delay_ns` of timing.csv (the measured round trip each command
/// acted with: `--apply-at arrival`), sorted, and the count of `lost` rows.
fn applied_delays(out: &Path) -> (Vec<u64>, u64) {
    let text = std::fs::read_to_string(out.join("timing.csv")).expect("timing.csv");
    let mut d = vec![];
    let mut lost = 0;
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        if f[3] == "lost" {
            lost += 1;
        }
        if let Ok(ns) = f[2].parse::<u64>() {
            d.push(ns);
        }
    }
    d.sort_unstable();
    (d, lost)
}

/// Issue 17 item 4: delay and loss on the path. The delay is real: a
/// user-space relay ([`Relay`]) in the plant's namespace listens on its
/// veth address and forwards to the plant, which listens on its loopback
/// only, so the controller's and the analyzer's links to the plant go
/// through it; it delays each direction by `D`, so a round trip grows by
/// 2 D. The loss is the plant's own hook (`--loss`: a command dropped at the
/// plant's actuator bus): dropping bytes of a TCP stream would corrupt it,
/// and this zenoh build has only the TCP link. The same realtime run
/// without the relay is the baseline. At 1 kHz a round trip of 2 D + ~0.3
/// ms is over the period: the commands miss their ticks, and the
/// latency-faithful plant (`--apply-at arrival`, docs/timing.md) applies
/// each at its measured arrival.
#[test]
fn a_delaying_relay_on_the_path_grows_the_round_trip_by_its_delay_and_the_realtime_plant_feels_it()
{
    const D: Duration = Duration::from_millis(1);
    let _serial = one_at_a_time();
    let net = Netns::new("dly");
    let mut g = Guard::new("netns-dly");
    let run = g.prepare("ndly", &[]);
    let realtime = ["--pacing", "realtime"];
    let base_out = run.out.join("direct");
    let base = start_direct(&mut g, &net, &run, &base_out, &realtime);
    let pb = base.finish(&mut g);
    let relay_at = format!("{PLANT_ADDR}:7459");
    let relay = Relay::start(Some(&net.plant), &relay_at, "127.0.0.1:7457", D);
    let relayed_out = run.out.join("relayed");
    let mut extra = realtime.to_vec();
    extra.extend(["--loss", "0.02"]);
    let relayed = start_three(
        &mut g,
        &net,
        &run,
        &relayed_out,
        [
            "tcp/127.0.0.1:7457",
            &format!("tcp/{relay_at}"),
            "tcp/127.0.0.1:7458",
        ],
        &extra,
    );
    let pr = relayed.finish(&mut g);
    let bytes = relay.forwarded.load(std::sync::atomic::Ordering::Relaxed);
    drop(relay);
    let sample = std::mem::size_of::<refspread::wire::StateSample<8, 3>>() as u64;
    assert!(
        bytes > 2 * 3001 * sample,
        "the relay forwarded {bytes} bytes: the run did not go through it"
    );
    for p in [&pb, &pr] {
        assert_eq!(p["samples"], 3001, "{p}");
    }
    // The round trip each command acted with grew by 2 D (medians).
    let (db, _) = applied_delays(&base_out);
    let (dr, lost) = applied_delays(&relayed_out);
    let median = |d: &[u64]| d[d.len() / 2];
    let grown = median(&dr) as f64 - median(&db) as f64;
    assert!(
        grown >= 0.9 * 2.0 * D.as_nanos() as f64,
        "the median round trip grew by {:.0} us with {D:?} each way (direct {} us, relayed {} us)",
        grown / 1e3,
        median(&db) / 1000,
        median(&dr) / 1000
    );
    let pct = |d: &[u64], q: f64| d[((d.len() - 1) as f64 * q) as usize] as f64 / 1e3;
    eprintln!(
        "delay {D:?} each way: round trip p50/p90/p99 direct {:.0}/{:.0}/{:.0} us, relayed {:.0}/{:.0}/{:.0} us; missed direct {}, relayed {}; overruns direct {}, relayed {}",
        pct(&db, 0.5),
        pct(&db, 0.9),
        pct(&db, 0.99),
        pct(&dr, 0.5),
        pct(&dr, 0.9),
        pct(&dr, 0.99),
        pb["missed"],
        pr["missed"],
        pb["overruns"],
        pr["overruns"]
    );
    // Over the 1 ms budget: the relayed run misses most ticks (counted),
    // and the loss hook's losses are counted in plant.json and timing.csv.
    let missed = |p: &Value| p["missed"].as_u64().unwrap();
    // (All 3000 but those where the plant itself was descheduled between
    // publishing and waiting long enough for the late command to be there.)
    assert!(
        missed(&pr) >= 2700 && missed(&pr) > missed(&pb),
        "missed ticks: direct {}, relayed {}",
        missed(&pb),
        missed(&pr)
    );
    // A `lost` row is a command that never acted: the hook's, the samples
    // the controller skipped (it answers the newest) or never got (a
    // realtime sample is dropped when zenoh's queue stays full: a stalled
    // sender thread under load), and at most one per tick of the round trip
    // still in flight when the episode ended.
    let hook = pr["lost_commands"].as_u64().unwrap();
    let c = json_file(&relayed_out.join("controller.json"));
    let unanswered = c["skipped"].as_u64().unwrap() + c["sample_gaps"].as_u64().unwrap();
    assert!(
        hook > 0 && lost >= hook + unanswered && lost <= hook + unanswered + 3,
        "{lost} lost rows, {unanswered} samples skipped or not received by the controller: {pr} {c}"
    );
    // The physics felt it: the commands act later, the trajectory differs.
    let e = |out: &Path| {
        json_file(&out.join("summary.json"))["episodes"][0]["e_r_final"]
            .as_f64()
            .unwrap()
    };
    eprintln!(
        "lost (--loss 0.02) {hook}, unanswered samples {unanswered}; final |e_R| direct {:.6}, relayed {:.6}",
        e(&base_out),
        e(&relayed_out)
    );
    assert_ne!(e(&base_out), e(&relayed_out), "the final tracking error");
}
