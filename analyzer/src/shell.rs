//! The analyzer process: the [`crate::Analyzer`] component behind
//! iceoryx2, for the system its Bundle's header names.
//!
//! How it works:
//! 1. Load the Bundle (choosing the registered system its header names),
//!    announce the Hello, wait for the plant's and refuse a
//!    mismatch; the plant's Hello gives the pacing (realtime enables
//!    coordinated-omission correction of the round trip at the control
//!    period) and the number of episodes.
//! 2. Open the data ports (a buffer of 0.5 s of ticks on each stream, or the
//!    whole lockstep run) and announce READY.
//! 3. Block on the `analyzer` event, which the plant notifies every few
//!    milliseconds' worth of ticks; on each wake drain both streams: before
//!    sample k it feeds the commands of ticks below k, then the sample
//!    (so the order is the in-process runner's), and publishes a
//!    [`refspread::wire::Report`] per tick. The controller's
//!    [`phase::EPISODE_END`] markers delimit episodes in the command stream.
//! 4. At the end (or after SIGINT/SIGTERM, or when the plant is gone) write
//!    `summary.json`, `latency/<hop>.hgrm` and `latency.png` into `--out`;
//!    `trace.csv` ([`TraceFile`]) gets each episode's rows when it ends.

use crate::output::{latency_plot, latency_table, write_hgrm_files};
use crate::{Analyzer, Counters, Hop, Percentiles, Summary, TraceFile};
use refspread::bundle::LoadedBundle;
use refspread::scenario::UnspecifiedStrategy;
use refspread::system::System;
use refspread::transport::{
    AnalyzerLink, BundleVisitor, Endpoint, Identity, Limits, LoopCpu, Pacing, Result, Role, Run,
    TickAllocations, TransportArgs, TransportError, Wake, default_out_dir, pin_or_say,
    process_usage, stop_requested, thread_allocations, with_bundle,
};
use refspread::wire::{Command, flags, hello_state, monotonic_ns, phase};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `refspread analyzer`: the analyzer process of a run.
#[derive(Debug, Clone, clap::Args)]
pub struct AnalyzerArgs {
    /// Run id shared by the three processes.
    #[arg(long)]
    pub run_id: String,
    /// The Bundle written by `refspread prepare` (the same file as the plant's).
    #[arg(long)]
    pub bundle: PathBuf,
    /// Where to write trace.csv (every episode), summary.json, latency/*.hgrm and latency.png
    /// [default: refspread-out/<run-id>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seconds to wait for the plant to join.
    #[arg(long, default_value_t = 60.0)]
    pub connect_timeout: f64,
    /// Do not draw latency.png.
    #[arg(long)]
    pub no_plot: bool,
    /// When the plant dies, wait for a new plant of the run instead of exiting
    /// (with a one-line message and exit code 1; the files are written either way).
    #[arg(long)]
    pub wait: bool,
    /// Pin the process to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub transport: TransportArgs,
}

/// How soon the analyzer notices that the plant died (it checks the plant's
/// pid whenever no batch came for this long).
const PLANT_CHECK: Duration = Duration::from_millis(30);

/// The analyzer's first sample (episode, tick) was not the run's first: it
/// joined a running run (a restart) and re-initialised the local model.
fn joined_mid_run(joined_at: Option<[u64; 2]>) -> bool {
    joined_at.is_some_and(|[episode, tick]| episode > 1 || tick > 0)
}

/// What the analyzer found (`summary.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AnalyzerReport {
    /// The run.
    pub run_id: String,
    /// `lockstep` or `realtime`.
    pub pacing: String,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Episodes the plant announced.
    pub episodes_requested: u32,
    /// Episodes seen to their last sample.
    pub episodes_completed: u32,
    /// Samples analysed (all episodes).
    pub samples: u64,
    /// Counters summed over the episodes.
    pub counters: Counters,
    /// Commands that arrived after their episode had ended.
    pub stray_commands: u64,
    /// Latency percentiles per hop over the whole run [us].
    pub latency_us: BTreeMap<&'static str, Percentiles>,
    /// Coordinated-omission correction at this period [ns] (realtime), or none.
    pub corrected_at_period_ns: Option<u64>,
    /// The science of every episode (the last may be partial if the run stopped early).
    pub episodes: Vec<Summary>,
    /// CPU time of the process (user + system) [s].
    pub cpu_s: f64,
    /// CPU time of the tick loop [s]: from the first sample taken to the
    /// last, each episode's trace rows (written at its end) left out.
    pub loop_cpu_s: f64,
    /// Peak resident set of the process [KiB].
    pub max_rss_kib: u64,
    /// Heap allocations per sample from episode 2 on, episode ends and
    /// liveness checks aside; null for a single episode.
    pub allocations_per_tick: TickAllocations,
    /// (episode, tick) of the first sample taken: not (1, 0) when this
    /// analyzer joined a running run (a restart).
    pub joined_at: Option<[u64; 2]>,
    /// The local model was re-initialised from the plant's current e_R
    /// because this analyzer joined a running run.
    pub local_model_reinitialized: bool,
    /// When it stopped taking samples (`CLOCK_MONOTONIC` ns): after the plant's
    /// death, the moment it noticed.
    pub ended_ns: u64,
    /// Why the run stopped early, if it did.
    pub error: Option<String>,
    /// Files written.
    pub files: Vec<String>,
}

struct Episodes<'b, const NX: usize, const NU: usize> {
    bundle: &'b LoadedBundle<NX, NU>,
    an: Analyzer<'b, NX, NU>,
    sample_episode: u32,
    cmd_episode: u32,
    peek: Option<Command<NX, NU>>,
    finished: Vec<(Summary, Counters)>,
    /// Where `trace.csv` goes, and the file once the first episode ended.
    out: PathBuf,
    trace: Option<TraceFile>,
    stray: u64,
    samples: u64,
    taken: u64,
    joined_at: Option<[u64; 2]>,
    allocs: TickAllocations,
    loop_cpu: LoopCpu,
}

impl<'b, const NX: usize, const NU: usize> Episodes<'b, NX, NU> {
    /// Feed queued commands of the current episode with tick below `upto`.
    fn feed_commands(&mut self, ports: &dyn AnalyzerLink<NX, NU>, upto: Option<u64>) -> Result<()> {
        loop {
            let c = match self.peek.take() {
                Some(c) => c,
                None => match ports.receive_command()? {
                    Some(c) => c,
                    None => return Ok(()),
                },
            };
            if c.phase == phase::EPISODE_END {
                self.cmd_episode += 1;
                continue;
            }
            if self.cmd_episode < self.sample_episode {
                self.stray += 1;
                continue;
            }
            if self.cmd_episode > self.sample_episode || upto.is_some_and(|u| c.tick >= u) {
                self.peek = Some(c);
                return Ok(());
            }
            self.an.on_command(&c, monotonic_ns());
        }
    }

    /// Close the episode: its rows are appended to `trace.csv` at once and
    /// dropped, so memory does not grow with the episodes.
    fn finish_episode(&mut self) -> Result<()> {
        let summary = self.an.summary();
        let trace = match &mut self.trace {
            Some(t) => t,
            None => {
                // A restarted analyzer that joined mid-run keeps the rows of
                // the episodes before the join.
                let path = self.out.join("trace.csv");
                let opened = if joined_mid_run(self.joined_at) {
                    TraceFile::append(&path)
                } else {
                    TraceFile::create(&path)
                };
                self.trace.insert(opened.map_err(io_err(&path))?)
            }
        };
        // Keyed by the plant's episode number, also after a join mid-run.
        trace
            .write_episode(self.sample_episode, self.an.trace())
            .map_err(io_err(trace.path()))?;
        let counters = self.an.counters;
        self.an.next_episode();
        self.finished.push((summary, counters));
        self.sample_episode += 1;
        Ok(())
    }

    /// Drain both streams; returns (samples processed, run over).
    fn pump(
        &mut self,
        ports: &dyn AnalyzerLink<NX, NU>,
        episodes: u32,
        run: &str,
    ) -> Result<(usize, bool)> {
        let mut n = 0;
        while let Some(s) = ports.receive_state()? {
            let received = monotonic_ns();
            self.loop_cpu.open();
            n += 1;
            self.taken += 1;
            // The first episode warms up (buffers grow to size, first pages of the Bundle).
            if s.episode >= 2 {
                self.allocs.start();
            }
            if self.joined_at.is_none() && s.check().is_ok() {
                self.joined_at = Some([s.episode as u64, s.tick]);
                if joined_mid_run(self.joined_at) {
                    // Restarted mid-run: start where the plant is.
                    self.sample_episode = s.episode.max(1);
                    self.cmd_episode = self.sample_episode;
                    self.an.reinitialize();
                    refspread::say!(
                        "analyzer: run {run}: joined the running run at episode {} tick {}; the local model is re-initialised from the current e_R",
                        s.episode,
                        s.tick
                    );
                }
            }
            self.feed_commands(ports, Some(s.tick))?;
            let exit = s.flags & flags::DOMAIN_EXIT != 0;
            if !exit {
                self.samples += 1;
                match self.an.on_sample(&s, received) {
                    Some(mut r) => {
                        r.analyzed = self.taken;
                        ports.publish_report(&r)?;
                        self.bundle.release_pages_at(s.tick);
                        self.allocs.ticks(1);
                    }
                    // Refused (malformed, duplicate, out of order): counted, and
                    // its flags mean nothing.
                    None => {
                        self.samples -= 1;
                        continue;
                    }
                }
            }
            if s.flags & flags::FINAL != 0 {
                let episode = if s.episode > 0 {
                    s.episode
                } else {
                    self.sample_episode
                };
                let mark = thread_allocations();
                self.loop_cpu.close();
                self.finish_episode()?;
                self.allocs.exclude_since(mark);
                if exit || episode >= episodes {
                    return Ok((n, true));
                }
            }
        }
        self.feed_commands(ports, None)?;
        Ok((n, false))
    }
}

fn add(total: &mut Counters, c: &Counters) {
    total.samples += c.samples;
    total.commands += c.commands;
    total.sample_gaps += c.sample_gaps;
    total.command_gaps += c.command_gaps;
    total.rejected += c.rejected;
    total.late += c.late;
    total.missed += c.missed;
    total.fallback += c.fallback;
    total.pulled += c.pulled;
}

fn io_err(what: &Path) -> impl Fn(std::io::Error) -> TransportError + '_ {
    move |e| TransportError::Other(format!("analyzer: cannot write {}: {e}", what.display()))
}

fn fmt_map(m: &BTreeMap<String, f64>) -> String {
    m.iter()
        .map(|(t, v)| format!("{t} s: {v:.4e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Run the analyzer process; the report is also written to `summary.json`.
/// With `--wait`, a plant's death is followed by waiting for a new plant.
pub fn main(args: &AnalyzerArgs) -> Result<AnalyzerReport> {
    refspread::transport::init();
    loop {
        match session(args) {
            Err(TransportError::PeerGone(msg)) if args.wait => {
                refspread::say!("{msg}; waiting for a new plant (--wait)");
            }
            r => return r,
        }
    }
}

/// One connection to a plant, from the handshake to the files.
fn session(args: &AnalyzerArgs) -> Result<AnalyzerReport> {
    pin_or_say("analyzer", args.cpu);
    let run = Run::new(&args.run_id)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir(run.id()));
    with_bundle(&args.bundle, Serve { args, run, out })
}

/// The analyzer's work once the system is known.
struct Serve<'a> {
    args: &'a AnalyzerArgs,
    run: Run,
    out: PathBuf,
}

impl BundleVisitor for Serve<'_> {
    type Output = AnalyzerReport;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        bundle: LoadedBundle<NX, NU>,
        scenario: Y::Scenario,
    ) -> Result<AnalyzerReport>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        let strategy = Y::control(&scenario).unspecified;
        serve(self.args, &self.run, &self.out, &bundle, strategy)
    }
}

/// Analyze one connection's samples and commands on the Bundle.
fn serve<const NX: usize, const NU: usize>(
    args: &AnalyzerArgs,
    run: &Run,
    out: &Path,
    bundle: &LoadedBundle<NX, NU>,
    strategy: UnspecifiedStrategy,
) -> Result<AnalyzerReport> {
    let id = Identity::of(bundle);
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let _cleanup = run.remove_files_when_done();
    let endpoint = Endpoint::open(run, Role::Analyzer, &args.transport)?;
    let mut hs = endpoint.handshake(
        run,
        id.hello(Role::Analyzer, Pacing::Lockstep, 0),
        &id.bundle_path,
    )?;
    let plant = hs.await_plant(Duration::from_secs_f64(args.connect_timeout))?;
    let pacing = Pacing::from_wire(plant.pacing).unwrap_or(Pacing::Lockstep);
    let limits = Limits::new(pacing, id.rate_hz, id.ticks, plant.episodes);
    let ports = endpoint.analyzer_ports::<NX, NU>(run, &limits)?;
    hs.announce(hello_state::READY)?;

    let period = (pacing == Pacing::Realtime).then(|| (1e9 / id.rate_hz).round() as u64);
    let mut eps = Episodes {
        bundle,
        an: Analyzer::new(bundle, period, strategy),
        sample_episode: 1,
        cmd_episode: 1,
        peek: None,
        finished: vec![],
        out: out.to_path_buf(),
        trace: None,
        stray: 0,
        samples: 0,
        taken: 0,
        joined_at: None,
        allocs: TickAllocations::default(),
        loop_cpu: LoopCpu::default(),
    };
    let mut noticed = None;
    let outcome: Result<()> = loop {
        if stop_requested() {
            break Err(TransportError::Terminated);
        }
        let (n, done) = match eps.pump(&*ports, plant.episodes, run.id()) {
            Ok(v) => v,
            Err(e) => break Err(e),
        };
        if done {
            // The last sample is analysed: the tick loop is over. The closing
            // notify often finds the plant gone, and iceoryx2 rebuilds a
            // notifier's connection table, allocating, whenever its set of
            // listeners changed.
            eps.allocs.stop();
        }
        if n > 0 {
            let _ = ports.end_batch(eps.taken);
        }
        if done {
            break Ok(());
        }
        if n == 0 {
            match ports.wait_batch(PLANT_CHECK) {
                Ok(Wake::Notified) => {}
                Ok(Wake::Quiet) => {
                    // Every quiet wake checks the plant (kill(pid, 0) or its zenoh token: microseconds).
                    let alive = eps
                        .allocs
                        .exclude(|| endpoint.alive(run, Role::Plant, plant.pid));
                    if !alive && run.stopping() {
                        // The launcher stops every process: a plant that
                        // went first is the stop, not a fault.
                        break Err(TransportError::Terminated);
                    }
                    if !alive {
                        noticed = Some(monotonic_ns());
                        // Remove what the dead plant left, so the next start finds a clean run.
                        run.cleanup_dead_nodes_logged("analyzer");
                        break Err(TransportError::PeerGone(format!(
                            "analyzer: run {}: the plant (pid {}) is gone after episode {} tick {}; reports flushed",
                            run.id(),
                            plant.pid,
                            eps.sample_episode,
                            eps.an.trace().last().map_or(0, |r| r.tick)
                        )));
                    }
                }
                Err(e) => break Err(e),
            }
        }
    };
    eps.allocs.stop();
    eps.loop_cpu.close();
    let ended_ns = noticed.unwrap_or_else(monotonic_ns);
    let completed = eps.finished.len() as u32;
    if !eps.an.trace().is_empty() {
        // A partial episode (the run stopped early): report it too.
        eps.finish_episode()?;
    }

    // Files. The Bundle's pages go first: the plot needs 7 MB for a moment,
    // and the last window of the tables would otherwise still be mapped.
    bundle.release_pages();
    let mut files: Vec<String> = eps
        .trace
        .iter()
        .map(|t| t.path().display().to_string())
        .collect();
    let mut total = Counters::default();
    for (_, counters) in eps.finished.iter() {
        add(&mut total, counters);
    }
    let latency = &eps.an.latency;
    files.extend(write_hgrm_files(latency, &out.join("latency")).map_err(io_err(out))?);
    if !args.no_plot {
        let png = out.join("latency.png");
        let title = format!(
            "refspread run {}: {} at {} Hz, {} samples",
            run.id(),
            pacing,
            id.rate_hz,
            eps.samples
        );
        match latency_plot(latency, &title, &png) {
            Ok(()) => files.push(png.display().to_string()),
            Err(e) => refspread::say!("analyzer: {e}"),
        }
    }
    let summary_path = out.join("summary.json");
    files.push(summary_path.display().to_string());
    let report = AnalyzerReport {
        run_id: run.id().to_owned(),
        pacing: pacing.to_string(),
        rate_hz: id.rate_hz,
        episodes_requested: plant.episodes,
        episodes_completed: completed,
        samples: eps.samples,
        counters: total,
        stray_commands: eps.stray,
        latency_us: Hop::ALL
            .iter()
            .map(|h| (h.key(), latency.percentiles(*h)))
            .collect(),
        corrected_at_period_ns: period,
        episodes: eps.finished.iter().map(|(s, _)| s.clone()).collect(),
        cpu_s: process_usage().0,
        loop_cpu_s: eps.loop_cpu.seconds(),
        max_rss_kib: process_usage().1,
        allocations_per_tick: eps.allocs,
        joined_at: eps.joined_at,
        local_model_reinitialized: joined_mid_run(eps.joined_at),
        ended_ns,
        error: outcome.as_ref().err().map(|e| e.to_string()),
        files,
    };
    let json = serde_json::to_string_pretty(&report).expect("plain data serializes");
    std::fs::write(&summary_path, json + "\n").map_err(io_err(&summary_path))?;
    outcome?;
    if !args.quiet {
        let mut text = format!(
            "analyzer: run {}: {} samples in {} episode(s), {} at {} Hz; sample gaps {}, command gaps {}, late {}, missed {}\n",
            report.run_id,
            report.samples,
            report.episodes_completed,
            report.pacing,
            report.rate_hz,
            total.sample_gaps,
            total.command_gaps,
            total.late,
            total.missed
        );
        text.push_str(&latency_table(
            Hop::ALL
                .iter()
                .map(|h| (h.key(), report.latency_us[h.key()])),
        ));
        if let Some(s) = report.episodes.last() {
            text.push_str(&format!(
                "e_R final {:.4e}; e_R at {}; prediction error at {}; max prediction error after the impact {:.4e}; peak ratio |e_C|/|e_R| {:.3}; final impacts at {:?} s\n",
                s.e_r_final,
                fmt_map(&s.e_r_at),
                fmt_map(&s.prediction_error_at),
                s.prediction_error_max_after_impact,
                s.peak_ratio_euclid_over_rs,
                s.final_impact_times
            ));
        }
        print!("{text}");
    }
    Ok(report)
}
