//! The raw iceoryx2 floor: three processes (`refspread latency-node --role
//! plant|controller|analyzer`, hidden) with the pipeline's topology, ports,
//! payloads and wake-ups but no computation.
//!
//! They use the very port sets of the pipeline ([`PlantPorts`],
//! [`ControllerPorts`], [`AnalyzerPorts`]): the same services under the same
//! per-run iceoryx2 configuration ([`Run`]), the same `StateSample<NX, NU>` /
//! `Command<NX, NU>` payloads written in place (the sizes of the scenario's
//! system, from its Bundle: [`with_payload_of`]), the same buffer sizes
//! ([`Limits`]) and the same event waits ([`refspread::transport::wait_on`],
//! including its spin budget). Per tick the plant publishes sample k and
//! notifies the controller (and, once command k came, the analyzer every
//! `wake_every` ticks); the
//! controller answers with command k and notifies the plant; the analyzer
//! drains both streams on its batch events and reports its progress (lockstep
//! flow control, as in the pipeline). In realtime the plant waits for the
//! absolute deadlines exactly as the pipeline's plant does. What is left out
//! is exactly the pipeline's own work: integration, control law, local
//! model, handshake, trace.
//!
//! Each node writes one JSON report (`--report`): the plant the round trip,
//! the two hops and the tick counters, the analyzer its lag.

use super::dist::{Dist, hist};
use super::link::{Item, NodeLink, RingAnalyzer, RingController, RingPlant};
use super::payload::{Payload, WithPayload, with_payload_of};
use super::peers::{Transport, WireLink};
use crate::error::CliError;
use refspread::transport::{
    AnalyzerPorts, ControllerPorts, Limits, LoopCpu, Pacing, PlantPorts, Role, Run, TransportError,
    pin_or_say, process_usage, set_timer_slack_ns, set_wait_spin_us, stop_requested, wait_until_ns,
};
use refspread::wire::{Command, StateSample, flags, monotonic_ns, phase};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// `refspread latency-node`: one node of the raw ring (started by `refspread latency`).
#[derive(Debug, Clone, clap::Args)]
pub struct RingNodeArgs {
    /// plant, controller or analyzer.
    #[arg(long)]
    pub role: String,
    /// Run id (services refspread/<run-id>/..., own iceoryx2 files).
    #[arg(long)]
    pub run_id: String,
    /// The scenario's Bundle: its system's state and input lengths are the payload sizes.
    #[arg(long)]
    pub bundle: PathBuf,
    /// lockstep or realtime.
    #[arg(long, default_value = "lockstep")]
    pub pacing: Pacing,
    /// Tick rate [Hz] (realtime deadlines, late/missed thresholds, buffer sizes).
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Samples the plant publishes (ticks 0..samples-1).
    #[arg(long, default_value_t = 3001)]
    pub samples: u64,
    /// Realtime: spin the last this many microseconds before each deadline.
    #[arg(long, default_value_t = 100.0)]
    pub spin_us: f64,
    /// Spin budget of every event wait [us] (0: block at once; default: the pacing's,
    /// `Pacing::default_wait_spin_us`, as the pipeline's plant and controller).
    #[arg(long)]
    pub wait_spin_us: Option<f64>,
    /// Pin to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Where to write this node's JSON report.
    #[arg(long)]
    pub report: PathBuf,
    /// Seconds to wait for the other nodes (and for a silent peer).
    #[arg(long, default_value_t = 30.0)]
    pub connect_timeout: f64,
    /// What carries the messages: iceoryx2 (the pipeline's ports), uds, udp, zenoh or zenoh_shm.
    #[arg(long, default_value = "iceoryx2")]
    pub transport: Transport,
}

/// What the ring's plant measured.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct RingPlantReport {
    /// The sizes of the messages it sent and received.
    pub payload: Payload,
    /// Samples published.
    pub ticks: u64,
    /// Commands later than 0.2 period after their sample (counted in both pacings).
    pub late: u64,
    /// Realtime: no command within one period.
    pub missed: u64,
    /// Realtime: the plant was more than one period behind and re-anchored.
    pub overruns: u64,
    /// Lockstep: waits for the analyzer (flow control).
    pub flow_waits: u64,
    /// Tick 0 to the last sample [s].
    pub wall_s: f64,
    /// CPU time of the tick loop, tick 0 to the last sample [s].
    pub loop_cpu_s: f64,
    /// Commands received for their tick.
    pub commands: u64,
    /// Every command taken off the transport (late ones of a missed tick too),
    /// and their bytes as they came off it.
    pub commands_taken: u64,
    /// See `commands_taken`.
    pub command_bytes: u64,
    /// Sample published -> its command received by the plant.
    pub round_trip: Dist,
    /// Sample published -> received by the controller.
    pub plant_to_controller: Dist,
    /// Command published -> received by the plant.
    pub controller_to_plant: Dist,
    /// Realtime: publication minus deadline.
    pub wake_lateness: Dist,
    /// CPU time [s].
    pub cpu_s: f64,
    /// Peak RSS [KiB].
    pub max_rss_kib: u64,
}

/// What the ring's controller or analyzer measured.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct RingPeerReport {
    /// Samples taken.
    pub samples: u64,
    /// Commands sent (controller) or taken (analyzer).
    pub commands: u64,
    /// Analyzer: sample published -> received by the analyzer.
    pub analyzer_lag: Dist,
    /// CPU time from the first message taken to the last [s].
    pub loop_cpu_s: f64,
    /// Bytes of the samples taken, as they came off the transport.
    pub sample_bytes: u64,
    /// CPU time [s].
    pub cpu_s: f64,
    /// Peak RSS [KiB].
    pub max_rss_kib: u64,
}

fn write_report(path: &PathBuf, v: &impl serde::Serialize) -> Result<(), CliError> {
    let text = serde_json::to_string(v).expect("plain data serializes");
    std::fs::write(path, text)
        .map_err(|e| CliError::internal(format!("cannot write {}: {e}", path.display())))
}

fn silent(what: &str, args: &RingNodeArgs) -> CliError {
    CliError::internal(format!(
        "latency-node: run {} ({}): {what} for {:.0} s; giving up",
        args.run_id, args.transport, args.connect_timeout
    ))
}

/// `refspread latency-node`.
pub fn main(args: &RingNodeArgs) -> Result<(), CliError> {
    refspread::transport::init();
    let role = match args.role.as_str() {
        "plant" => Role::Plant,
        "controller" => Role::Controller,
        "analyzer" => Role::Analyzer,
        r => {
            return Err(CliError::bad(format!(
                "--role {r}: expected plant, controller or analyzer"
            )));
        }
    };
    set_wait_spin_us(args.pacing.wait_spin_us(args.wait_spin_us));
    pin_or_say("latency-node", args.cpu);
    with_payload_of(&args.bundle, Node { args, role })
}

/// One node, generic in the payload sizes.
struct Node<'a> {
    args: &'a RingNodeArgs,
    role: Role,
}

impl WithPayload for Node<'_> {
    type Output = ();

    fn run<const NX: usize, const NU: usize>(self) -> Result<(), CliError> {
        let Node { args, role } = self;
        let samples = args.samples.max(2);
        let limits = Limits::new(args.pacing, args.rate, (samples - 1) as u32, 1);
        if args.transport != Transport::Iceoryx2 {
            let mut link = WireLink::<NX, NU>::open(
                args.transport,
                role,
                &args.run_id,
                &limits,
                Duration::from_secs_f64(args.connect_timeout),
            )?;
            return match role {
                Role::Plant => {
                    write_report(&args.report, &plant(args, &mut link, &limits, samples)?)
                }
                Role::Controller => write_report(&args.report, &controller(args, &mut link)?),
                Role::Analyzer => write_report(&args.report, &analyzer(args, &mut link)?),
            };
        }
        let run = Run::new(&args.run_id)?;
        let _cleanup = run.remove_files_when_done();
        let node = run.node(role)?;
        match role {
            Role::Plant => {
                let mut ports = PlantPorts::<NX, NU>::open(&node, &run, &limits)?;
                write_report(&args.report, &plant(args, &mut ports, &limits, samples)?)
            }
            Role::Controller => {
                let mut ports = ControllerPorts::<NX, NU>::open(&node, &run, &limits)?;
                write_report(&args.report, &controller(args, &mut ports)?)
            }
            Role::Analyzer => {
                let mut ports = AnalyzerPorts::<NX, NU>::open(&node, &run, &limits)?;
                write_report(&args.report, &analyzer(args, &mut ports)?)
            }
        }
    }
}

/// Wait until `link` has every peer it sends to (bounded by `--connect-timeout`).
fn connect(args: &RingNodeArgs, link: &mut dyn NodeLink) -> Result<(), CliError> {
    let started = Instant::now();
    loop {
        let missing = link.missing()?;
        if missing.is_empty() {
            return Ok(());
        }
        if stop_requested() {
            return Err(TransportError::Terminated.into());
        }
        if started.elapsed().as_secs_f64() > args.connect_timeout {
            return Err(CliError::internal(format!(
                "latency-node: run {} ({}): missing after {:.0} s: {}",
                args.run_id,
                args.transport,
                args.connect_timeout,
                missing.join(", ")
            )));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn plant<const NX: usize, const NU: usize>(
    args: &RingNodeArgs,
    link: &mut impl RingPlant<NX, NU>,
    limits: &Limits,
    samples: u64,
) -> Result<RingPlantReport, CliError> {
    connect(args, link)?;
    let timeout = Duration::from_secs_f64(args.connect_timeout);
    let realtime = args.pacing == Pacing::Realtime;
    let period_ns = (1e9 / args.rate).round() as u64;
    let spin_ns = ((args.spin_us * 1e3) as u64).min(period_ns / 4);
    if realtime {
        set_timer_slack_ns(1);
    }
    let high = link.flow_high_water(limits);
    let (mut rt, mut p2c, mut c2p, mut wake) = (hist(), hist(), hist(), hist());
    let mut r = RingPlantReport {
        payload: Payload::of::<NX, NU>(),
        ..RingPlantReport::default()
    };
    let mut analyzed = 0u64;
    let mut sample = StateSample::<NX, NU>::blank(0);
    let mut loop_cpu = LoopCpu::default();
    loop_cpu.open();
    let t0 = monotonic_ns();
    let mut base = t0 + period_ns;
    for k in 0..samples {
        if stop_requested() {
            return Err(TransportError::Terminated.into());
        }
        if realtime {
            let deadline = base + k * period_ns;
            let now = monotonic_ns();
            if now > deadline + period_ns {
                r.overruns += 1;
                base += now - deadline;
                wake.record(now - deadline).ok();
            } else {
                let woke = wait_until_ns(deadline, spin_ns, stop_requested);
                wake.record(woke.saturating_sub(deadline).max(1)).ok();
            }
        }
        // Lockstep flow control on the analyzer's progress, as the pipeline's plant does.
        if limits.flow_control && k.is_multiple_of(limits.flow_check_every()) {
            if let Some(a) = link.analyzer_progress()? {
                analyzed = analyzed.max(a);
            }
            if k.saturating_sub(analyzed) >= high {
                r.flow_waits += 1;
                link.flush_analyzer()?;
                let waited = Instant::now();
                while k.saturating_sub(analyzed) > high / 2 {
                    link.wait_analyzer(Duration::from_secs(1))?;
                    if let Some(a) = link.analyzer_progress()? {
                        analyzed = analyzed.max(a);
                    }
                    if waited.elapsed() > timeout {
                        return Err(silent("the analyzer does not keep up", args));
                    }
                }
            }
        }
        let last = k + 1 == samples;
        sample.tick = k;
        sample.flags = if last { flags::FINAL } else { 0 };
        sample.sent_ns = monotonic_ns();
        link.send_sample(&sample)?;
        let wake_analyzer = k.is_multiple_of(limits.wake_every) || last;
        r.ticks += 1;
        if last {
            link.to_analyzer(&sample, wake_analyzer)?;
            break;
        }
        // Command k: lockstep waits for it, realtime until one period after the publication.
        let bound = sample.sent_ns + if realtime { period_ns } else { u64::MAX / 4 };
        let waited = Instant::now();
        let got = loop {
            let now = monotonic_ns();
            if now >= bound {
                break None;
            }
            let left = Duration::from_nanos((bound - now).min(1_000_000_000));
            let c = link.next_command(left, realtime)?;
            r.commands_taken += u64::from(c.is_some());
            match c {
                Some(c) if c.tick == k && c.phase != phase::EPISODE_END => {
                    r.commands += 1;
                    break Some((c, monotonic_ns()));
                }
                Some(_) => {}
                None if waited.elapsed() > timeout => {
                    return Err(silent("the controller is silent", args));
                }
                None => {}
            }
        };
        // As the pipeline's plant: the analyzer's part once the command came.
        link.to_analyzer(&sample, wake_analyzer)?;
        match got {
            Some((c, received)) => {
                let v = received.saturating_sub(sample.sent_ns).max(1);
                if realtime {
                    rt.record_correct(v, period_ns).ok();
                } else {
                    rt.record(v).ok();
                }
                r.late += u64::from(v * 5 > period_ns);
                p2c.record(c.sample_received_ns.saturating_sub(sample.sent_ns).max(1))
                    .ok();
                c2p.record(received.saturating_sub(c.sent_ns).max(1)).ok();
                sample.command_tick = k;
                sample.command_received_ns = received;
            }
            None => {
                r.missed += 1;
                sample.command_tick = u64::MAX;
                sample.command_received_ns = 0;
            }
        }
    }
    r.wall_s = (monotonic_ns() - t0) as f64 * 1e-9;
    loop_cpu.close();
    r.loop_cpu_s = loop_cpu.seconds();
    r.command_bytes = link
        .received_bytes()
        .unwrap_or(r.commands_taken * size_of::<Command<NX, NU>>() as u64);
    r.round_trip = Dist::of(&rt, period_ns);
    r.plant_to_controller = Dist::of(&p2c, period_ns);
    r.controller_to_plant = Dist::of(&c2p, period_ns);
    r.wake_lateness = Dist::of(&wake, period_ns);
    await_analyzer(link, analyzed, samples, timeout.min(ANALYZER_DRAIN_MAX))?;
    (r.cpu_s, r.max_rss_kib) = process_usage();
    Ok(r)
}

/// After the last sample: wait (bounded by `timeout`) until the analyzer has
/// taken all `samples`. An iceoryx2 publisher that goes away takes the samples
/// still queued for a reader with it, so a plant that exited at once lost the
/// end of the run for an analyzer that drained late (a descheduled analyzer
/// then waited for a last sample that never came). Past the bound it carries
/// on: an analyzer that lost samples says so itself.
fn await_analyzer<const NX: usize, const NU: usize>(
    link: &mut impl RingPlant<NX, NU>,
    mut analyzed: u64,
    samples: u64,
    timeout: Duration,
) -> Result<(), CliError> {
    let waited = Instant::now();
    while analyzed < samples && waited.elapsed() < timeout {
        link.wait_analyzer(Duration::from_millis(10))?;
        if let Some(a) = link.analyzer_progress()? {
            analyzed = analyzed.max(a);
        }
    }
    Ok(())
}

/// The longest a ring plant waits for its analyzer after the last sample (a
/// realtime run longer than the plant's progress buffer, which it does not
/// drain, may have discarded the last progress message: it then waits this long).
const ANALYZER_DRAIN_MAX: Duration = Duration::from_secs(5);

fn controller<const NX: usize, const NU: usize>(
    args: &RingNodeArgs,
    link: &mut impl RingController<NX, NU>,
) -> Result<RingPeerReport, CliError> {
    connect(args, link)?;
    let mut r = RingPeerReport::default();
    let mut quiet = Instant::now();
    let mut loop_cpu = LoopCpu::default();
    loop {
        let Some(s) = link.next_sample(Duration::from_secs(1))? else {
            if quiet.elapsed().as_secs_f64() > args.connect_timeout {
                return Err(silent("no sample from the plant", args));
            }
            continue;
        };
        let received = monotonic_ns();
        loop_cpu.open();
        quiet = Instant::now();
        r.samples += 1;
        if s.flags & flags::FINAL != 0 {
            break;
        }
        let mut c = Command::<NX, NU>::zero(phase::MEASURABLE, s.tick, received);
        c.sent_ns = monotonic_ns();
        link.send_command(&c)?;
        r.commands += 1;
    }
    link.finish()?;
    loop_cpu.close();
    r.loop_cpu_s = loop_cpu.seconds();
    r.sample_bytes = link
        .received_bytes()
        .unwrap_or(r.samples * size_of::<StateSample<NX, NU>>() as u64);
    (r.cpu_s, r.max_rss_kib) = process_usage();
    Ok(r)
}

fn analyzer<const NX: usize, const NU: usize>(
    args: &RingNodeArgs,
    link: &mut impl RingAnalyzer<NX, NU>,
) -> Result<RingPeerReport, CliError> {
    connect(args, link)?;
    let period_ns = (1e9 / args.rate).round() as u64;
    let mut lag = hist();
    let mut r = RingPeerReport::default();
    let mut quiet = Instant::now();
    let mut loop_cpu = LoopCpu::default();
    let mut done = false;
    while !done {
        let n = link.next_batch(Duration::from_secs(1), &mut |item| match item {
            Item::Sample(s) => {
                let now = monotonic_ns();
                lag.record(now.saturating_sub(s.sent_ns).max(1)).ok();
                r.samples += 1;
                done |= s.flags & flags::FINAL != 0;
            }
            Item::Command(_) => r.commands += 1,
        })?;
        // The last progress message also tells the plant it may go (it waits for it, bounded).
        if n > 0 {
            loop_cpu.open();
            link.send_progress(r.samples)?;
            quiet = Instant::now();
        } else if quiet.elapsed().as_secs_f64() > args.connect_timeout {
            return Err(silent("no sample from the plant", args));
        }
    }
    r.analyzer_lag = Dist::of(&lag, period_ns);
    loop_cpu.close();
    r.loop_cpu_s = loop_cpu.seconds();
    r.sample_bytes = link
        .received_bytes()
        .unwrap_or(r.samples * size_of::<StateSample<NX, NU>>() as u64);
    (r.cpu_s, r.max_rss_kib) = process_usage();
    Ok(r)
}
