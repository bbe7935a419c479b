//! `refspread run`: the three-process pipeline on one machine.
//!
//! How it works:
//! 1. Resolve the scenario (`--scenario/--case/--eps/--rate`) and write its
//!    Bundle into `--out`, or load `--bundle FILE` (and refuse options that
//!    contradict it).
//! 2. Remove whatever a crashed earlier run with the same `--run-id` left
//!    (refusing if that run is still alive), then start this executable's
//!    `plant`, `controller` and `analyzer` subcommands with the run id, the
//!    Bundle and the out directory. Each child gets SIGTERM if the launcher
//!    dies (no orphans).
//! 3. Wait for all three. The first failure, or Ctrl-C/SIGTERM, stops the
//!    others (SIGTERM, SIGKILL after 3 s); in every case the run's iceoryx2
//!    files (`/tmp/refspread/<run-id>`, `/dev/shm/rs.<run-id>.*`) are removed.
//! 4. Read `plant.json`, `plant-trace.csv` and `summary.json`; in lockstep
//!    compare every episode's plant trace, digest by digest, with an
//!    in-process direct run of the same scenario; print the latency table
//!    and the science summary, or one JSON object (`--json`).

use super::prepare::{ScenarioArgs, prepare_bundle_with};
use super::report::{
    ScenarioSummary, add_reliability, compare_with_in_process, read_plant_trace, read_run_files,
    run_json, run_text,
};
use super::spawn::{Children, Restart, Waited};
use crate::error::CliError;
use refspread::bundle::{BundleFile, LoadedBundle};
use refspread::system::{Setup, System};
use refspread::transport::{
    BundleVisitor, Pacing, Role, Run, TransportArgs, TransportKind, allowed_cpus, default_out_dir,
    install_signal_handlers, remove_run_files, validate_run_id, with_bundle,
};
use refspread_plant::shell::TimingArgs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// `refspread run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// `lockstep` (the plant waits for each command: deterministic, checked bit for bit against
    /// the in-process runner) or `realtime` (ticks at the control rate on absolute deadlines).
    #[arg(long, default_value = "lockstep")]
    pub pacing: Pacing,
    /// Episodes to run back to back.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Output directory [default: refspread-out/<run-id>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run id: names the services (refspread/<run-id>/...) and the iceoryx2 files; runs with
    /// different ids never interfere [default: r<pid>-<unix seconds>].
    #[arg(long)]
    pub run_id: Option<String>,
    /// Use this Bundle (from `refspread prepare`) instead of building one.
    #[arg(long)]
    pub bundle: Option<PathBuf>,
    #[command(flatten)]
    pub process: ProcessArgs,
    /// Seconds the processes wait for each other at start-up.
    #[arg(long, default_value_t = 30.0)]
    pub connect_timeout: f64,
    /// Do not restart the controller or the analyzer when it dies mid-run (the plant then
    /// carries on without it: feedforward only for a dead controller).
    #[arg(long)]
    pub no_restart: bool,
    /// Restart the controller (and, separately, the analyzer) at most this many times.
    #[arg(long, default_value_t = 3)]
    pub max_restarts: u32,
    #[command(flatten)]
    pub timing: TimingArgs,
    /// `--transport zenoh`: the plant listens on `--listen` (default a free loopback port), the
    /// controller on a free loopback port; the controller connects to the plant, the analyzer
    /// to both, everyone also to `--connect` (docs/multi-host.md).
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Print one JSON object (keys: ticks, lost, late, missed, fallback, latency_us, e_R_final,
    /// pred_err_max_after_impact, peak_ratio_euclid_over_rs, bit_identical_to_in_process, ...).
    #[arg(long)]
    pub json: bool,
}

/// Where the pipeline's processes run and how they wait: shared by `run`,
/// `latency` and `soak`.
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessArgs {
    /// CPU placement: `auto` (plant and controller share the first allowed CPU, the analyzer gets
    /// the second: a hand-off on one vCPU avoids waking an idle vCPU, 30-110 us here; at 10 kHz
    /// this cut late ticks from 60 % to 5 %), `none`, or three CPU numbers `P,C,A`. A timer-only
    /// loop (`latency`, `soak`) runs on the plant's CPU.
    #[arg(long, alias = "cpu-affinity", default_value = "auto")]
    pub pin: String,
    /// Realtime: the plant sleeps until this many microseconds before each deadline, then spins
    /// on the clock (capped at a quarter period; 0: sleep only). With at least 75 us it
    /// integrates the tick inside that window, in time it would otherwise spin
    /// (`integrated_in_spin_window` in `run --json`).
    #[arg(long, default_value_t = 100.0)]
    pub spin_us: f64,
    /// Plant and controller: poll the event, yielding between polls, for up to this many
    /// microseconds before blocking on it (bounded spin-then-block; 0: block at once).
    /// Default: 20 in lockstep (plant and controller hand their shared CPU to each other
    /// without a sleep and wake-up: `--max` round trip p90 16 -> 10 us, and less CPU), 0 in
    /// realtime (a yield gives a busy process on the CPU a whole time slice; at 10 kHz 50
    /// cut late ticks from about 45 % to about 12 % in issue 6's runs, for about 1 s of CPU
    /// per 3 s; since the event services carry one id, 5-12 % are late without it).
    /// Measured with `refspread latency` (BENCHMARKS.md).
    #[arg(long, value_name = "US")]
    pub wait_spin_us: Option<f64>,
    /// Run every process with SCHED_FIFO at this priority (1-99; needs CAP_SYS_NICE or an
    /// RLIMIT_RTPRIO; refused with exit code 2 when not permitted).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=99))]
    pub rt_priority: Option<u32>,
}

impl ProcessArgs {
    /// Check the options, switch this process (and so the processes it
    /// starts) to SCHED_FIFO if asked, and return the CPU of plant,
    /// controller and analyzer.
    pub fn apply(&self) -> Result<[Option<usize>; 3], CliError> {
        if let Some(us) = self.wait_spin_us
            && !(us.is_finite() && (0.0..=1e6).contains(&us))
        {
            return Err(CliError::bad(format!(
                "--wait-spin-us {us}: must be in [0, 1e6] microseconds"
            )));
        }
        if let Some(p) = self.rt_priority {
            crate::latency::set_rt_priority(p)?;
        }
        placement(&self.pin)
    }

    /// The plant's and the controller's spin budget [us]: `--wait-spin-us`,
    /// or the pacing's default ([`Pacing::default_wait_spin_us`]).
    pub fn wait_spin_us(&self, pacing: Pacing) -> f64 {
        pacing.wait_spin_us(self.wait_spin_us)
    }
}

fn placement(pin: &str) -> Result<[Option<usize>; 3], CliError> {
    match pin {
        "none" => Ok([None; 3]),
        "auto" => {
            let cpus = allowed_cpus();
            Ok(if cpus.len() >= 2 {
                [Some(cpus[0]), Some(cpus[0]), Some(cpus[1])]
            } else {
                [None; 3]
            })
        }
        list => {
            let v: Vec<usize> = list
                .split(',')
                .map(|c| c.trim().parse::<usize>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    CliError::bad(format!(
                        "--pin {list}: expected auto, none or three CPU numbers P,C,A"
                    ))
                })?;
            if v.len() != 3 {
                return Err(CliError::bad(format!(
                    "--pin {list}: expected three CPU numbers P,C,A"
                )));
            }
            let allowed = allowed_cpus();
            if let Some(cpu) = v.iter().find(|c| !allowed.contains(c)) {
                let allowed: Vec<String> = allowed.iter().map(|c| c.to_string()).collect();
                return Err(CliError::bad(format!(
                    "--pin {list}: this process may not run on CPU {cpu} (it may on {})",
                    allowed.join(",")
                )));
            }
            Ok([Some(v[0]), Some(v[1]), Some(v[2])])
        }
    }
}

pub(crate) fn role_command(
    exe: &Path,
    role: Role,
    run_id: &str,
    bundle: &Path,
    out: &Path,
    cpu: Option<usize>,
    args: &RunArgs,
) -> Command {
    let mut c = Command::new(exe);
    c.arg(role.name())
        .arg("--run-id")
        .arg(run_id)
        .arg("--bundle")
        .arg(bundle)
        .arg("--connect-timeout")
        .arg(args.connect_timeout.to_string())
        .arg("--quiet")
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    c.arg("--out").arg(out);
    if role != Role::Analyzer {
        c.arg("--wait-spin-us")
            .arg(args.process.wait_spin_us(args.pacing).to_string());
    }
    if role == Role::Plant {
        c.arg("--pacing")
            .arg(args.pacing.as_str())
            .arg("--episodes")
            .arg(args.episodes.to_string())
            .arg("--spin-us")
            .arg(args.process.spin_us.to_string())
            .args(args.timing.to_args());
    }
    if role == Role::Controller {
        c.arg("--controller").arg(args.timing.controller.as_str());
    }
    if let Some(cpu) = cpu {
        c.arg("--cpu").arg(cpu.to_string());
    }
    c
}

/// A loopback TCP port nobody listens on now (bound, then released).
fn free_port() -> Result<u16, CliError> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| CliError::internal(format!("no free loopback port for zenoh: {e}")))
}

/// Where a listener on `locator` is reached from this host (`0.0.0.0` and
/// `[::]` listen on every address; loopback reaches them).
fn reachable(locator: &str) -> String {
    locator
        .replace("tcp/0.0.0.0:", "tcp/127.0.0.1:")
        .replace("tcp/[::]:", "tcp/[::1]:")
}

/// Each process's transport flags for `args` on this host. zenoh: the plant
/// listens on `--listen` (default a free loopback port), the controller on a
/// free loopback port; the controller connects to the plant, the analyzer to
/// both (a full mesh, no routing through a peer), all also to `--connect`.
fn transport_per_role(args: &TransportArgs) -> Result<[TransportArgs; 3], CliError> {
    args.check()?;
    if args.transport == TransportKind::Iceoryx2 {
        return Ok([args.clone(), args.clone(), args.clone()]);
    }
    let plant_listen = if args.listen.is_empty() {
        vec![format!("tcp/127.0.0.1:{}", free_port()?)]
    } else {
        args.listen.clone()
    };
    let controller_listen = format!("tcp/127.0.0.1:{}", free_port()?);
    let to_plant: Vec<String> = plant_listen.iter().map(|l| reachable(l)).collect();
    let with = |listen: Vec<String>, mut connect: Vec<String>| {
        connect.extend(args.connect.iter().cloned());
        TransportArgs {
            transport: TransportKind::Zenoh,
            listen,
            connect,
        }
    };
    let mut to_both = to_plant.clone();
    to_both.push(controller_listen.clone());
    Ok([
        with(plant_listen, vec![]),
        with(vec![controller_listen], to_plant),
        with(vec![], to_both),
    ])
}

pub(crate) fn default_run_id() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format!("r{}-{secs}", std::process::id())
}

/// `refspread run`.
pub fn main(args: &RunArgs) -> Result<(), CliError> {
    let j = execute(args)?;
    if args.json {
        println!("{j}");
    } else {
        print!("{}", run_text(&j));
    }
    Ok(())
}

/// Run the pipeline and return the `run --json` object (also used by `refspread latency`).
pub fn execute(args: &RunArgs) -> Result<serde_json::Value, CliError> {
    install_signal_handlers();
    args.transport.check()?;
    let pins = args.process.apply()?;
    let run_id = args.run_id.clone().unwrap_or_else(default_run_id);
    validate_run_id(&run_id)?;
    let out = args.out.clone().unwrap_or_else(|| default_out_dir(&run_id));
    crate::output::ensure_dir(&out)?;

    // The Bundle.
    let bundle_path = match &args.bundle {
        Some(p) => {
            if args.scenario.gains.gains.is_some() {
                return Err(CliError::bad(format!(
                    "--gains: the Bundle {} already carries its gains; drop --gains, or --bundle to build one (or `refspread prepare --gains FILE`)",
                    p.display()
                )));
            }
            if args.scenario.any() {
                let wanted = args.scenario.resolve()?.hash64();
                let got = BundleFile::open(p)
                    .and_then(|f| f.header())
                    .map(|h| h.scenario_hash)
                    .map_err(|e| CliError::bad(e.to_string()))?;
                if got != wanted {
                    return Err(CliError::bad(format!(
                        "--bundle {} was built for scenario hash {got:016x}, but --scenario/--case/--eps/--rate give {wanted:016x}; drop those options or rebuild the Bundle with `refspread prepare`",
                        p.display(),
                    )));
                }
            }
            p.clone()
        }
        None => {
            let scenario = args.scenario.resolve()?;
            PathBuf::from(
                prepare_bundle_with(&scenario, args.scenario.gains.gains.as_deref(), &out)?.path,
            )
        }
    };
    with_bundle(
        &bundle_path,
        Launch {
            args,
            run_id: &run_id,
            bundle_path: &bundle_path,
            out: &out,
            pins,
        },
    )?
}

/// The launcher's work once the Bundle's system is known.
struct Launch<'a> {
    args: &'a RunArgs,
    run_id: &'a str,
    bundle_path: &'a Path,
    out: &'a Path,
    pins: [Option<usize>; 3],
}

impl BundleVisitor for Launch<'_> {
    type Output = Result<serde_json::Value, CliError>;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        bundle: LoadedBundle<NX, NU>,
        scenario: Y::Scenario,
    ) -> refspread::transport::Result<Self::Output>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        Ok(self.run::<Y, NQ, NX, NC, NU>(&bundle, &scenario))
    }
}

impl Launch<'_> {
    fn run<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        &self,
        bundle: &LoadedBundle<NX, NU>,
        scenario: &Y::Scenario,
    ) -> Result<serde_json::Value, CliError>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        let args = self.args;
        // Timing options checked here too, so that a bad one is one line before any process.
        let timing = args
            .timing
            .resolve(bundle, args.pacing)
            .map_err(CliError::bad)?;
        // A perturbation that starts outside the validity domain: one line, before any process.
        let setup =
            Setup::<Y, NQ, NX, NC, NU>::new(scenario).map_err(|e| CliError::bad(e.to_string()))?;
        crate::common::initial_state(&setup, setup.perturbation().1)?;

        let restarts = launch(
            args,
            self.run_id,
            self.bundle_path,
            self.out,
            self.pins,
            &[],
        )?;

        let files = read_run_files(self.out)?;
        let trace = read_plant_trace(&self.out.join("plant-trace.csv"))?;
        let bit_identical = if args.pacing == Pacing::Lockstep {
            Some(compare_with_in_process(&setup, bundle, &trace, &timing)?)
        } else {
            None
        };
        let summary = ScenarioSummary::of::<Y, NQ, NX, NC, NU>(scenario, bundle);
        let mut j = run_json(&files, self.out, bit_identical, &summary, self.run_id);
        add_reliability(&mut j, &files, &trace, &restarts);
        j["transport"] = args.transport.transport.as_str().into();
        Ok(j)
    }
}

/// Start the run's three processes (refusing a run id in use, removing
/// what a dead run with that id left), wait for them and reap them; the
/// plant gets `plant_extra` too. Returns the restarts made. Every process
/// is reaped and the run's iceoryx2 files are removed in every case.
pub(crate) fn launch(
    args: &RunArgs,
    run_id: &str,
    bundle_path: &Path,
    out: &Path,
    pins: [Option<usize>; 3],
    plant_extra: &[String],
) -> Result<Vec<super::spawn::Restarted>, CliError> {
    // A previous run with this id: refuse if alive, else clean up after it.
    let run = Run::new(run_id)?;
    if let Some(n) = run.nodes().iter().find(|n| n.alive) {
        return Err(CliError::bad(format!(
            "run id {run_id} is in use ({} pid {} is alive); choose another --run-id",
            n.name, n.pid
        )));
    }
    let dead = run.cleanup_dead_nodes();
    drop(run);
    let removed = remove_run_files(run_id);
    if !dead.is_empty() || removed > 0 {
        refspread::say!(
            "refspread run {run_id}: removed what an earlier run with this id left: stale iceoryx2 resources of {} dead node(s) and {removed} file(s)",
            dead.len()
        );
    }

    let transports = transport_per_role(&args.transport)?;
    let exe = std::env::current_exe()
        .map_err(|e| CliError::internal(format!("cannot find this executable: {e}")))?;
    let mut children = Children::new(run_id);
    // Readers first, so the plant rarely has to wait; any order works.
    for (role, cpu) in [
        (Role::Analyzer, pins[2]),
        (Role::Controller, pins[1]),
        (Role::Plant, pins[0]),
    ] {
        let (exe, id, b, o, a) = (
            exe.clone(),
            run_id.to_owned(),
            bundle_path.to_path_buf(),
            out.to_path_buf(),
            args.clone(),
        );
        let mut extra = if role == Role::Plant {
            plant_extra.to_vec()
        } else {
            vec![]
        };
        let index = Role::ALL.iter().position(|r| *r == role).expect("a role");
        if transports[index].transport != TransportKind::Iceoryx2 {
            extra.extend(transports[index].to_args());
        }
        let make = Box::new(move || {
            let mut c = role_command(&exe, role, &id, &b, &o, cpu, &a);
            c.args(&extra);
            c
        });
        children
            .spawn_role(role, make)
            .map_err(|e| CliError::internal(format!("cannot start the {role}: {e}")))?;
    }
    let waited = children.wait(if args.no_restart {
        Restart::CarryOn
    } else {
        Restart::UpTo(args.max_restarts)
    });
    let restarts = children.restarts.clone();
    drop(children); // reaps everything and removes the run's iceoryx2 files
    match waited {
        Waited::AllOk => {}
        Waited::Failed(first, all) => {
            let codes = all
                .iter()
                .map(|e| format!("{} {}", e.role, e.code))
                .collect::<Vec<_>>()
                .join(", ");
            let msg = format!(
                "run {run_id}: the {} failed with exit code {} (exit codes: {codes}); the others were stopped and the run's iceoryx2 files removed; see the {}'s message above and {}",
                first.role,
                first.code,
                first.role,
                out.display()
            );
            return Err(if first.code == crate::error::EXIT_BAD_INPUT {
                CliError::bad(msg)
            } else {
                CliError::internal(msg)
            });
        }
        Waited::Interrupted(_) => {
            return Err(CliError::interrupted(format!(
                "run {run_id}: interrupted; the processes flushed their files into {} and were reaped, the run's iceoryx2 files removed",
                out.display()
            )));
        }
    }
    Ok(restarts)
}
