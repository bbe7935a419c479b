//! The controller process: the [`PlankBlockController`] component behind iceoryx2.
//!
//! How it works:
//! 1. Load the Bundle, announce the Hello and wait for the plant's; refuse a
//!    plant whose scenario, Bundle, schema or version differ (exit code 2).
//! 2. Open the data ports with the limits the plant's Hello implies and
//!    announce READY.
//! 3. Block on the plant's `state` event; on each wake take the newest
//!    queued sample (older ones are skipped: their ticks are over), answer it
//!    with a command written in place into shared memory, wake the plant.
//!    A refused sample is answered with a [`phase::REFUSED`] command, so the
//!    plant runs that tick on feedforward without waiting.
//! 4. At the last sample of an episode publish a [`phase::EPISODE_END`]
//!    marker (the analyzer's episode boundary) and start a fresh controller;
//!    stop after the plant's number of episodes, or when the plant is gone.

use crate::PlankBlockController;
use refspread::bundle::LoadedBundle;
use refspread::scenario::UnspecifiedStrategy;
use refspread::transport::{
    ControllerPorts, Handshake, Identity, Limits, Pacing, PeerState, Result, Role, Run,
    TransportError, Wake, open_bundle, pin_to_cpu, process_usage,
};
use refspread::wire::{Command, Hello, SCHEMA_VERSION, flags, hello_state, monotonic_ns, phase};
use std::path::PathBuf;
use std::time::{Duration, Instant};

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
    /// Pin the process to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Poll the event for up to this many microseconds before blocking on it (bounded
    /// spin-then-block; 0: block at once).
    #[arg(long, default_value_t = 0.0)]
    pub wait_spin_us: f64,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
}

/// What the controller did (`controller.json`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ControllerReport {
    /// The run.
    pub run_id: String,
    /// Commands published.
    pub commands: u64,
    /// Samples refused (answered with [`phase::REFUSED`]).
    pub refused: u64,
    /// Samples skipped because a newer one was queued.
    pub skipped: u64,
    /// Episodes seen to their end.
    pub episodes: u32,
    /// CPU time of the process (user + system) [s].
    pub cpu_s: f64,
    /// Peak resident set of the process [KiB].
    pub max_rss_kib: u64,
    /// Why the run stopped early, if it did.
    pub error: Option<String>,
}

fn refusal(tick: u64, received: u64) -> Command<8, 3> {
    Command {
        schema: SCHEMA_VERSION,
        phase: phase::REFUSED,
        tick,
        feedback: [0.0; 3],
        e_r: [f64::NAN; 8],
        macro_index: 0,
        mode: 0,
        sample_received_ns: received,
        sent_ns: 0,
    }
}

/// Answer samples until the plant's episodes are over (or it is gone).
fn serve(
    run: &Run,
    ports: &ControllerPorts<8, 3>,
    bundle: &LoadedBundle<8, 3>,
    strategy: UnspecifiedStrategy,
    plant: &Hello,
    report: &mut ControllerReport,
) -> Result<()> {
    let mut controller = PlankBlockController::new(bundle, strategy);
    let mut warned = false;
    let mut quiet_since = Instant::now();
    loop {
        // The newest queued sample, stopping at an episode's last one.
        let mut newest = None;
        while let Some(s) = ports.receive_state()? {
            if newest.is_some() {
                report.skipped += 1;
            }
            let end = s.flags & flags::FINAL != 0;
            newest = Some((s, monotonic_ns()));
            if end {
                break;
            }
        }
        let Some((s, received)) = newest else {
            if ports.wait_state(Duration::from_secs(1))? == Wake::Notified {
                quiet_since = Instant::now();
            } else if quiet_since.elapsed() >= Duration::from_secs(1)
                && !matches!(run.peer_by_pid(Role::Plant, plant.pid), PeerState::Alive(_))
            {
                return Err(TransportError::PeerGone(format!(
                    "controller: run {}: the plant (pid {}) is gone after {} episode(s); stopping",
                    run.id(),
                    plant.pid,
                    report.episodes
                )));
            }
            continue;
        };
        quiet_since = Instant::now();
        if s.flags & flags::FINAL != 0 {
            report.episodes += 1;
            let mut marker = refusal(s.tick, received);
            marker.phase = phase::EPISODE_END;
            marker.sent_ns = monotonic_ns();
            ports.publish(&marker)?;
            if report.episodes >= plant.episodes || s.flags & flags::DOMAIN_EXIT != 0 {
                return Ok(());
            }
            controller = PlankBlockController::new(bundle, strategy);
            continue;
        }
        let mut cmd = match controller.on_sample(&s, received) {
            Ok(c) => c,
            Err(e) => {
                report.refused += 1;
                if !warned {
                    warned = true;
                    eprintln!(
                        "controller: run {}: refused sample {}: {e} (answered with feedforward only)",
                        run.id(),
                        s.tick
                    );
                }
                refusal(s.tick, received)
            }
        };
        cmd.sent_ns = monotonic_ns();
        ports.publish(&cmd)?;
        ports.notify_plant()?;
        report.commands += 1;
    }
}

/// Run the controller process.
pub fn main(args: &ControllerArgs) -> Result<ControllerReport> {
    refspread::transport::init();
    refspread::transport::set_wait_spin_us(args.wait_spin_us);
    if let Some(cpu) = args.cpu
        && let Err(e) = pin_to_cpu(cpu)
    {
        eprintln!("controller: cannot pin to CPU {cpu}: {e}; running unpinned");
    }
    let run = Run::new(&args.run_id)?;
    let (bundle, scenario) = open_bundle::<8, 3>(&args.bundle)?;
    let id = Identity::of(&bundle);
    let _cleanup = run.remove_files_when_done();
    let node = run.node(Role::Controller)?;
    let mut hs = Handshake::open(
        &node,
        &run,
        id.hello(Role::Controller, Pacing::Lockstep, 0),
        &id.bundle_path,
    )?;
    let plant = hs.await_plant(Duration::from_secs_f64(args.connect_timeout))?;
    let pacing = Pacing::from_wire(plant.pacing).unwrap_or(Pacing::Lockstep);
    let limits = Limits::new(pacing, id.rate_hz, id.ticks, plant.episodes);
    let ports = ControllerPorts::<8, 3>::open(&node, &run, &limits)?;
    hs.announce(hello_state::READY)?;

    let mut report = ControllerReport {
        run_id: run.id().to_owned(),
        ..ControllerReport::default()
    };
    let outcome = serve(
        &run,
        &ports,
        &bundle,
        scenario.control.unspecified,
        &plant,
        &mut report,
    );
    (report.cpu_s, report.max_rss_kib) = process_usage();
    report.error = outcome.as_ref().err().map(|e| e.to_string());
    if let Some(out) = &args.out {
        let path = out.join("controller.json");
        let json = serde_json::to_string_pretty(&report).expect("plain data serializes");
        std::fs::create_dir_all(out)
            .and_then(|_| std::fs::write(&path, json + "\n"))
            .map_err(|e| {
                TransportError::Other(format!("controller: cannot write {}: {e}", path.display()))
            })?;
    }
    outcome?;
    if !args.quiet {
        println!(
            "controller: run {}: {} commands over {} episode(s); refused {}, skipped {}",
            run.id(),
            report.commands,
            report.episodes,
            report.refused,
            report.skipped
        );
    }
    Ok(report)
}
