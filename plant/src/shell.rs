//! The plant process: the [`PlankBlockPlant`] component behind iceoryx2.
//!
//! How it works:
//! 1. Load the Bundle (`--bundle`), recover its scenario, build the model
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
//!      ([`PlankBlockPlant::step_holding`]). A plant more than one period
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

use crate::{PlankBlockPlant, PlantError};
use hdrhistogram::Histogram;
use refspread::bundle::LoadedBundle;
use refspread::sim::SimOptions;
use refspread::study::{PlankBlockSetup, perturbed_state};
use refspread::transport::{
    Handshake, Identity, Limits, Pacing, PlantPorts, Result, Role, Run, TickAllocations,
    TransportError, Wake, default_out_dir, open_bundle, pin_or_say, process_alive, process_usage,
    set_timer_slack_ns, stop_requested, wait_until_ns,
};
use refspread::wire::inject::{Inject, InjectPlan};
use refspread::wire::{
    Command, Rejects, SCHEMA_VERSION, StateSample, WireError, flags, hello_state, monotonic_ns,
    phase, role,
};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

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
    /// Poll the event for up to this many microseconds before blocking on it (bounded
    /// spin-then-block; 0: block at once).
    #[arg(long, default_value_t = 0.0)]
    pub wait_spin_us: f64,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
    /// Soak: each episode starts from `alpha(t0) + eps * direction` drawn from (seed, episode):
    /// direction `a (5.27) + (1 - a) (5.32)` with `a` uniform in [0, 1], eps uniform in
    /// [0.05, 1] (general 8-D directions leave the validity domain for most draws at the
    /// scenario's gains). Recorded per episode in plant.json (`perturbations`).
    #[arg(long)]
    pub perturb_seed: Option<u64>,
}

/// One episode's seeded perturbation (`--perturb-seed`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Perturbation {
    /// Episode (1-based).
    pub episode: u32,
    /// Weight of the (5.27) direction; (5.32) has `1 - a`.
    pub a: f64,
    /// Size.
    pub eps: f64,
    /// Direction, state order of (5.19).
    pub direction: [f64; 8],
}

impl Perturbation {
    /// The perturbation of `episode` under `seed` (splitmix64 of both: reproducible).
    pub fn draw(seed: u64, episode: u32) -> Perturbation {
        let mut z = seed ^ (u64::from(episode)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        let mut next = || {
            z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((x ^ (x >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let a = next();
        let eps = 0.05 + 0.95 * next();
        let (c1, c3) = (
            refspread::scenario::Case::Case1.direction(),
            refspread::scenario::Case::Case3.direction(),
        );
        let direction = std::array::from_fn(|i| a * c1[i] + (1.0 - a) * c3[i]);
        Perturbation {
            episode,
            a,
            eps,
            direction,
        }
    }
}

/// Percentiles in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Micros {
    /// Values recorded.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Maximum.
    pub max: f64,
}

impl Micros {
    fn of(h: &Histogram<u64>) -> Micros {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        Micros {
            count: h.len(),
            p50: us(0.5),
            p90: us(0.9),
            p99: us(0.99),
            p999: us(0.999),
            max: h.max() as f64 / 1000.0,
        }
    }
}

/// What the plant did (`plant.json`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PlantReport {
    /// The run.
    pub run_id: String,
    /// `lockstep` or `realtime`.
    pub pacing: String,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Ticks per episode (samples `0..=ticks`).
    pub ticks_per_episode: u32,
    /// Episodes asked for.
    pub episodes_requested: u32,
    /// Episodes that reached their last tick.
    pub episodes_completed: u32,
    /// Samples published (all episodes).
    pub samples: u64,
    /// Commands that arrived after 0.2 period (realtime).
    pub late: u64,
    /// Ticks whose command did not arrive within one period (realtime): the last command was held.
    pub missed: u64,
    /// Ticks that held the previous command's feedback.
    pub held: u64,
    /// Ticks run on feedforward only.
    pub fallback: u64,
    /// Commands the plant refused: malformed (schema, non-finite), duplicate or out-of-order
    /// ticks (never applied; the plant waited on for the valid one).
    pub rejected: u64,
    /// `rejected` by reason.
    pub rejected_by_reason: Rejects,
    /// Faults seen (a peer died or rejoined) and when the plant acted on them.
    pub faults: Vec<Fault>,
    /// Samples the controller refused (it answered "refused": feedforward only).
    pub refused_by_controller: u64,
    /// Commands that came after their tick was over (realtime).
    pub stale_commands: u64,
    /// Publications that reached fewer than the two readers.
    pub short_deliveries: u64,
    /// Lockstep: times the plant waited for the analyzer to catch up (flow control).
    pub flow_waits: u64,
    /// Realtime: times the plant was more than one period behind and re-anchored its schedule.
    pub overruns: u64,
    /// Realtime: total schedule slip from overruns [ms].
    pub slip_ms: f64,
    /// Wall time from tick 0 to the end [s].
    pub wall_s: f64,
    /// Sample published -> its command received, as the plant saw it [us].
    pub round_trip_us: Micros,
    /// Realtime: publication time minus deadline [us].
    pub wake_lateness_us: Micros,
    /// FNV-1a over every sample's science digest, in order.
    pub digest: String,
    /// CPU time of the process (user + system) [s].
    pub cpu_s: f64,
    /// Peak resident set of the process [KiB].
    pub max_rss_kib: u64,
    /// Heap allocations per tick of the tick loop from episode 2 on; null
    /// for a single episode.
    pub allocations_per_tick: TickAllocations,
    /// Why the run stopped early, if it did.
    pub error: Option<String>,
    /// Files written.
    pub files: Vec<String>,
    /// `--perturb-seed`: every episode's initial perturbation.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub perturbations: Vec<Perturbation>,
}

fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

/// The trace file's header.
pub const TRACE_HEADER: &str = "episode,tick,t,flags,mode,macro_index,micro_index,n_events,command_tick,digest,sent_ns,command_received_ns,x_l,y_l,theta_l,phi,xdot_l,ydot_l,thetadot_l,phidot,u1,u2,u3";

fn trace_row(episode: u32, s: &StateSample<8, 3>) -> String {
    let mut row = format!(
        "{episode},{},{:.9},{},{},{},{},{},{},{:016x},{},{}",
        s.tick,
        s.t,
        s.flags,
        s.mode,
        s.macro_index,
        s.micro_index,
        s.n_events,
        s.command_tick as i64,
        s.science_digest(),
        s.sent_ns,
        s.command_received_ns
    );
    for v in s.x.iter().chain(&s.u_applied) {
        row.push_str(&format!(",{v:e}"));
    }
    row
}

struct Counters {
    late: u64,
    missed: u64,
    refused: u64,
    stale: u64,
    short: u64,
    overruns: u64,
    slip_ns: u64,
    samples: u64,
    completed: u32,
    digest: u64,
    flow_waits: u64,
    rejects: Rejects,
}

/// A fault the plant saw, or its end (`plant.json` `faults`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Fault {
    /// `controller_died`, `controller_rejoined`, `closed_loop_resumed`,
    /// `analyzer_died`, `analyzer_rejoined`.
    pub event: String,
    /// The peer's process id.
    pub pid: u32,
    /// Episode (1-based) and tick at which the plant acted on it.
    pub episode: u32,
    /// Tick.
    pub tick: u64,
    /// When the plant noticed it (`CLOCK_MONOTONIC` ns, comparable with the
    /// trace's stamps and with a test's clock).
    pub at_ns: u64,
    /// `closed_loop_resumed`: when the restarted controller published its first command.
    pub command_sent_ns: Option<u64>,
}

/// What waiting for command k gave.
enum Got {
    /// The command and when it arrived.
    Command(Command<8, 3>, u64),
    /// Realtime: no command within the period (the controller lives).
    Missed,
    /// The controller process is gone.
    ControllerDead,
}

/// Everything the tick loop needs.
struct Loop<'a> {
    args: &'a PlantArgs,
    bundle: &'a LoadedBundle<8, 3>,
    run: &'a Run,
    ports: &'a PlantPorts<8, 3>,
    hs: Handshake,
    limits: Limits,
    period_ns: u64,
    spin_ns: u64,
    /// The controller's pid while one is connected; `None`: the plant runs
    /// on feedforward (FALLBACK) until a controller rejoins.
    controller: Option<u32>,
    /// The analyzer's pid while one is connected.
    analyzer: Option<u32>,
    /// Lockstep flow control on the analyzer's progress is on.
    flow: bool,
    /// The analyzer's progress: samples it has taken.
    analyzed: u64,
    c: Counters,
    rt: Histogram<u64>,
    lateness: Histogram<u64>,
    trace: Vec<StateSample<8, 3>>,
    faults: Vec<Fault>,
    /// A controller rejoined: the next command it sends resumes closed-loop control.
    resume_pending: bool,
    /// Tick of the last command applied in this episode.
    last_applied: Option<u64>,
    episode: u32,
    inject: InjectPlan,
    /// Look for restarted peers every this many ticks while one is missing.
    pump_every: u64,
}

impl Loop<'_> {
    fn fault(&mut self, event: &str, pid: u32, tick: u64) {
        self.faults.push(Fault {
            event: event.into(),
            pid,
            episode: self.episode,
            tick,
            at_ns: monotonic_ns(),
            command_sent_ns: None,
        });
    }

    /// [`Self::fault`], said in one line: `who (pid P) happened at episode E
    /// tick K` and what the plant does about it.
    fn fault_said(&mut self, event: &str, pid: u32, k: u64, who: &str, happened: &str, then: &str) {
        self.fault(event, pid, k);
        refspread::say!(
            "plant: run {}: {who} (pid {pid}) {happened} at episode {} tick {k}{then}",
            self.run.id(),
            self.episode
        );
    }

    /// The queued command for tick `k`; refuses (and counts) malformed,
    /// duplicate and out-of-order commands, drops stale ones (realtime: a
    /// command for a tick that is over) and episode markers.
    fn take_command(&mut self, k: u64) -> Result<Option<Command<8, 3>>> {
        while let Some(c) = self.ports.receive_command()? {
            if c.phase == phase::EPISODE_END {
                continue;
            }
            if let Err(e) = c.check() {
                self.c.rejects.count(&e);
                continue;
            }
            if c.tick == k {
                return Ok(Some(c));
            }
            match self.last_applied {
                Some(l) if c.tick == l => self.c.rejects.count(&WireError::Duplicate(c.tick)),
                Some(l) if c.tick < l => self.c.rejects.count(&WireError::OutOfOrder {
                    got: c.tick,
                    expected: k,
                }),
                _ if c.tick > k => self.c.rejects.count(&WireError::OutOfOrder {
                    got: c.tick,
                    expected: k,
                }),
                _ => self.c.stale += 1,
            }
        }
        Ok(None)
    }

    /// Is the controller (pid) gone? Cheap (`kill(pid, 0)` + /proc, a few
    /// microseconds; no node-registry walk on the tick path).
    fn controller_dead(&self, pid: u32) -> bool {
        !process_alive(pid)
    }

    /// Wait for command `k`: lockstep as long as the controller lives
    /// (checking it every period, so its death is seen within about one
    /// period, not after a long liveness poll), realtime until `bound_ns`.
    fn wait_command(&mut self, k: u64, pid: u32, bound_ns: Option<u64>) -> Result<Got> {
        let started = Instant::now();
        let poll = Duration::from_nanos(self.period_ns.max(100_000));
        loop {
            if let Some(c) = self.take_command(k)? {
                return Ok(Got::Command(c, monotonic_ns()));
            }
            if stop_requested() {
                return Err(TransportError::Terminated);
            }
            let now = monotonic_ns();
            let timeout = match bound_ns {
                Some(b) if now >= b => {
                    return Ok(if self.controller_dead(pid) {
                        Got::ControllerDead
                    } else {
                        Got::Missed
                    });
                }
                Some(b) => Duration::from_nanos(b - now),
                // A stalled but live controller (e.g. SIGSTOP): check every
                // 10 ms after 100 ms, every 50 ms after 1 s (~0.2 % CPU).
                None if started.elapsed() > Duration::from_secs(1) => {
                    poll.max(Duration::from_millis(50))
                }
                None if started.elapsed() > Duration::from_millis(100) => {
                    poll.max(Duration::from_millis(10))
                }
                None => poll,
            };
            let w = self.ports.wait_command_for(timeout, bound_ns.is_some())?;
            if w == Wake::Quiet && bound_ns.is_none() {
                if self.controller_dead(pid) {
                    return Ok(Got::ControllerDead);
                }
                let silent = started.elapsed();
                if silent.as_secs_f64() > self.args.silence_timeout {
                    return Err(TransportError::Timeout(format!(
                        "plant: run {}: the controller (pid {pid}) is alive but has not answered tick {k} for {:.0} s (--silence-timeout)",
                        self.run.id(),
                        silent.as_secs_f64()
                    )));
                }
            }
        }
    }

    /// No controller known: a command for tick `k` until `bound_ns`, if one comes.
    fn wait_any_command(&mut self, k: u64, bound_ns: u64) -> Result<Option<(Command<8, 3>, u64)>> {
        loop {
            if let Some(c) = self.take_command(k)? {
                return Ok(Some((c, monotonic_ns())));
            }
            let now = monotonic_ns();
            if now >= bound_ns {
                return Ok(None);
            }
            self.ports
                .wait_command_precise(Duration::from_nanos(bound_ns - now))?;
        }
    }

    /// While a peer is missing: take the Hellos of restarted peers.
    fn watch_for_peers(&mut self, k: u64) -> Result<()> {
        if self.controller.is_some() && self.analyzer.is_some() {
            return Ok(());
        }
        for h in self.hs.newcomers()? {
            if h.state != hello_state::READY || !process_alive(h.pid) {
                continue;
            }
            if h.role == role::CONTROLLER && self.controller.is_none() {
                self.controller = Some(h.pid);
                self.resume_pending = true;
                self.fault_said(
                    "controller_rejoined",
                    h.pid,
                    k,
                    "a controller",
                    "joined",
                    "; closed-loop control resumes with its first command",
                );
            } else if h.role == role::ANALYZER && self.analyzer.is_none() {
                self.analyzer = Some(h.pid);
                self.fault_said("analyzer_rejoined", h.pid, k, "an analyzer", "joined", "");
            }
        }
        Ok(())
    }

    fn controller_died(&mut self, pid: u32, k: u64) {
        self.controller = None;
        self.resume_pending = false;
        self.fault_said(
            "controller_died",
            pid,
            k,
            "the controller",
            "died",
            "; running on the extended feedforward (flag FALLBACK) until a controller rejoins",
        );
    }

    fn analyzer_died(&mut self, pid: u32, k: u64) {
        self.analyzer = None;
        // A restarted analyzer counts its progress from zero: stop pacing on it.
        self.flow = false;
        self.fault_said(
            "analyzer_died",
            pid,
            k,
            "the analyzer",
            "died",
            "; carrying on without it",
        );
    }

    /// Lockstep runs longer than the analyzer's buffer: wait until the
    /// analyzer has caught up enough that the next samples fit.
    fn pace_on_analyzer(&mut self) -> Result<()> {
        let Some(pid) = self.analyzer else {
            return Ok(());
        };
        if let Some(a) = self.ports.analyzer_progress()? {
            self.analyzed = self.analyzed.max(a);
        }
        let high = self.limits.flow_high_water();
        if self.c.samples.saturating_sub(self.analyzed) < high {
            return Ok(());
        }
        self.c.flow_waits += 1;
        let started = Instant::now();
        self.ports.notify_analyzer()?;
        loop {
            self.ports.wait_analyzer(Duration::from_millis(10))?;
            if let Some(a) = self.ports.analyzer_progress()? {
                self.analyzed = self.analyzed.max(a);
            }
            if self.c.samples.saturating_sub(self.analyzed) <= high / 2 {
                return Ok(());
            }
            if !process_alive(pid) {
                let k = self.trace.last().map_or(0, |s| s.tick);
                self.analyzer_died(pid, k);
                return Ok(());
            }
            let waited = started.elapsed();
            if waited.as_secs_f64() > self.args.silence_timeout {
                refspread::say!(
                    "plant: run {}: the analyzer (pid {pid}) does not keep up; carrying on without waiting for it",
                    self.run.id(),
                );
                self.flow = false;
                return Ok(());
            }
        }
    }

    fn inject(&self, sample: &StateSample<8, 3>) -> Result<()> {
        for kind in self.inject.at(self.episode, sample.tick) {
            let mut bad = *sample;
            match kind {
                Inject::NonFinite => bad.x[0] = f64::NAN,
                Inject::Schema => bad.schema = SCHEMA_VERSION + 1,
                Inject::Duplicate => {}
                Inject::OutOfOrder => bad.tick -= 3,
            }
            self.ports.publish(&bad)?;
        }
        Ok(())
    }

    fn publish(&mut self, sample: &mut StateSample<8, 3>, k_global: u64, last: bool) -> Result<()> {
        if self.flow && k_global.is_multiple_of(self.limits.flow_check_every()) {
            self.pace_on_analyzer()?;
        }
        sample.episode = self.episode;
        sample.sent_ns = monotonic_ns();
        let reached = self.ports.publish(sample)?;
        if !self.inject.is_empty() {
            self.inject(sample)?;
        }
        self.c.samples += 1;
        self.c.digest = fold_digest(self.c.digest, sample.science_digest());
        if self.trace.len() < self.trace.capacity() {
            self.trace.push(*sample);
        }
        if reached < 2 {
            self.c.short += 1;
        }
        let listeners = self.ports.notify_controller()?;
        if (k_global.is_multiple_of(self.limits.wake_every) || last)
            && let Some(pid) = self.analyzer
            && self.ports.notify_analyzer()? == 0
            && !process_alive(pid)
        {
            self.analyzer_died(pid, sample.tick);
        }
        if listeners == 0
            && !last
            && let Some(pid) = self.controller
            && self.controller_dead(pid)
        {
            self.controller_died(pid, sample.tick);
        }
        Ok(())
    }

    /// One episode; returns the plant error that ended it early, if any.
    fn episode(
        &mut self,
        plant: &mut PlankBlockPlant<'_>,
        k_global: &mut u64,
    ) -> Result<Option<PlantError>> {
        let realtime = self.args.pacing == Pacing::Realtime;
        let mut sample = plant.initial_sample();
        let mut base = monotonic_ns() + self.period_ns;
        let mut k = 0u64;
        self.last_applied = None;
        loop {
            if stop_requested() {
                return Err(TransportError::Terminated);
            }
            // A missing peer's restart is looked for every ~10 ms (reading the
            // Hellos costs 0.3-0.7 ms here), and at once when a command comes.
            if (*k_global).is_multiple_of(self.pump_every) {
                self.watch_for_peers(k)?;
            }
            self.bundle.release_pages_at(*k_global);
            if realtime {
                let deadline = base + k * self.period_ns;
                let now = monotonic_ns();
                if now > deadline + self.period_ns {
                    self.c.overruns += 1;
                    self.c.slip_ns += now - deadline;
                    base += now - deadline;
                    self.lateness.record(now - deadline).ok();
                } else {
                    let woke = wait_until_ns(deadline, self.spin_ns, stop_requested);
                    self.lateness
                        .record(woke.saturating_sub(deadline).max(1))
                        .ok();
                }
            }
            let last = plant.finished();
            self.publish(&mut sample, *k_global, last)?;
            *k_global += 1;
            if last {
                return Ok(None);
            }
            let mut extra = 0;
            let got = match self.controller {
                // No controller: wait for a restarted one's answer, else
                // feedforward. Lockstep: one period (what keeps the plant at the
                // control rate, so that a restart can catch up with the run).
                // Realtime: half a period (a restarted controller answers in
                // ~0.2 ms), so the tick is integrated before the next deadline;
                // a full period would publish every tick late by the
                // integration time and the plant would fall behind its rate.
                None => match self.wait_any_command(
                    k,
                    sample.sent_ns
                        + if realtime {
                            self.period_ns / 2
                        } else {
                            self.period_ns
                        },
                )? {
                    Some((c, received)) => {
                        self.watch_for_peers(k)?;
                        Got::Command(c, received)
                    }
                    None => Got::ControllerDead,
                },
                Some(pid) => {
                    let bound = realtime.then_some(sample.sent_ns + self.period_ns);
                    let g = self.wait_command(k, pid, bound)?;
                    if matches!(g, Got::ControllerDead) {
                        self.controller_died(pid, k);
                        if realtime {
                            // This tick's deadline passed without its command.
                            self.c.missed += 1;
                            extra |= flags::MISSED;
                        }
                    }
                    g
                }
            };
            if let Got::Command(c, received) = &got {
                let rt = received.saturating_sub(sample.sent_ns).max(1);
                if realtime {
                    self.rt.record_correct(rt, self.period_ns).ok();
                    if rt > self.period_ns / 5 {
                        self.c.late += 1;
                        extra |= flags::LATE;
                    }
                } else {
                    self.rt.record(rt).ok();
                }
                if self.resume_pending {
                    self.resume_pending = false;
                    let pid = self.controller.unwrap_or(0);
                    self.fault("closed_loop_resumed", pid, k);
                    if let Some(f) = self.faults.last_mut() {
                        f.at_ns = *received;
                        f.command_sent_ns = Some(c.sent_ns);
                    }
                }
            }
            let next = match got {
                Got::Command(c, received) if c.phase == phase::REFUSED => {
                    self.c.refused += 1;
                    plant.step(None, received, extra)
                }
                Got::Command(c, received) => {
                    self.last_applied = Some(c.tick);
                    plant.step(Some(&c), received, extra)
                }
                // A rejoined controller has not answered yet: what the plant
                // held is the dead controller's last command; stay on feedforward.
                Got::Missed if self.resume_pending => {
                    self.c.missed += 1;
                    plant.step(None, 0, flags::MISSED)
                }
                Got::Missed => {
                    self.c.missed += 1;
                    plant.step_holding(0, flags::MISSED)
                }
                // No controller: the extended feedforward mubar alone.
                Got::ControllerDead => plant.step(None, 0, extra),
            };
            match next {
                Ok(s) => sample = s,
                Err(e) => {
                    // Tell the others the episode (and the run) ended here.
                    let mut end = sample;
                    end.flags |= flags::FINAL | flags::DOMAIN_EXIT;
                    end.sent_ns = monotonic_ns();
                    self.ports.publish(&end)?;
                    self.ports.notify_controller()?;
                    self.ports.notify_analyzer()?;
                    return Ok(Some(e));
                }
            }
            k += 1;
        }
    }
}

fn fold_digest(h: u64, d: u64) -> u64 {
    d.to_le_bytes().iter().fold(h, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Run the plant process; the report is also written to `plant.json`.
pub fn main(args: &PlantArgs) -> Result<PlantReport> {
    refspread::transport::init();
    refspread::transport::set_wait_spin_us(args.wait_spin_us);
    pin_or_say("plant", args.cpu);
    let run = Run::new(&args.run_id)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir(run.id()));
    let (bundle, scenario) = open_bundle::<8, 3>(&args.bundle)?;
    // The model alone: the reference is the Bundle's (designing it again
    // would cost 15 ms and some megabytes that the plant never reads).
    let model = PlankBlockSetup::model_of(&scenario)
        .map_err(|e| TransportError::Refused(format!("plant: {e}")))?;
    let alpha0 = bundle.initial_reference_state();
    let x0 = perturbed_state(
        &alpha0,
        scenario.perturbation.eps,
        &scenario.perturbation.direction,
    );
    let id = Identity::of(&bundle);
    let limits = Limits::new(args.pacing, id.rate_hz, id.ticks, args.episodes);
    std::fs::create_dir_all(&out).map_err(|e| {
        TransportError::Other(format!("plant: cannot create {}: {e}", out.display()))
    })?;

    let inject = InjectPlan::from_env("REFSPREAD_TEST_INJECT_SAMPLES")
        .map_err(|e| TransportError::Refused(format!("plant: {e}")))?;
    let _cleanup = run.remove_files_when_done();
    let node = run.node(Role::Plant)?;
    let ports = PlantPorts::<8, 3>::open(&node, &run, &limits)?;
    let mut hs = Handshake::open(
        &node,
        &run,
        id.hello(Role::Plant, args.pacing, args.episodes),
        &id.bundle_path,
    )?;
    let peers = hs.await_peers(Duration::from_secs_f64(args.connect_timeout), || {
        ports.connections().missing_for_plant()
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
        bundle: &bundle,
        run: &run,
        ports: &ports,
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
        },
        rt: hist(),
        lateness: hist(),
        trace: Vec::with_capacity(id.ticks as usize + 2),
        faults: vec![],
        resume_pending: false,
        last_applied: None,
        episode: 0,
        inject,
        pump_every: ((id.rate_hz / 100.0).round() as u64).max(1),
    };

    let trace_path = out.join("plant-trace.csv");
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&trace_path).map_err(|e| {
        TransportError::Other(format!("plant: cannot write {}: {e}", trace_path.display()))
    })?);
    let write_err =
        |e: std::io::Error| TransportError::Other(format!("plant: {}: {e}", trace_path.display()));
    writeln!(csv, "{TRACE_HEADER}").map_err(write_err)?;

    let started = Instant::now();
    let (mut held, mut fallback, mut rejected) = (0, 0, 0);
    let mut k_global = 0u64;
    let mut outcome: Result<()> = Ok(());
    let mut perturbations = vec![];
    let mut allocs = TickAllocations::default();
    for ep in 1..=args.episodes {
        let x0 = match args.perturb_seed {
            Some(seed) => {
                let p = Perturbation::draw(seed, ep);
                perturbations.push(p);
                perturbed_state(&alpha0, p.eps, &p.direction)
            }
            None => x0,
        };
        let mut plant = allocs
            .exclude(|| PlankBlockPlant::new(model.clone(), SimOptions::default(), &bundle, x0));
        lp.trace.clear();
        lp.episode = ep;
        // The first episode warms up (the trace buffers and histograms grow to size).
        if ep == 2 {
            allocs.start();
        }
        let published = lp.c.samples;
        let r = lp.episode(&mut plant, &mut k_global);
        allocs.ticks(lp.c.samples - published);
        held += plant.held;
        fallback += plant.fallbacks;
        rejected += plant.rejected;
        allocs.exclude(|| -> Result<()> {
            for s in &lp.trace {
                writeln!(csv, "{}", trace_row(ep, s)).map_err(write_err)?;
            }
            Ok(())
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
    csv.flush().map_err(write_err)?;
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
        stale_commands: lp.c.stale,
        short_deliveries: lp.c.short,
        flow_waits: lp.c.flow_waits,
        overruns: lp.c.overruns,
        slip_ms: lp.c.slip_ns as f64 / 1e6,
        wall_s: wall,
        round_trip_us: Micros::of(&lp.rt),
        wake_lateness_us: Micros::of(&lp.lateness),
        digest: format!("{:016x}", lp.c.digest),
        cpu_s: process_usage().0,
        max_rss_kib: process_usage().1,
        allocations_per_tick: allocs,
        error: outcome.as_ref().err().map(|e| e.to_string()),
        files: vec![
            trace_path.display().to_string(),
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
