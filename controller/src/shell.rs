//! The controller process: the [`crate::Controller`] component behind
//! iceoryx2, for the system its Bundle's header names.
//!
//! How it works:
//! 1. Load the Bundle (choosing the registered system its header names),
//!    announce the Hello and wait for the plant's; refuse a
//!    plant whose scenario, Bundle, schema or version differ (exit code 2).
//! 2. Open the data ports with the limits the plant's Hello implies and
//!    announce READY.
//! 3. Block on the plant's `state` event; on each wake take the newest
//!    valid queued sample (older ones are skipped: their ticks are over),
//!    answer it with a command written in place into shared memory, wake the
//!    plant. Malformed, duplicate and out-of-order samples are refused,
//!    counted and not answered. A controller started mid-run (a restart)
//!    simply answers the next sample: its (i, k) bookkeeping comes from the
//!    sample's mode and macro counter, the run's position from its episode.
//!    Every quiet 30 ms it checks the plant's pid: a dead plant is reported
//!    in one line (exit 1), or waited for with `--wait`.
//! 4. At the last sample of an episode publish a [`phase::EPISODE_END`]
//!    marker (the analyzer's episode boundary) and start a fresh controller;
//!    stop after the plant's number of episodes, or when the plant is gone.

use crate::AnyController;
use refspread::bundle::LoadedBundle;
use refspread::control::ControllerKind;
use refspread::scenario::UnspecifiedStrategy;
use refspread::system::System;
use refspread::transport::{
    BundleVisitor, ControllerLink, Endpoint, Identity, Limits, LoopCpu, Pacing, Result, Role, Run,
    TickAllocations, TransportArgs, TransportError, Wake, pin_or_say, process_usage, with_bundle,
};
use refspread::wire::inject::{Inject, InjectPlan};
use refspread::wire::{
    Command, Hello, Rejects, SCHEMA_VERSION, StateSample, WireError, flags, hello_state,
    monotonic_ns, phase,
};
use std::path::PathBuf;
use std::time::Duration;

/// `refspread controller`: the controller process of a run.
#[derive(Debug, Clone, clap::Args)]
pub struct ControllerArgs {
    /// Run id shared by the three processes.
    #[arg(long)]
    pub run_id: String,
    /// The Bundle written by `refspread prepare` (the same file as the plant's).
    #[arg(long)]
    pub bundle: PathBuf,
    /// Where to write controller.json [default: no file].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seconds to wait for the plant to join.
    #[arg(long, default_value_t = 60.0)]
    pub connect_timeout: f64,
    /// When the plant dies, wait for a new plant of the run instead of exiting
    /// (with a one-line message and exit code 1).
    #[arg(long)]
    pub wait: bool,
    /// Pin the process to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Poll the event (yielding between polls) for up to this many microseconds before
    /// blocking on it (bounded spin-then-block; 0: block at once). Default: by the plant's
    /// pacing, 20 in lockstep, 0 in realtime (`Pacing::default_wait_spin_us`).
    #[arg(long, value_name = "US")]
    pub wait_spin_us: Option<f64>,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
    /// `rs` (reference spreading) or `classic` (the time-switched baseline); the plant must
    /// be started with the same (its drive's feedforward follows the controller's reference).
    #[arg(long, default_value = "rs", value_name = "rs|classic")]
    pub controller: ControllerKind,
    #[command(flatten)]
    pub transport: TransportArgs,
}

/// What the controller did (`controller.json`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ControllerReport {
    /// The run.
    pub run_id: String,
    /// Commands published.
    pub commands: u64,
    /// Samples refused and not answered: malformed (schema, non-finite), duplicate or
    /// out-of-order ticks.
    pub rejected: u64,
    /// `rejected` by reason.
    pub rejected_by_reason: Rejects,
    /// Valid samples the controller component could not answer (answered with
    /// [`phase::REFUSED`]: feedforward only).
    pub refused: u64,
    /// (episode, tick) of the first sample answered: not (1, 0) when this
    /// controller joined a running run (a restart).
    pub first_sample: Option<[u64; 2]>,
    /// Samples skipped because a newer one was queued.
    pub skipped: u64,
    /// Samples that never arrived (sequence gaps within an episode).
    pub sample_gaps: u64,
    /// Episodes seen to their end.
    pub episodes: u32,
    /// CPU time of the process (user + system) [s].
    pub cpu_s: f64,
    /// CPU time of the tick loop [s]: from the first sample taken to the end
    /// of the last episode (start-up and the report left out).
    pub loop_cpu_s: LoopCpu,
    /// The spin budget of its event waits [us] (`--wait-spin-us`, or by the
    /// plant's pacing: [`Pacing::default_wait_spin_us`]).
    pub wait_spin_us: f64,
    /// Peak resident set of the process [KiB].
    pub max_rss_kib: u64,
    /// Heap allocations per command from episode 2 on, episode ends and
    /// liveness checks aside; null for a single episode.
    pub allocations_per_tick: TickAllocations,
    /// When it stopped serving (`CLOCK_MONOTONIC` ns): after the plant's death, the
    /// moment it noticed.
    pub ended_ns: u64,
    /// Why the run stopped early, if it did.
    pub error: Option<String>,
}

fn refusal<const NX: usize, const NU: usize>(tick: u64, received: u64) -> Command<NX, NU> {
    Command {
        e_r: [f64::NAN; NX],
        ..Command::zero(phase::REFUSED, tick, received)
    }
}

/// How soon a controller notices that the plant died (it checks the
/// plant's pid whenever no sample came for this long).
const PLANT_CHECK: Duration = Duration::from_millis(30);

/// The sample's place in the run: (episode, tick).
fn key<const NX: usize, const NU: usize>(s: &StateSample<NX, NU>) -> (u32, u64) {
    (s.episode, s.tick)
}

fn inject<const NX: usize, const NU: usize>(
    ports: &dyn ControllerLink<NX, NU>,
    plan: &InjectPlan,
    episode: u32,
    cmd: &Command<NX, NU>,
    previous: &Option<Command<NX, NU>>,
) -> Result<()> {
    for kind in plan.at(episode, cmd.tick) {
        let mut bad = *cmd;
        match kind {
            Inject::NonFinite => bad.feedback[0] = f64::NAN,
            Inject::Schema => bad.schema = SCHEMA_VERSION + 1,
            Inject::Duplicate => bad = previous.unwrap_or(*cmd),
            Inject::OutOfOrder => bad.tick -= 3,
        }
        bad.sent_ns = monotonic_ns();
        ports.publish(&bad)?;
    }
    Ok(())
}

/// Answer samples until the plant's episodes are over (or it is gone).
/// The controller's connection to the run: its transport end and ports.
struct Link<'a, const NX: usize, const NU: usize> {
    run: &'a Run,
    endpoint: &'a Endpoint,
    ports: &'a dyn ControllerLink<NX, NU>,
}

fn serve<'b, const NX: usize, const NU: usize>(
    link: Link<'_, NX, NU>,
    bundle: &'b LoadedBundle<NX, NU>,
    fresh: impl Fn() -> AnyController<'b, NX, NU>,
    plant: &Hello,
    plan: &InjectPlan,
    report: &mut ControllerReport,
) -> Result<()> {
    let Link {
        run,
        endpoint,
        ports,
    } = link;
    let mut controller = fresh();
    // One line each for the first sample refused on the wire and by the controller.
    let (mut warned, mut warned_refused) = (false, false);
    let mut last: Option<(u32, u64)> = None;
    let mut previous: Option<Command<NX, NU>> = None;
    loop {
        // The newest valid queued sample, stopping at an episode's last one;
        // malformed, duplicate and out-of-order samples are refused and counted.
        let mut newest: Option<(StateSample<NX, NU>, u64)> = None;
        let mut skipped_now = 0u64;
        while let Some(s) = ports.receive_state()? {
            let newest_key = newest.as_ref().map(|(n, _)| key(n)).or(last);
            // The plant's domain-exit marker repeats the last sample's tick.
            let exit = s.flags & flags::DOMAIN_EXIT != 0;
            let verdict = s.check().and_then(|()| match newest_key {
                _ if exit => Ok(()),
                Some(l) if key(&s) == l => Err(WireError::Duplicate(s.tick)),
                Some(l) if key(&s) < l => Err(WireError::OutOfOrder {
                    got: s.tick,
                    expected: l.1 + 1,
                }),
                _ => Ok(()),
            });
            if let Err(e) = verdict {
                report.rejected_by_reason.count(&e);
                report.rejected += 1;
                if !warned {
                    warned = true;
                    refspread::say!(
                        "controller: run {}: refused a sample (tick {}): {e}; not answered",
                        run.id(),
                        s.tick
                    );
                }
                continue;
            }
            if newest.is_some() {
                report.skipped += 1;
                skipped_now += 1;
            }
            let end = s.flags & flags::FINAL != 0;
            newest = Some((s, monotonic_ns()));
            if end {
                break;
            }
        }
        let Some((s, received)) = newest else {
            // Every quiet wake checks the plant (kill(pid, 0) or its zenoh token: microseconds).
            if ports.wait_state(PLANT_CHECK)? == Wake::Quiet
                && report
                    .allocations_per_tick
                    .exclude(|| !endpoint.alive(run, Role::Plant, plant.pid))
            {
                report.ended_ns = monotonic_ns();
                if run.stopping() {
                    // The launcher stops every process: a plant that went
                    // first is the stop, not a fault.
                    return Err(TransportError::Terminated);
                }
                // Remove what the dead plant left, so the next start finds a clean run.
                run.cleanup_dead_nodes_logged("controller");
                let at = last.map_or("before its first sample".to_owned(), |(e, t)| {
                    format!("after episode {e} tick {t}")
                });
                return Err(TransportError::PeerGone(format!(
                    "controller: run {}: the plant (pid {}) is gone {at}; report flushed",
                    run.id(),
                    plant.pid,
                )));
            }
            continue;
        };
        // Samples of this episode that never arrived (a full buffer): a sequence gap.
        if let Some((e, t)) = last
            && e == s.episode
            && s.flags & flags::DOMAIN_EXIT == 0
        {
            report.sample_gaps += s.tick.saturating_sub(t + 1).saturating_sub(skipped_now);
        }
        last = Some(key(&s));
        report.loop_cpu_s.open();
        // The first episode warms up (buffers grow to size, first pages of the Bundle).
        if s.episode >= 2 {
            report.allocations_per_tick.start();
        }
        if report.first_sample.is_none() {
            report.first_sample = Some([s.episode as u64, s.tick]);
        }
        if s.flags & flags::FINAL != 0 {
            report.episodes += 1;
            let mut marker = refusal(s.tick, received);
            marker.phase = phase::EPISODE_END;
            marker.sent_ns = monotonic_ns();
            report
                .allocations_per_tick
                .exclude(|| ports.publish(&marker))?;
            // The sample says which episode it ends (a restarted controller
            // has not seen them all); 0 (unknown) falls back to counting.
            let episode = if s.episode > 0 {
                s.episode
            } else {
                report.episodes
            };
            if episode >= plant.episodes || s.flags & flags::DOMAIN_EXIT != 0 {
                return Ok(());
            }
            controller = report.allocations_per_tick.exclude(&fresh);
            continue;
        }
        let mut cmd = match controller.on_sample(&s, received) {
            Ok(c) => c,
            Err(e) => {
                report.refused += 1;
                if !warned_refused {
                    warned_refused = true;
                    refspread::say!(
                        "controller: run {}: refused sample {}: {e} (answered with feedforward only)",
                        run.id(),
                        s.tick
                    );
                }
                refusal(s.tick, received)
            }
        };
        cmd.sent_ns = monotonic_ns();
        if !plan.is_empty() {
            inject(ports, plan, s.episode, &cmd, &previous)?;
        }
        ports.publish(&cmd)?;
        ports.notify_plant()?;
        bundle.release_pages_at(s.tick);
        previous = Some(cmd);
        report.commands += 1;
        report.allocations_per_tick.ticks(1);
    }
}

/// Run the controller process.
pub fn main(args: &ControllerArgs) -> Result<ControllerReport> {
    refspread::transport::init();
    pin_or_say("controller", args.cpu);
    let run = Run::new(&args.run_id)?;
    with_bundle(&args.bundle, Serve { args, run })
}

/// The controller's work once the system is known.
struct Serve<'a> {
    args: &'a ControllerArgs,
    run: Run,
}

impl BundleVisitor for Serve<'_> {
    type Output = ControllerReport;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        bundle: LoadedBundle<NX, NU>,
        scenario: Y::Scenario,
    ) -> Result<ControllerReport>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        let (args, run) = (self.args, &self.run);
        let strategy = Y::control(&scenario).unspecified;
        let id = Identity::of(&bundle);
        let plan = InjectPlan::from_env("REFSPREAD_TEST_INJECT_COMMANDS")
            .map_err(|e| TransportError::Refused(format!("controller: {e}")))?;
        loop {
            let (report, outcome) = session(args, run, &bundle, strategy, &id, &plan)?;
            match outcome {
                Err(TransportError::PeerGone(msg)) if args.wait => {
                    refspread::say!("{msg}; waiting for a new plant (--wait)");
                }
                Err(e) => return Err(e),
                Ok(()) => return Ok(finish(args, run, report)),
            }
        }
    }
}

/// One connection to a plant: handshake, serve, write `controller.json`.
fn session<const NX: usize, const NU: usize>(
    args: &ControllerArgs,
    run: &Run,
    bundle: &LoadedBundle<NX, NU>,
    strategy: UnspecifiedStrategy,
    id: &Identity,
    plan: &InjectPlan,
) -> Result<(ControllerReport, Result<()>)> {
    let _cleanup = run.remove_files_when_done();
    let endpoint = Endpoint::open(run, Role::Controller, &args.transport)?;
    let mut hs = endpoint.handshake(
        run,
        id.hello(Role::Controller, Pacing::Lockstep, 0),
        &id.bundle_path,
    )?;
    let plant = hs.await_plant(Duration::from_secs_f64(args.connect_timeout))?;
    let pacing = Pacing::from_wire(plant.pacing).unwrap_or(Pacing::Lockstep);
    let wait_spin_us = pacing.wait_spin_us(args.wait_spin_us);
    refspread::transport::set_wait_spin_us(wait_spin_us);
    let limits = Limits::new(pacing, id.rate_hz, id.ticks, plant.episodes);
    let ports = endpoint.controller_ports::<NX, NU>(run, &limits)?;
    hs.announce(hello_state::READY)?;

    let mut report = ControllerReport {
        run_id: run.id().to_owned(),
        wait_spin_us,
        ..ControllerReport::default()
    };
    let outcome = serve(
        Link {
            run,
            endpoint: &endpoint,
            ports: &*ports,
        },
        bundle,
        || AnyController::new(args.controller, bundle, strategy),
        &plant,
        plan,
        &mut report,
    );
    report.allocations_per_tick.stop();
    report.loop_cpu_s.close();
    if report.ended_ns == 0 {
        report.ended_ns = monotonic_ns();
    }
    (report.cpu_s, report.max_rss_kib) = process_usage();
    report.error = outcome.as_ref().err().map(|e| e.to_string());
    if let Some(out) = &args.out {
        let path = out.join("controller.json");
        let json = serde_json::to_string_pretty(&report).expect("plain data serializes");
        // Written whole, then renamed: a reader never sees half a report.
        let tmp = out.join(format!(".controller.json.{}", std::process::id()));
        std::fs::create_dir_all(out)
            .and_then(|_| std::fs::write(&tmp, json + "\n"))
            .and_then(|_| std::fs::rename(&tmp, &path))
            .map_err(|e| {
                TransportError::Other(format!("controller: cannot write {}: {e}", path.display()))
            })?;
    }
    Ok((report, outcome))
}

fn finish(args: &ControllerArgs, run: &Run, report: ControllerReport) -> ControllerReport {
    if !args.quiet {
        println!(
            "controller: run {}: {} commands over {} episode(s); rejected {}, refused {}, skipped {}",
            run.id(),
            report.commands,
            report.episodes,
            report.rejected,
            report.refused,
            report.skipped
        );
    }
    report
}
