//! The plant process: the [`Plant`] component behind iceoryx2, for the
//! system its Bundle's header names.
//!
//! How it works:
//! 1. Load the Bundle (`--bundle`), choose the registered system its header
//!    names ([`with_bundle`]), recover its scenario, build the model
//!    (not its reference: `alpha(t0)` is the Bundle's) and the initial state
//!    `alpha(t0) + eps * direction`, bit for bit the in-process runner's.
//! 2. Open the run's data ports, announce the Hello (pacing, episodes) and
//!    wait, bounded by `--connect-timeout`, until the controller and the
//!    analyzer are READY and every port is connected.
//! 3. Per tick: publish sample k (zero-copy) and wake the controller (and,
//!    every few ticks, the analyzer); wait for command k; integrate tick k.
//!    - `lockstep`: wait as long as the controller is alive: deterministic,
//!      bit-identical to `InProcess::run_direct`.
//!    - `realtime`: sample k is published on the absolute deadline
//!      `D_k = D_0 + k h` (sleep to ~`--spin-us` before it, then spin);
//!      command k counts as late after 0.2 h and as missed after h from the
//!      publication; a missed tick holds the last command's feedback
//!      ([`Plant::step_on_bus`]). A plant more than one period
//!      behind (a VM stall) re-anchors its schedule and counts an overrun:
//!      ticks are never skipped, the plant's trace has every tick once.
//!    - A dead controller (its pid gone when a wait times out, or the
//!      `state` event reaching no listener) is noticed within about a
//!      period: the plant runs on the extended feedforward (flag
//!      `FALLBACK`, event `controller_died` in `faults`), waiting one period
//!      per tick for a restarted controller, whose first command resumes
//!      closed-loop control (`controller_rejoined`, `closed_loop_resumed`).
//!      A dead analyzer is left behind (`analyzer_died`); a restarted one is
//!      taken back. Commands are validated on receipt: malformed, duplicate
//!      and out-of-order ones are refused and counted (`rejected_by_reason`).
//!      See docs/reliability.md.
//! 4. Write `plant-trace.csv` (every sample: the record of truth, with its
//!    science digest) and `plant.json` into `--out`, also after a failure or
//!    SIGINT/SIGTERM.
//!
//! Layout, one concern per module: `tick` (the loop of one episode),
//! `pacing` (realtime deadlines, waiting for a command), `peers` (dead and
//! restarted peers), `publish` (flow control and the trace
//! record), `report` (`plant.json` and the trace rows).

mod pacing;
mod peers;
mod publish;
mod report;
mod tick;
mod timing;

pub use crate::Perturbation;
pub use report::{Fault, Micros, PlantReport, is_trace_header, trace_header, trace_row};
pub use timing::{Timing, TimingArgs};

use crate::Plant;
use refspread::bundle::LoadedBundle;
use refspread::model::MechanicalSystem;
use refspread::sim::SimOptions;
use refspread::system::{System, perturbed_state};
use refspread::transport::{
    BundleVisitor, Endpoint, Identity, Limits, LoopCpu, Pacing, Result, Role, Run, TickAllocations,
    TransportArgs, TransportError, default_out_dir, pin_or_say, process_usage, set_timer_slack_ns,
    with_bundle,
};
use refspread::wire::Rejects;
use refspread::wire::inject::InjectPlan;
use report::{Records, hist};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tick::{Counters, Loop};

/// `refspread plant`: the plant process of a run.
#[derive(Debug, Clone, clap::Args)]
pub struct PlantArgs {
    /// Run id shared by the three processes; services are `refspread/<run-id>/...`
    /// and iceoryx2 files live under /tmp/refspread/<run-id> and /dev/shm/rs.<run-id>.*
    #[arg(long)]
    pub run_id: String,
    /// The Bundle written by `refspread prepare` (the same file for all three processes).
    #[arg(long)]
    pub bundle: PathBuf,
    /// `lockstep` (wait for each command; deterministic) or `realtime` (ticks at control.rate_hz).
    #[arg(long, default_value = "lockstep")]
    pub pacing: Pacing,
    /// Episodes to run back to back.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Where to write plant-trace.csv and plant.json [default: refspread-out/<run-id>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seconds to wait for the controller and the analyzer before tick 0.
    #[arg(long, default_value_t = 60.0)]
    pub connect_timeout: f64,
    /// Lockstep: give up when the controller is alive but has not answered for this many seconds.
    #[arg(long, default_value_t = 10.0)]
    pub silence_timeout: f64,
    /// Realtime: spin on the clock for the last this many microseconds before a deadline
    /// (capped at a quarter period).
    #[arg(long, default_value_t = 100.0)]
    pub spin_us: f64,
    /// Pin the process to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Poll the event (yielding between polls) for up to this many microseconds before
    /// blocking on it (bounded spin-then-block; 0: block at once). Default: 20 in lockstep,
    /// 0 in realtime (`Pacing::default_wait_spin_us`).
    #[arg(long, value_name = "US")]
    pub wait_spin_us: Option<f64>,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
    /// Soak: each episode starts from `alpha(t0) + eps * direction` drawn from (seed, episode):
    /// direction `a (5.27) + (1 - a) (5.32)` with `a` uniform in [0, 1], eps uniform in
    /// [0.05, 1] (general 8-D directions leave the validity domain for most draws at the
    /// scenario's gains). Recorded per episode in plant.json (`perturbations`).
    #[arg(long)]
    pub perturb_seed: Option<u64>,
    #[command(flatten)]
    pub timing: TimingArgs,
    #[command(flatten)]
    pub transport: TransportArgs,
}

/// Run the plant process; the report is also written to `plant.json`.
pub fn main(args: &PlantArgs) -> Result<PlantReport> {
    refspread::transport::init();
    refspread::transport::set_wait_spin_us(args.pacing.wait_spin_us(args.wait_spin_us));
    pin_or_say("plant", args.cpu);
    let run = Run::new(&args.run_id)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir(run.id()));
    with_bundle(&args.bundle, Serve { args, run, out })
}

/// The plant's work once the system is known.
struct Serve<'a> {
    args: &'a PlantArgs,
    run: Run,
    out: PathBuf,
}

impl BundleVisitor for Serve<'_> {
    type Output = PlantReport;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        bundle: LoadedBundle<NX, NU>,
        scenario: Y::Scenario,
    ) -> Result<PlantReport>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        serve::<Y, NQ, NX, NC, NU>(self.args, &self.run, &self.out, &bundle, &scenario)
    }
}

/// Run the plant of system `Y` on its Bundle.
fn serve<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    args: &PlantArgs,
    run: &Run,
    out: &std::path::Path,
    bundle: &LoadedBundle<NX, NU>,
    scenario: &Y::Scenario,
) -> Result<PlantReport>
where
    Y: System<NQ, NX, NC, NU>,
{
    // The model alone: the reference is the Bundle's (designing it again
    // would cost 15 ms and some megabytes that the plant never reads).
    let model = Y::model(scenario).map_err(|e| TransportError::Refused(format!("plant: {e}")))?;
    let alpha0 = bundle.initial_reference_state();
    let (direction, eps) = Y::perturbation(scenario);
    let x0 = perturbed_state(&alpha0, eps, &direction);
    let id = Identity::of(bundle);
    let limits = Limits::new(args.pacing, id.rate_hz, id.ticks, args.episodes);
    let timing = args
        .timing
        .resolve(bundle, args.pacing)
        .map_err(|e| TransportError::Refused(format!("plant: {e}")))?;
    std::fs::create_dir_all(out).map_err(|e| {
        TransportError::Other(format!("plant: cannot create {}: {e}", out.display()))
    })?;

    let inject = InjectPlan::from_env("REFSPREAD_TEST_INJECT_SAMPLES")
        .map_err(|e| TransportError::Refused(format!("plant: {e}")))?;
    let _cleanup = run.remove_files_when_done();
    let endpoint = Endpoint::open(run, Role::Plant, &args.transport)?;
    let ports = endpoint.plant_ports::<NX, NU>(run, &limits)?;
    let mut hs = endpoint.handshake(
        run,
        id.hello(Role::Plant, args.pacing, args.episodes),
        &id.bundle_path,
    )?;
    let peers = hs.await_peers(Duration::from_secs_f64(args.connect_timeout), || {
        ports.missing()
    })?;
    if !args.quiet {
        refspread::say!(
            "plant: run {}: controller pid {} and analyzer pid {} connected; {} episode(s) of {} ticks, {} at {} Hz",
            run.id(),
            peers.controller.pid,
            peers.analyzer.pid,
            args.episodes,
            id.ticks,
            args.pacing,
            id.rate_hz
        );
    }

    let period_ns = (1e9 / id.rate_hz).round() as u64;
    if args.pacing == Pacing::Realtime {
        set_timer_slack_ns(1);
    }
    let mut lp = Loop {
        args,
        bundle,
        run,
        endpoint: &endpoint,
        ports: &*ports,
        limits,
        period_ns,
        spin_ns: ((args.spin_us * 1e3) as u64).min(period_ns / 4),
        hs,
        controller: Some(peers.controller.pid),
        analyzer: Some(peers.analyzer.pid),
        flow: limits.flow_control,
        analyzed: 0,
        c: Counters {
            late: 0,
            missed: 0,
            refused: 0,
            stale: 0,
            short: 0,
            overruns: 0,
            slip_ns: 0,
            samples: 0,
            completed: 0,
            digest: 0xcbf2_9ce4_8422_2325,
            flow_waits: 0,
            rejects: Rejects::default(),
            lost: 0,
            in_spin_window: 0,
        },
        rt: hist(),
        lateness: hist(),
        integration: hist(),
        trace: Vec::with_capacity(id.ticks as usize + 2),
        faults: vec![],
        resume_pending: false,
        last_applied: None,
        episode: 0,
        inject,
        pump_every: ((id.rate_hz / 100.0).round() as u64).max(1),
        timing: &timing,
        fates: timing.schedule.episode(1),
        late_commands: Vec::with_capacity(64),
    };

    let header = trace_header(&model.system.coordinate_names(), NU);
    let mut records = Records::create(out, &header)?;
    let started = Instant::now();
    let (mut held, mut fallback, mut rejected, mut saturated, mut stale) = (0, 0, 0, 0, 0);
    let mut k_global = 0u64;
    let mut outcome: Result<()> = Ok(());
    let mut perturbations = vec![];
    let mut allocs = TickAllocations::default();
    let mut loop_cpu = LoopCpu::default();
    for ep in 1..=args.episodes {
        let x0 = match args.perturb_seed {
            Some(seed) => {
                let p = Perturbation::draw(seed, ep, &Y::seeded_directions());
                allocs.exclude(|| perturbations.push(serde_json::json!(p)));
                perturbed_state(&alpha0, p.eps, &p.direction)
            }
            None => x0,
        };
        let mut plant = allocs.exclude(|| {
            Plant::with(
                model.clone(),
                SimOptions::default(),
                bundle,
                x0,
                timing.actuation,
            )
            .keep_timing_log()
        });
        lp.trace.clear();
        lp.episode = ep;
        lp.fates = timing.schedule.episode(ep);
        // The first episode warms up (the trace buffers and histograms grow to size).
        if ep == 2 {
            allocs.start();
        }
        let published = lp.c.samples;
        loop_cpu.open();
        let r = lp.episode(&mut plant, &mut k_global);
        loop_cpu.close();
        allocs.ticks(lp.c.samples - published);
        held += plant.held;
        fallback += plant.fallbacks;
        rejected += plant.rejected;
        saturated += plant.saturated;
        stale += plant.stale();
        allocs.exclude(|| {
            records.episode(
                ep,
                &lp.trace,
                plant.timing_log().unwrap_or(&[]),
                &mut lp.c.digest,
            )
        })?;
        match r {
            Ok(None) => lp.c.completed += 1,
            Ok(Some(e)) => {
                outcome = Err(TransportError::Refused(format!(
                    "plant: run {}: episode {ep} stopped at tick {}: {e}",
                    run.id(),
                    plant.tick()
                )));
                break;
            }
            Err(e) => {
                outcome = Err(e);
                break;
            }
        }
    }
    allocs.stop();
    records.flush()?;
    let wall = started.elapsed().as_secs_f64();

    let report = PlantReport {
        run_id: run.id().to_owned(),
        pacing: args.pacing.to_string(),
        rate_hz: id.rate_hz,
        ticks_per_episode: id.ticks,
        episodes_requested: args.episodes,
        episodes_completed: lp.c.completed,
        samples: lp.c.samples,
        late: lp.c.late,
        missed: lp.c.missed,
        held,
        fallback,
        rejected: rejected + lp.c.rejects.total(),
        rejected_by_reason: lp.c.rejects,
        faults: lp.faults.clone(),
        refused_by_controller: lp.c.refused,
        stale_commands: lp.c.stale + stale,
        short_deliveries: lp.c.short,
        flow_waits: lp.c.flow_waits,
        overruns: lp.c.overruns,
        slip_ms: lp.c.slip_ns as f64 / 1e6,
        wall_s: wall,
        round_trip_us: Micros::of(&lp.rt),
        wake_lateness_us: Micros::of(&lp.lateness),
        integration_us: Micros::of(&lp.integration),
        integrated_in_spin_window: lp.c.in_spin_window,
        digest: format!("{:016x}", lp.c.digest),
        cpu_s: process_usage().0,
        loop_cpu_s: loop_cpu.seconds(),
        wait_spin_us: refspread::transport::wait_spin_ns() as f64 / 1e3,
        max_rss_kib: process_usage().1,
        allocations_per_tick: allocs,
        bundle: bundle.path().to_owned(),
        controller: timing.actuation.controller.to_string(),
        apply_at: timing.apply_at.to_string(),
        inject: args.timing.inject.clone(),
        lost_commands: lp.c.lost,
        saturation: args.timing.saturation.clone(),
        saturated,
        error: outcome.as_ref().err().map(|e| e.to_string()),
        files: vec![
            records.paths[0].display().to_string(),
            records.paths[1].display().to_string(),
            out.join("plant.json").display().to_string(),
        ],
        perturbations,
    };
    let json = serde_json::to_string_pretty(&report).expect("plain data serializes");
    std::fs::write(out.join("plant.json"), json + "\n").map_err(|e| {
        TransportError::Other(format!(
            "plant: cannot write plant.json in {}: {e}",
            out.display()
        ))
    })?;
    outcome?;
    if !args.quiet {
        println!(
            "plant: run {}: {} samples in {} episode(s), {} at {} Hz, {:.3} s; late {}, missed {}, overruns {}; round trip p50 {:.1} us, p99 {:.1} us, max {:.1} us",
            report.run_id,
            report.samples,
            report.episodes_completed,
            report.pacing,
            report.rate_hz,
            report.wall_s,
            report.late,
            report.missed,
            report.overruns,
            report.round_trip_us.p50,
            report.round_trip_us.p99,
            report.round_trip_us.max
        );
    }
    Ok(report)
}
