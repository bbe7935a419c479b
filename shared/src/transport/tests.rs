use super::*;
use crate::wire::{Command, Hello, Report, SCHEMA_VERSION, StateSample, hello_state, phase};
use std::time::Duration;

fn unique(tag: &str) -> String {
    format!("u{}-{tag}", std::process::id())
}

fn sample(tick: u64) -> StateSample<8, 3> {
    StateSample {
        t: tick as f64 * 1e-3,
        x: [tick as f64; 8],
        micro_index: 1,
        u_applied: [1.0; 3],
        sent_ns: 7,
        ..StateSample::blank(tick)
    }
}

/// Samples hold NaN (unused event slots): compare their bits.
fn digest(s: Option<StateSample<8, 3>>) -> Option<(u64, u64)> {
    s.map(|s| (s.science_digest(), s.sent_ns))
}

/// Removes a test run's files, also when the test fails.
struct Files(String);

impl Files {
    /// A run id of its own (tag + pid + counter), with no files left from
    /// an earlier test, and the guard that removes them at the end.
    fn fresh(tag: &str) -> (Self, String) {
        let id = unique(tag);
        remove_run_files(&id);
        (Files(id.clone()), id)
    }
}

impl Drop for Files {
    fn drop(&mut self) {
        remove_run_files(&self.0);
    }
}

fn command(tick: u64) -> Command<8, 3> {
    Command {
        feedback: [0.5; 3],
        sent_ns: 2,
        ..Command::zero(phase::MEASURABLE, tick, 1)
    }
}

fn identity(scenario_hash: u64) -> Identity {
    Identity {
        scenario_hash,
        bundle_hash: scenario_hash ^ 0xff,
        rate_hz: 1000.0,
        ticks: 3000,
        bundle_path: format!("bundle-{scenario_hash:016x}.rkyv"),
    }
}

#[test]
fn run_ids_are_checked_and_the_prefixes_of_different_runs_never_overlap() {
    for ok in ["run-1", "a_b", "X", &"x".repeat(MAX_RUN_ID_LEN)] {
        assert!(validate_run_id(ok).is_ok(), "{ok}");
    }
    for bad in [
        "",
        "a.b",
        "a/b",
        "a b",
        "ü",
        &"x".repeat(MAX_RUN_ID_LEN + 1),
    ] {
        assert!(
            matches!(validate_run_id(bad), Err(TransportError::Refused(_))),
            "{bad:?}"
        );
        assert!(Run::new(bad).is_err());
    }
    for other in ["a_b", "a-b", "ab", "a0"] {
        assert!(!run_prefix(other).starts_with(&run_prefix("a")), "{other}");
    }
    assert_eq!(
        run_root("r1"),
        std::path::PathBuf::from("/tmp/refspread/r1")
    );
    let run = Run::new("r1").unwrap();
    assert_eq!(
        run.service_name("state").unwrap().as_str(),
        "refspread/r1/state"
    );
}

#[test]
fn limits_hold_half_a_second_of_ticks_in_realtime_and_the_whole_lockstep_run() {
    let l = Limits::new(Pacing::Realtime, 10_000.0, 30_000, 1);
    assert_eq!((l.analyzer_buffer, l.wake_every), (5000, 50));
    let l = Limits::new(Pacing::Realtime, 1000.0, 3000, 1);
    assert_eq!((l.analyzer_buffer, l.wake_every), (1024, 5));
    let l = Limits::new(Pacing::Realtime, 100.0, 300, 1);
    assert_eq!((l.analyzer_buffer, l.wake_every), (301, 1));
    assert!(!l.flow_control);
    let l = Limits::new(Pacing::Lockstep, 1000.0, 3000, 1);
    // The whole run plus slack for refused extra messages.
    assert_eq!((l.analyzer_buffer, l.wake_every), (3001 + 64, 64));
    assert!(!l.flow_control, "the whole run fits");
    let l = Limits::new(Pacing::Lockstep, 1000.0, 3000, 12);
    assert_eq!(l.analyzer_buffer, 8192);
    assert!(l.flow_control);
    assert_eq!(
        (l.flow_check_every(), l.flow_high_water()),
        (64, 8192 - 128)
    );
    let l = Limits::new(Pacing::Lockstep, 1000.0, 5, 1);
    assert_eq!((l.analyzer_buffer, l.flow_check_every()), (6 + 64, 17));
    assert_eq!("realtime".parse::<Pacing>(), Ok(Pacing::Realtime));
    assert!("fast".parse::<Pacing>().unwrap_err().contains("lockstep"));
}

#[test]
fn a_mismatch_is_refused_naming_the_field_and_both_values() {
    let plant = identity(0x1234).hello(Role::Plant, Pacing::Lockstep, 1);
    let mut ctl = identity(0x1234).hello(Role::Controller, Pacing::Lockstep, 0);
    assert_eq!(compare(&ctl, "mine.rkyv", &plant), Ok(()));
    ctl.bundle_hash = 0xabcd;
    let msg = compare(&ctl, "mine.rkyv", &plant).unwrap_err();
    assert!(msg.starts_with("controller refuses the plant"), "{msg}");
    assert!(msg.contains("Bundle content hash"), "{msg}");
    assert!(
        msg.contains("000000000000abcd") && msg.contains("00000000000012cb"),
        "{msg}"
    );
    assert!(msg.contains("mine.rkyv"), "{msg}");
    let mut old = plant;
    old.schema = SCHEMA_VERSION + 1;
    assert!(
        compare(&ctl, "mine.rkyv", &old)
            .unwrap_err()
            .contains("wire schema version")
    );
    let mut other = plant;
    other.version[0] = b'9';
    assert!(
        compare(&ctl, "m", &other)
            .unwrap_err()
            .contains("refspread version")
    );
    let mut other = plant;
    other.scenario_hash = 1;
    assert!(
        compare(&ctl, "m", &other)
            .unwrap_err()
            .contains("scenario hash")
    );
}

#[test]
fn samples_and_commands_cross_between_nodes_and_the_runs_files_then_go_away() {
    let (_files, id) = Files::fresh("ports");
    let run = Run::new(&id).unwrap();
    {
        let limits = Limits::new(Pacing::Lockstep, 1000.0, 10, 1);
        let np = run.node(Role::Plant).unwrap();
        let nc = run.node(Role::Controller).unwrap();
        let na = run.node(Role::Analyzer).unwrap();
        let plant = PlantPorts::<8, 3>::open(&np, &run, &limits).unwrap();
        assert!(!plant.connections().missing_for_plant().is_empty());
        let ctl = ControllerPorts::<8, 3>::open(&nc, &run, &limits).unwrap();
        let an = AnalyzerPorts::<8, 3>::open(&na, &run, &limits).unwrap();
        assert_eq!(plant.connections().missing_for_plant(), Vec::<&str>::new());

        assert_eq!(plant.publish(&sample(0)).unwrap(), 2);
        assert_eq!(plant.notify_controller().unwrap(), 1);
        assert_eq!(plant.notify_analyzer().unwrap(), 1);
        assert_eq!(
            ctl.wait_state(Duration::from_secs(5)).unwrap(),
            Wake::Notified
        );
        assert_eq!(
            digest(ctl.receive_state().unwrap()),
            digest(Some(sample(0)))
        );
        assert!(ctl.receive_state().unwrap().is_none());
        assert_eq!(
            an.wait_batch(Duration::from_secs(5)).unwrap(),
            Wake::Notified
        );
        assert_eq!(digest(an.receive_state().unwrap()), digest(Some(sample(0))));

        assert_eq!(ctl.publish(&command(0)).unwrap(), 2);
        assert_eq!(ctl.notify_plant().unwrap(), 1);
        assert_eq!(
            plant.wait_command(Duration::from_secs(5)).unwrap(),
            Wake::Notified
        );
        assert_eq!(plant.receive_command().unwrap(), Some(command(0)));
        assert_eq!(an.receive_command().unwrap(), Some(command(0)));
        // Nothing pending: a wait times out (drained, no spin).
        assert_eq!(
            ctl.wait_state(Duration::from_millis(10)).unwrap(),
            Wake::Quiet
        );

        let me = std::process::id() as i32;
        assert_eq!(run.peer(Role::Controller), PeerState::Alive(me));
        assert_eq!(run.nodes().len(), 3);
        let files = run_files(&id);
        assert!(files.len() > 1, "{files:?}");
        assert!(files.iter().all(|f| {
            f.starts_with(run_root(&id))
                || f.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with(&run_prefix(&id))
        }));
        // Another run sees none of it.
        let other = Run::new(&unique("other")).unwrap();
        assert!(other.nodes().is_empty());
        assert!(!run.remove_files_if_unused(), "nodes are alive");
    }
    assert_eq!(run.peer(Role::Controller), PeerState::Absent);
    assert!(run.remove_files_if_unused());
    assert!(run_files(&id).is_empty(), "{:?}", run_files(&id));
}

#[test]
fn the_plant_paces_on_the_progress_of_each_batch_and_reports_go_to_viewers_only() {
    let (_files, id) = Files::fresh("progress");
    let run = Run::new(&id).unwrap();
    let limits = Limits::new(Pacing::Lockstep, 1000.0, 10, 1);
    let np = run.node(Role::Plant).unwrap();
    let na = run.node(Role::Analyzer).unwrap();
    let plant = PlantPorts::<8, 3>::open(&np, &run, &limits).unwrap();
    assert!(
        plant
            .connections()
            .missing_for_plant()
            .contains(&"progress publisher (analyzer)")
    );
    let an = AnalyzerPorts::<8, 3>::open(&na, &run, &limits).unwrap();
    assert!(
        !plant
            .connections()
            .missing_for_plant()
            .contains(&"progress publisher (analyzer)")
    );
    let report = |tick: u64| Report {
        schema: SCHEMA_VERSION,
        mode: 3,
        tick,
        t: tick as f64 * 1e-3,
        e_r: 0.25,
        e_euclid: 0.5,
        eps_z: 0.125,
        prediction_error: 0.0,
        round_trip_ns: 9000,
        analyzed: tick + 1,
    };
    // No viewer: a report reaches no one, and the plant (which reads
    // progress, not reports) sees nothing until the batch ends.
    assert_eq!(an.publish_report(&report(0)).unwrap(), 0);
    assert_eq!(plant.analyzer_progress().unwrap(), None);
    let nv = run.node(Role::Analyzer).unwrap();
    let viewer = ViewerPorts::open(&nv, &run, &limits, 16).unwrap();
    assert_eq!(an.publish_report(&report(1)).unwrap(), 1);
    assert_eq!(an.publish_report(&report(2)).unwrap(), 1);
    assert_eq!(viewer.receive_report().unwrap(), Some(report(1)));
    assert_eq!(viewer.receive_report().unwrap(), Some(report(2)));
    assert_eq!(viewer.receive_report().unwrap(), None);
    // Two batches: one progress message each, the plant takes the largest.
    assert_eq!(an.end_batch(2).unwrap(), 1);
    assert_eq!(an.end_batch(3).unwrap(), 1);
    assert_eq!(
        plant.wait_analyzer(Duration::from_secs(5)).unwrap(),
        Wake::Notified
    );
    assert_eq!(plant.analyzer_progress().unwrap(), Some(3));
    assert_eq!(plant.analyzer_progress().unwrap(), None, "drained");
    assert_eq!(
        viewer.receive_report().unwrap(),
        None,
        "progress is not a report"
    );
}

fn handshake_thread(
    id: String,
    role: Role,
    ident: Identity,
) -> std::thread::JoinHandle<Result<Hello>> {
    std::thread::spawn(move || {
        let run = Run::new(&id)?;
        let node = run.node(role)?;
        let mut hs = Handshake::open(
            &node,
            &run,
            ident.hello(role, Pacing::Realtime, 3),
            &ident.bundle_path,
        )?;
        match role {
            Role::Plant => hs
                .await_peers(Duration::from_millis(1500), Vec::new)
                .map(|p| p.controller),
            _ => {
                let h = hs.await_plant(Duration::from_secs(10))?;
                hs.announce(hello_state::READY)?;
                // Stay until the plant has seen us.
                std::thread::sleep(Duration::from_millis(300));
                Ok(h)
            }
        }
    })
}

#[test]
fn the_handshake_passes_the_pacing_on_and_refuses_another_bundle() {
    let (_files, id) = Files::fresh("hello");
    // The controller first, then the plant: any order works.
    let ctl = handshake_thread(id.clone(), Role::Controller, identity(7));
    std::thread::sleep(Duration::from_millis(100));
    let plant = handshake_thread(id.clone(), Role::Plant, identity(7));
    let bad = handshake_thread(id.clone(), Role::Analyzer, identity(8));
    let h = ctl.join().unwrap().unwrap();
    assert_eq!(h.role, crate::wire::role::PLANT);
    assert_eq!(
        (h.pacing, h.episodes, h.ticks),
        (Pacing::Realtime.wire(), 3, 3000)
    );
    match bad.join().unwrap() {
        Err(TransportError::Refused(msg)) => {
            assert!(msg.starts_with("analyzer refuses the plant"), "{msg}");
            assert!(
                msg.contains("0000000000000007") && msg.contains("0000000000000008"),
                "{msg}"
            );
        }
        other => panic!("{other:?}"),
    }
    // The plant never got a matching analyzer: a bounded wait naming what is missing.
    match plant.join().unwrap() {
        Err(TransportError::Timeout(msg)) => {
            assert!(
                msg.contains("the analyzer (start `refspread analyzer"),
                "{msg}"
            );
            assert!(!msg.contains("the controller ("), "{msg}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_spin_budget_takes_notifications_without_blocking_and_still_honours_the_timeout() {
    let (_files, id) = Files::fresh("spin");
    let run = Run::new(&id).unwrap();
    {
        let limits = Limits::new(Pacing::Lockstep, 1000.0, 10, 1);
        let np = run.node(Role::Plant).unwrap();
        let nc = run.node(Role::Controller).unwrap();
        let plant = PlantPorts::<8, 3>::open(&np, &run, &limits).unwrap();
        let ctl = ControllerPorts::<8, 3>::open(&nc, &run, &limits).unwrap();
        // The budget is process-wide; other tests only get a short poll before their waits.
        set_wait_spin_us(2000.0);
        assert_eq!(wait_spin_ns(), 2_000_000);

        // A pending notification is taken by the poll, and drained.
        assert_eq!(plant.notify_controller().unwrap(), 1);
        assert_eq!(
            ctl.wait_state(Duration::from_secs(5)).unwrap(),
            Wake::Notified
        );
        // Nothing pending, timeout inside the budget: Quiet after the timeout, not the budget.
        let t = std::time::Instant::now();
        assert_eq!(
            ctl.wait_state(Duration::from_micros(300)).unwrap(),
            Wake::Quiet
        );
        let e = t.elapsed();
        assert!(
            e >= Duration::from_micros(300) && e < Duration::from_millis(100),
            "{e:?}"
        );
        // Timeout beyond the budget: poll, then block for the rest.
        let t = std::time::Instant::now();
        assert_eq!(
            ctl.wait_state(Duration::from_millis(20)).unwrap(),
            Wake::Quiet
        );
        assert!(
            t.elapsed() >= Duration::from_millis(20),
            "{:?}",
            t.elapsed()
        );
        // The plant's precise command wait polls within the same budget.
        ctl.notify_plant().unwrap();
        assert_eq!(
            plant.wait_command(Duration::from_secs(5)).unwrap(),
            Wake::Notified
        );
        for timeout in [Duration::from_micros(300), Duration::from_millis(20)] {
            let t = std::time::Instant::now();
            assert_eq!(plant.wait_command(timeout).unwrap(), Wake::Quiet);
            let e = t.elapsed();
            assert!(
                e >= timeout && e < timeout + Duration::from_millis(100),
                "{e:?}"
            );
        }
        set_wait_spin_us(0.0);
        assert_eq!(wait_spin_ns(), 0);
        set_wait_spin_us(f64::NAN);
        assert_eq!(wait_spin_ns(), 0);
    }
}

/// The controller's ports opened on a thread of their own, which signals
/// when they are open and then either waits for the plant's notification
/// (returning what the wait gave) or ends without dropping them (`abandon`:
/// as if the process had been killed with its listener in place).
fn controller_thread(
    id: String,
    abandon: bool,
    ready: std::sync::mpsc::Sender<()>,
) -> std::thread::JoinHandle<Option<Wake>> {
    std::thread::spawn(move || {
        let run = Run::new(&id).unwrap();
        let node = run.node(Role::Controller).unwrap();
        let limits = Limits::new(Pacing::Lockstep, 1000.0, 10, 1);
        let ctl = ControllerPorts::<8, 3>::open(&node, &run, &limits).unwrap();
        ready.send(()).unwrap();
        if abandon {
            std::mem::forget(ctl);
            std::mem::forget(node);
            return None;
        }
        Some(ctl.wait_state(Duration::from_secs(20)).unwrap())
    })
}

#[test]
fn a_sleeping_listener_is_woken_and_a_listener_whose_thread_died_is_not_counted() {
    let (_files, id) = Files::fresh("futex");
    let run = Run::new(&id).unwrap();
    let limits = Limits::new(Pacing::Lockstep, 1000.0, 10, 1);
    let np = run.node(Role::Plant).unwrap();
    let plant = PlantPorts::<8, 3>::open(&np, &run, &limits).unwrap();
    // A listener asleep in its wait (given time to get there) is woken by a
    // notifier of another thread: the notifier's FUTEX_WAKE path.
    let (tx, rx) = std::sync::mpsc::channel();
    let waiting = controller_thread(id.clone(), false, tx);
    rx.recv().unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(plant.notify_controller().unwrap(), 1);
    assert_eq!(waiting.join().unwrap(), Some(Wake::Notified));
    // Its ports were dropped: nobody listens any more.
    assert_eq!(plant.notify_controller().unwrap(), 0);
    // A listener whose thread ended without dropping it (its process killed,
    // not yet cleaned up, still in the service's registry) is seen as gone
    // at the next notify: the plant's dead-peer detection.
    let (tx, rx) = std::sync::mpsc::channel();
    let gone = controller_thread(id.clone(), true, tx);
    rx.recv().unwrap();
    assert_eq!(gone.join().unwrap(), None);
    assert_eq!(plant.connections().state_listeners, 1);
    assert_eq!(plant.notify_controller().unwrap(), 0);
}

#[test]
fn process_alive_tells_living_processes_from_zombies_and_the_gone() {
    assert!(crate::transport::process_alive(std::process::id()));
    let mut sleeper = std::process::Command::new("sleep")
        .arg("5")
        .spawn()
        .unwrap();
    assert!(crate::transport::process_alive(sleeper.id()));
    sleeper.kill().unwrap();
    // Killed but not reaped: a zombie, not alive.
    let pid = sleeper.id();
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while crate::transport::process_alive(pid) && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        !crate::transport::process_alive(pid),
        "a zombie counts as alive"
    );
    sleeper.wait().unwrap();
    assert!(!crate::transport::process_alive(pid));
}

#[test]
fn pinning_to_a_cpu_beyond_the_cpu_set_is_an_error_not_a_panic() {
    let e = pin_to_cpu(libc::CPU_SETSIZE as usize).unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{e}");
    assert!(pin_to_cpu(usize::MAX).is_err());
}

/// A system chooser that reports what it was handed.
struct Which;

impl BundleVisitor for Which {
    type Output = (&'static str, usize, usize);
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        _: crate::bundle::LoadedBundle<NX, NU>,
        _: Y::Scenario,
    ) -> Result<Self::Output>
    where
        Y: crate::system::System<NQ, NX, NC, NU>,
    {
        Ok((Y::ID.name(), NX, NU))
    }
}

#[test]
fn a_bundle_header_chooses_its_system_and_a_foreign_or_missized_one_is_refused() {
    let dir = std::env::temp_dir().join(unique("header"));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = crate::scenario::Scenario::builtin("thesis").unwrap();
    let bundle = crate::system::PlankBlockSetup::new(&scenario)
        .unwrap()
        .bundle();
    let write = |name: &str, b: &crate::bundle::Bundle| {
        let p = dir.join(name);
        b.write(&p).unwrap();
        p
    };
    let good = write("good.rkyv", &bundle);
    assert_eq!(with_bundle(&good, Which).unwrap(), ("plank-block", 8, 3));
    let mut foreign = bundle.clone();
    foreign.model = "unicycle".into();
    let e = with_bundle(&write("foreign.rkyv", &foreign), Which).unwrap_err();
    assert!(e.to_string().contains("\"unicycle\""), "{e}");
    assert!(
        e.to_string().contains("tripod"),
        "names the known systems: {e}"
    );
    // A plank-block Bundle relabelled as the tripod: its sizes are not the tripod's.
    let mut relabelled = bundle;
    relabelled.model = "tripod".into();
    let e = with_bundle(&write("relabelled.rkyv", &relabelled), Which).unwrap_err();
    assert!(e.to_string().contains("nx=14"), "{e}");
    assert!(e.to_string().contains("nx=8"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn locators_are_tcp_host_port_and_anything_else_is_refused_naming_the_form() {
    for ok in [
        "tcp/127.0.0.1:7447",
        "tcp/0.0.0.0:1",
        "tcp/host-b.lab:65535",
        "tcp/[::1]:7447",
    ] {
        assert_eq!(parse_locator(ok).as_deref(), Ok(ok));
    }
    for bad in [
        "",
        "127.0.0.1:7447",
        "udp/127.0.0.1:7447",
        "tcp/127.0.0.1",
        "tcp/:7447",
        "tcp/127.0.0.1:0",
        "tcp/127.0.0.1:65536",
        "tcp/127.0.0.1:x",
    ] {
        let e = parse_locator(bad).expect_err(bad);
        assert!(e.contains("tcp/HOST:PORT") && e.contains(bad), "{e}");
    }
    assert!("zenoh".parse::<TransportKind>() == Ok(TransportKind::Zenoh));
    let e = "shm".parse::<TransportKind>().expect_err("unknown");
    assert!(e.contains("iceoryx2 or zenoh"), "{e}");
}

#[test]
fn every_event_service_has_the_one_event_id_it_uses_so_a_wait_drains_one_counter() {
    // A listener's wait swaps every event id's counter up to the service's
    // largest (iceoryx2's default: 255, so 256 atomic swaps per wait); all
    // notifications carry id 0.
    use iceoryx2::service::port_factory::PortFactory as _;
    let (_files, id) = Files::fresh("evid");
    let run = Run::new(&id).unwrap();
    let limits = Limits::new(Pacing::Lockstep, 1000.0, 10, 1);
    let np = run.node(Role::Plant).unwrap();
    let _plant = PlantPorts::<8, 3>::open(&np, &run, &limits).unwrap();
    for leaf in ["state", "command", "analyzer", "report"] {
        let service = np
            .service_builder(&run.service_name(leaf).unwrap())
            .event()
            .open()
            .unwrap_or_else(|e| panic!("event service {leaf}: {e:?}"));
        assert_eq!(service.static_config().event_id_max_value(), 0, "{leaf}");
    }
}
