//! Helpers for the pipeline tests: start real processes, and on drop (also
//! when a test fails) kill and reap every one of them and remove the run's
//! iceoryx2 files (`/tmp/refspread/<run-id>`, `/dev/shm/rs.<run-id>.*`) and
//! the scratch directory.

use refspread::bundle::LoadedBundle;
use refspread::sim::SimOptions;
use refspread::system::{Setup, System};
use refspread::transport::{BundleVisitor, remove_run_files, run_files, with_bundle};
use refspread_bench::inprocess::InProcess;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The launcher under test.
pub const EXE: &str = env!("CARGO_BIN_EXE_refspread");

static SEQ: AtomicUsize = AtomicUsize::new(0);

/// What a finished process left.
#[derive(Debug)]
pub struct Finished {
    /// Exit code (128 + signal when killed).
    pub code: i32,
    /// Its standard output.
    pub stdout: String,
    /// Its standard error.
    pub stderr: String,
}

impl Finished {
    /// stdout as one JSON object.
    pub fn json(&self) -> Value {
        serde_json::from_str(self.stdout.trim()).unwrap_or_else(|e| {
            panic!(
                "stdout is not one JSON object ({e}):\n{}\nstderr:\n{}",
                self.stdout, self.stderr
            )
        })
    }

    /// Assert exit code 0.
    pub fn ok(self) -> Self {
        assert_eq!(
            self.code, 0,
            "exit code {}\nstdout:\n{}\nstderr:\n{}",
            self.code, self.stdout, self.stderr
        );
        self
    }
}

struct Proc {
    name: String,
    child: Option<Child>,
    stdout: PathBuf,
    stderr: PathBuf,
}

/// A `refspread run` started by [`Guard::start_run`].
pub struct Launched {
    /// Its run id.
    pub id: String,
    /// Its `--out` directory.
    pub out: PathBuf,
    /// Its index for [`Guard::wait`] and [`Guard::pid`].
    pub index: usize,
}

/// One test's processes, run ids and scratch directory, cleaned up on drop.
pub struct Guard {
    /// Scratch directory (removed on drop).
    pub dir: PathBuf,
    run_ids: Vec<String>,
    procs: Vec<Proc>,
}

impl Guard {
    /// A fresh scratch directory for test `tag`.
    pub fn new(tag: &str) -> Guard {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("pipeline-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        Guard {
            dir,
            run_ids: vec![],
            procs: vec![],
        }
    }

    /// A run id unique to this test process; its files are removed on drop.
    pub fn run_id(&mut self, tag: &str) -> String {
        let id = format!(
            "t{}-{tag}-{}",
            std::process::id(),
            SEQ.fetch_add(1, Ordering::Relaxed)
        );
        remove_run_files(&id);
        self.run_ids.push(id.clone());
        id
    }

    /// Start `refspread run --run-id <fresh id for tag> --out <dir>/out <extra...>`
    /// as `launcher`.
    pub fn start_run(&mut self, tag: &str, extra: &[&str]) -> Launched {
        self.start_launcher("run", tag, extra)
    }

    /// Start `refspread <command> --run-id <fresh id for tag> --out <dir>/out
    /// <extra...>` (a launcher command: `run`, `soak`) as `command`.
    pub fn start_launcher(&mut self, command: &str, tag: &str, extra: &[&str]) -> Launched {
        let id = self.run_id(tag);
        let out = self.dir.join("out");
        let out_s = out.to_string_lossy().into_owned();
        let mut args = vec![command, "--run-id", &id, "--out", &out_s];
        args.extend_from_slice(extra);
        let name = if command == "run" {
            "launcher"
        } else {
            command
        };
        let index = self.start(name, &args);
        Launched { id, out, index }
    }

    /// Start `refspread args...` as `name` (stdout/stderr into files).
    pub fn start<S: AsRef<std::ffi::OsStr>>(&mut self, name: &str, args: &[S]) -> usize {
        self.start_env(name, args, &[])
    }

    /// [`Guard::start`] with extra environment variables (the test-only hooks).
    pub fn start_env<S: AsRef<std::ffi::OsStr>>(
        &mut self,
        name: &str,
        args: &[S],
        env: &[(&str, &str)],
    ) -> usize {
        self.start_program(name, EXE, args, env)
    }

    /// Start `program args...` as `name` (e.g. `ip netns exec NS refspread ...`,
    /// which execs refspread: the process is refspread's).
    pub fn start_program<S: AsRef<std::ffi::OsStr>>(
        &mut self,
        name: &str,
        program: &str,
        args: &[S],
        env: &[(&str, &str)],
    ) -> usize {
        let stdout = self.dir.join(format!("{name}.stdout"));
        let stderr = self.dir.join(format!("{name}.stderr"));
        let child = Command::new(program)
            .args(args)
            .envs(env.iter().copied())
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).expect("stdout file"))
            .stderr(std::fs::File::create(&stderr).expect("stderr file"))
            .spawn()
            .expect("start refspread");
        self.procs.push(Proc {
            name: name.to_owned(),
            child: Some(child),
            stdout,
            stderr,
        });
        self.procs.len() - 1
    }

    /// A run id and a Bundle from `refspread prepare --out <dir>/out extra...`,
    /// for a test that starts the processes one by one.
    pub fn prepare(&mut self, tag: &str, extra: &[&str]) -> Prepared {
        let id = self.run_id(tag);
        let out = self.dir.join("out");
        let out_s = out.to_string_lossy().into_owned();
        let mut args = vec!["prepare", "--out", &out_s];
        args.extend_from_slice(extra);
        self.run("prepare", &args, Duration::from_secs(120)).ok();
        let bundle = bundle_in(&out).to_string_lossy().into_owned();
        Prepared {
            id,
            out,
            out_s,
            bundle,
        }
    }

    /// The process id of process `i`.
    pub fn pid(&self, i: usize) -> i32 {
        self.procs[i].child.as_ref().expect("running").id() as i32
    }

    /// Wait for process `i` (killing it and failing the test after `timeout`).
    pub fn wait(&mut self, i: usize, timeout: Duration) -> Finished {
        let p = &mut self.procs[i];
        let mut child = p.child.take().expect("not waited yet");
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(s) = child.try_wait().expect("try_wait") {
                break Some(s);
            }
            if Instant::now() >= deadline {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let read = |f: &Path| std::fs::read_to_string(f).unwrap_or_default();
        let (stdout, stderr) = (read(&p.stdout), read(&p.stderr));
        let Some(status) = status else {
            panic!(
                "{} did not finish within {timeout:?}; killed.\nstdout:\n{stdout}\nstderr:\n{stderr}",
                p.name
            );
        };
        use std::os::unix::process::ExitStatusExt;
        Finished {
            code: status
                .code()
                .unwrap_or_else(|| 128 + status.signal().unwrap_or(0)),
            stdout,
            stderr,
        }
    }

    /// Start and wait.
    pub fn run(&mut self, name: &str, args: &[&str], timeout: Duration) -> Finished {
        let i = self.start(name, args);
        self.wait(i, timeout)
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        for p in &mut self.procs {
            if let Some(mut c) = p.child.take() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        // Grandchildren (started by `refspread run`) die with their parent
        // (PR_SET_PDEATHSIG); give them a moment, then kill any that did not.
        for id in &self.run_ids {
            let deadline = Instant::now() + Duration::from_secs(3);
            while !processes_of_run(id).is_empty() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            for pid in processes_of_run(id) {
                // SAFETY: kill has no memory effects.
                unsafe { libc::kill(pid, libc::SIGKILL) };
            }
            remove_run_files(id);
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Processes whose command line contains `--run-id <id>`.
pub fn processes_of_run(id: &str) -> Vec<i32> {
    let needle = format!("--run-id\0{id}\0");
    let mut out = vec![];
    if let Ok(dir) = std::fs::read_dir("/proc") {
        for e in dir.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
                continue;
            };
            if let Ok(cmd) = std::fs::read(e.path().join("cmdline"))
                && String::from_utf8_lossy(&cmd).contains(&needle)
            {
                out.push(pid);
            }
        }
    }
    out
}

/// Assert that nothing of run `id` is left: no process, no iceoryx2 file.
pub fn assert_run_gone(id: &str) {
    let deadline = Instant::now() + Duration::from_secs(3);
    while !processes_of_run(id).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        processes_of_run(id).is_empty(),
        "processes of run {id} are left: {:?}",
        processes_of_run(id)
    );
    assert!(
        run_files(id).is_empty(),
        "iceoryx2 files of run {id} are left: {:?}",
        run_files(id)
    );
}

/// One row of `plant-trace.csv`.
pub struct TraceRow {
    pub episode: u32,
    pub tick: u64,
    /// `wire::flags` of the step that produced this sample.
    pub flags: u32,
    /// The tick of the command in force at the step's end (-1: none, FALLBACK).
    pub command_tick: i64,
    pub digest: u64,
    pub sent_ns: u64,
}

/// The rows of `plant-trace.csv` in `out`.
pub fn plant_trace(out: &Path) -> Vec<TraceRow> {
    let text = std::fs::read_to_string(out.join("plant-trace.csv")).expect("plant-trace.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            TraceRow {
                episode: f[0].parse().expect("episode"),
                tick: f[1].parse().expect("tick"),
                flags: f[3].parse().expect("flags"),
                command_tick: f[8].parse().expect("command_tick"),
                digest: u64::from_str_radix(f[9], 16).expect("digest"),
                sent_ns: f[10].parse().expect("sent_ns"),
            }
        })
        .collect()
}

/// The only Bundle file in `dir`.
/// What [`Guard::prepare`] made: the run id, the output directory and the Bundle.
pub struct Prepared {
    pub id: String,
    pub out: PathBuf,
    pub out_s: String,
    pub bundle: String,
}

impl Prepared {
    /// `role --run-id <id> --bundle <bundle>`, then `extra`.
    pub fn args(&self, role: &str, extra: &[&str]) -> Vec<String> {
        [role, "--run-id", &self.id, "--bundle", &self.bundle]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    }
}

pub fn bundle_in(dir: &Path) -> PathBuf {
    let mut b: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("out dir")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "rkyv"))
        .collect();
    assert_eq!(b.len(), 1, "one Bundle in {}: {b:?}", dir.display());
    b.pop().expect("one")
}

/// The science digests of an in-process direct run of the Bundle's
/// scenario, for whichever system its header names.
pub fn in_process_digests(bundle: &Path) -> Vec<u64> {
    struct Digests;
    impl BundleVisitor for Digests {
        type Output = Vec<u64>;
        fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
            self,
            b: LoadedBundle<NX, NU>,
            scenario: Y::Scenario,
        ) -> refspread::transport::Result<Vec<u64>>
        where
            Y: System<NQ, NX, NC, NU>,
        {
            let setup = Setup::<Y, NQ, NX, NC, NU>::new(&scenario).expect("setup");
            let (direction, eps) = setup.perturbation();
            let x0 = setup.initial_state(eps, &direction);
            Ok(InProcess {
                setup: &setup,
                bundle: &b,
                sim: SimOptions::default(),
                strategy: setup.control().unspecified,
            }
            .run_direct(x0)
            .digests())
        }
    }
    with_bundle(bundle, Digests).expect("bundle")
}

/// Assert that the plant's trace in `out` holds `episodes` episodes, each
/// bit-identical to the in-process run of the Bundle in `out`.
pub fn assert_bit_identical(out: &Path, episodes: u32) {
    let reference = in_process_digests(&bundle_in(out));
    let rows = plant_trace(out);
    for ep in 1..=episodes {
        let got: Vec<u64> = rows
            .iter()
            .filter(|r| r.episode == ep)
            .map(|r| r.digest)
            .collect();
        assert_eq!(got.len(), reference.len(), "episode {ep}: sample count");
        if let Some(k) = got.iter().zip(&reference).position(|(a, b)| a != b) {
            panic!("episode {ep}: the plant trace differs from the in-process run at tick {k}");
        }
    }
    assert!(rows.iter().all(|r| r.episode >= 1 && r.episode <= episodes));
}

/// The thesis scenario with contact gains K_p = K_d = `k`, written to `dir`.
pub fn scenario_with_contact_gains(dir: &Path, k: f64) -> PathBuf {
    let text = refspread::scenario::THESIS_TOML.replace(
        "contact = { kp = 40.0, kd = 40.0 }",
        &format!("contact = {{ kp = {k:?}, kd = {k:?} }}"),
    );
    assert!(
        text.contains(&format!("kp = {k:?}")),
        "the thesis TOML changed"
    );
    let path = dir.join(format!("contact-{k}.toml"));
    std::fs::write(&path, text).expect("scenario file");
    path
}

/// The tick loops of all three processes allocated nothing: counted by the
/// binaries' counting allocator from episode 2 on (episode 1 grows the
/// buffers), iceoryx2's loans and sends included; a run of at least two
/// episodes (`run --json`).
pub fn assert_no_tick_allocations(j: &Value) {
    for role in ["plant", "controller", "analyzer"] {
        let per_tick = j["allocations_per_tick"][role].as_f64();
        assert_eq!(per_tick, Some(0.0), "{role}: allocations per tick ({j})");
    }
}

/// The `latency_us` hops every report must have.
pub const HOPS: [&str; 5] = [
    "plant_to_controller",
    "controller_compute",
    "controller_to_plant",
    "round_trip",
    "analyzer_lag",
];

/// Every hop has percentiles (finite, ordered, from a non-empty histogram).
pub fn assert_latency_complete(j: &Value) {
    for hop in HOPS {
        let h = &j["latency_us"][hop];
        let v: Vec<f64> = ["p50", "p90", "p99", "p999", "max"]
            .iter()
            .map(|k| {
                h[k].as_f64()
                    .unwrap_or_else(|| panic!("latency_us.{hop}.{k} missing: {j}"))
            })
            .collect();
        assert!(h["count"].as_u64().unwrap_or(0) > 0, "{hop}: no values");
        assert!(v.iter().all(|x| x.is_finite() && *x > 0.0), "{hop}: {v:?}");
        assert!(
            v.windows(2).all(|w| w[0] <= w[1]),
            "{hop} not ordered: {v:?}"
        );
    }
}
