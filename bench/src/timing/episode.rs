//! The study's episodes, streamed, with RS and classic of one (rate, delay,
//! episode) sharing their common prefix.
//!
//! An episode keeps no samples: each goes to an [`EpisodeTally`] with its
//! mode-matched `|e_R|` (3.16) as the analyzer computes it
//! ([`refspread_analyzer::mode_matched_error`]), and the tally gives the
//! episode's [`EpisodeMetrics`].
//!
//! RS and classic differ only from the first event or the first nominal
//! `tau`, whichever comes first: before, both feed back the error to the
//! same ante-event segment with the same gain, the plant's drives add the
//! same feedforward, and the schedule draws the same fates from (seed,
//! episode). [`pair`] runs that prefix once, as RS, and forks it
//! ([`Plant::fork_as`], [`AnyController::fork_as`]) at the last tick start
//! before the plant jumped and at least [`TAU_MARGIN_TICKS`] ticks before
//! `tau`; each branch then runs alone. Bit for bit what two unshared runs
//! give (the tests below).

use super::Study;
use super::grid::Cell;
use super::metrics::{EpisodeMetrics, EpisodeTally};
use crate::inprocess::{Conditions, Feed, drive_tick};
use refspread::control::ControllerKind;
use refspread::system::System;
use refspread::wire::StateSample;
use refspread_analyzer::mode_matched_error;
use refspread_controller::AnyController;
use refspread_plant::{Plant, PlantError};
use std::ops::ControlFlow;

/// The shared prefix ends at the tick start `t_k` with `t_{k+1} >= tau`
/// (the first nominal `tau`): the tick before may have run ahead up to where
/// the next command came due, inside tick k ([`Plant::forecast`]), and the
/// classic drive stops at a `tau` inside whatever it integrates.
pub const TAU_MARGIN_TICKS: u64 = 1;

/// Ticks between the checkpoints [`pair`] forks from: a checkpoint is a
/// clone of the whole run, a replayed tick a tick; 8 keeps both small from
/// 250 Hz (about 250 shared ticks) to 4 kHz (about 4000).
pub const CHECKPOINT_TICKS: u64 = 8;

/// What a running episode records of its samples.
pub trait Record: Clone {
    /// Sample `s`, whose mode-matched `|e_R|` is `e_r`.
    fn observe<const NX: usize, const NU: usize>(&mut self, s: &StateSample<NX, NU>, e_r: f64);
}

impl Record for EpisodeTally {
    fn observe<const NX: usize, const NU: usize>(&mut self, s: &StateSample<NX, NU>, e_r: f64) {
        EpisodeTally::observe(self, s, e_r);
    }
}

/// One episode in progress: the plant, the controller, the command feed,
/// the last sample and what has been recorded of it.
pub struct Run<'a, Y, R, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
where
    Y: System<NQ, NX, NC, NU>,
    R: Record,
{
    plant: Plant<'a, Y::Mechanics, NQ, NX, NC, NU>,
    controller: AnyController<'a, NX, NU>,
    feed: Feed<'a>,
    sample: StateSample<NX, NU>,
    /// What the samples so far gave.
    pub record: R,
    /// `None` while running; then why it stopped (`Some(None)`: at `tf`).
    pub stopped: Option<Option<PlantError>>,
}

// Derived `Clone` would ask `Y: Clone`; the system is only a type-level tag.
impl<Y, R, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> Clone
    for Run<'_, Y, R, NQ, NX, NC, NU>
where
    Y: System<NQ, NX, NC, NU>,
    R: Record,
{
    fn clone(&self) -> Self {
        Run {
            plant: self.plant.clone(),
            controller: self.controller.clone(),
            feed: self.feed.clone(),
            sample: self.sample,
            record: self.record.clone(),
            stopped: self.stopped.clone(),
        }
    }
}

impl<'a, Y, R, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    Run<'a, Y, R, NQ, NX, NC, NU>
where
    Y: System<NQ, NX, NC, NU>,
    R: Record,
{
    /// Episode `episode` of a cell of rate `rate` under `conditions`, at
    /// its first sample.
    pub fn new(
        study: &'a Study<Y, NQ, NX, NC, NU>,
        rate: usize,
        conditions: &'a Conditions<NU>,
        episode: u32,
        record: R,
    ) -> Self {
        let w = &study.worlds[rate];
        let plant = Plant::with(
            w.setup.model.clone(),
            study.runner(rate).sim,
            &w.bundle,
            study.initial_state(rate, episode),
            conditions.actuation,
        );
        Run {
            sample: plant.initial_sample(),
            plant,
            controller: AnyController::new(
                conditions.actuation.controller,
                &w.bundle,
                w.setup.control().unspecified,
            ),
            feed: Feed::Schedule(conditions.schedule.episode(episode)),
            record,
            stopped: None,
        }
    }

    /// One tick ([`drive_tick`]); false once the episode has stopped.
    pub fn tick(&mut self) -> bool {
        if self.stopped.is_some() {
            return false;
        }
        let bundle = self.plant.bundle();
        let record = &mut self.record;
        let mut observe = |s: &StateSample<NX, NU>, _: Option<&_>| {
            record.observe(s, mode_matched_error(bundle, s).1.norm());
            ControlFlow::Continue(())
        };
        match drive_tick(
            &mut self.plant,
            &mut self.controller,
            &mut self.feed,
            &mut self.sample,
            &mut observe,
        ) {
            ControlFlow::Continue(()) => true,
            ControlFlow::Break(e) => {
                self.stopped = Some(e);
                false
            }
        }
    }

    /// Run to the end.
    pub fn finish(mut self) -> Self {
        while self.tick() {}
        self
    }

    /// This run as `kind`'s from now on (see the module doc: only valid in
    /// the shared prefix); `None` where it cannot fork.
    fn fork_as(&self, kind: ControllerKind) -> Option<Self> {
        Some(Run {
            plant: self.plant.fork_as(kind),
            controller: self.controller.fork_as(kind)?,
            feed: self.feed.clone(),
            sample: self.sample,
            record: self.record.clone(),
            stopped: self.stopped.clone(),
        })
    }

    /// Still where RS and classic run alike: the plant has not jumped, and
    /// the first nominal `tau` is more than [`TAU_MARGIN_TICKS`] ticks ahead.
    fn shared(&self, tau: f64) -> bool {
        let ahead = self.plant.tick() + TAU_MARGIN_TICKS;
        self.stopped.is_none() && !self.plant.jumped() && self.plant.bundle().tick_time(ahead) < tau
    }
}

/// Episode `episode` of the RS cell under `rs` and of the classic cell of
/// the same rate and delay, their common prefix run once: both runs at
/// their end, and the ticks they shared.
#[allow(clippy::type_complexity)]
pub fn pair<'a, Y, R, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    study: &'a Study<Y, NQ, NX, NC, NU>,
    rs: &'a Conditions<NU>,
    rate: usize,
    episode: u32,
    record: R,
) -> (
    Run<'a, Y, R, NQ, NX, NC, NU>,
    Run<'a, Y, R, NQ, NX, NC, NU>,
    u64,
)
where
    Y: System<NQ, NX, NC, NU>,
    R: Record,
{
    debug_assert_eq!(rs.actuation.controller, ControllerKind::Rs);
    let tau = study.worlds[rate]
        .bundle
        .events()
        .first()
        .map_or(f64::INFINITY, |e| e.tau);
    let mut run = Run::new(study, rate, rs, episode, record);
    // The fork is the run after its last shared tick start: taken from the
    // latest checkpoint (one every CHECKPOINT_TICKS ticks) and replayed to
    // there, deterministically, instead of a clone at every tick.
    let mut checkpoint = (run.clone(), 0u64);
    let mut ticks = 0u64;
    while run.shared(tau) {
        if ticks.is_multiple_of(CHECKPOINT_TICKS) && ticks > checkpoint.1 {
            checkpoint = (run.clone(), ticks);
        }
        run.tick();
        ticks += 1;
    }
    let (mut fork, mut at) = checkpoint;
    while at + 1 < ticks {
        fork.tick();
        at += 1;
    }
    let classic = fork
        .fork_as(ControllerKind::Classic)
        .expect("RS forks as classic");
    let shared = classic.plant.tick();
    (run.finish(), classic.finish(), shared)
}

/// The metrics of `episode` in every cell of one (rate, delay): `cells`
/// in their order, RS and classic sharing their prefix when both are there.
pub fn metrics_of_group<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    study: &Study<Y, NQ, NX, NC, NU>,
    cells: &[Cell],
    episode: u32,
) -> Vec<EpisodeMetrics>
where
    Y: System<NQ, NX, NC, NU>,
{
    let conditions: Vec<Conditions<NU>> = cells.iter().map(|c| study.conditions(c)).collect();
    let find = |k| cells.iter().position(|c| c.controller == k);
    let mut out: Vec<Option<EpisodeMetrics>> = vec![None; cells.len()];
    let done =
        |r: Run<'_, Y, EpisodeTally, NQ, NX, NC, NU>| r.record.finish(r.stopped.flatten().as_ref());
    if let (Some(i), Some(j)) = (find(ControllerKind::Rs), find(ControllerKind::Classic)) {
        let (a, b, _) = pair(
            study,
            &conditions[i],
            cells[i].rate,
            episode,
            EpisodeTally::default(),
        );
        out[i] = Some(done(a));
        out[j] = Some(done(b));
    }
    cells
        .iter()
        .zip(&conditions)
        .zip(out)
        .map(|((c, k), m)| {
            m.unwrap_or_else(|| {
                done(Run::new(study, c.rate, k, episode, EpisodeTally::default()).finish())
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::TimingCmd;
    use clap::Parser;
    use refspread::system::PlankBlockSystem;

    /// The tally and every sample's digest.
    #[derive(Clone, Default)]
    struct Digests {
        tally: EpisodeTally,
        digests: Vec<u64>,
    }

    impl Record for Digests {
        fn observe<const NX: usize, const NU: usize>(&mut self, s: &StateSample<NX, NU>, e_r: f64) {
            self.tally.observe(s, e_r);
            self.digests.push(s.science_digest());
        }
    }

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        cmd: TimingCmd,
    }

    type PlankBlockStudy = Study<PlankBlockSystem, 4, 8, 2, 3>;

    fn study(args: &[&str]) -> PlankBlockStudy {
        let cli = Cli::parse_from([&["timing"][..], args].concat());
        Study::resolve(&cli.cmd).unwrap()
    }

    #[test]
    fn rs_and_classic_sharing_their_prefix_are_bit_identical_to_unshared_runs() {
        // Delays inside the step and past it, lost commands, limits that
        // clip; seeded episodes whose impacts come before and after tau.
        let s = study(&[
            // tau between two ticks (1.0 s at 437.5 Hz).
            "--rates",
            "437.5",
            "--delays",
            "0,2ms,5ms",
            "--loss",
            "0.1",
            "--saturation",
            "inf,inf,4",
            "--episodes",
            "3",
        ]);
        let bundle = &s.worlds[0].bundle;
        let tau = bundle.events()[0].tau;
        for group in s.plan.cells.chunks(2) {
            let (rs, classic) = (&group[0], &group[1]);
            assert_eq!(
                (rs.controller, classic.controller),
                (ControllerKind::Rs, ControllerKind::Classic)
            );
            for e in 1..=3 {
                let conditions = s.conditions(rs);
                let (a, b, shared) = pair(&s, &conditions, rs.rate, e, Digests::default());
                let alone = [rs, classic].map(|c| s.episode(c, e));
                for ((run, out), cell) in [a, b].iter().zip(&alone).zip([rs, classic]) {
                    let what = format!("{:?} {} episode {e}", cell.controller, cell.inject);
                    assert_eq!(run.record.digests, out.digests(), "{what}");
                    // Debug prints every f64 exactly (shortest round trip) and NaN as NaN.
                    assert_eq!(
                        format!(
                            "{:?}",
                            run.record
                                .tally
                                .finish(run.stopped.clone().flatten().as_ref())
                        ),
                        format!("{:?}", EpisodeMetrics::of(out)),
                        "{what}"
                    );
                }
                // The prefix is shared up to a few ticks before the first
                // impact or tau: it is not vacuous.
                let first = EpisodeMetrics::of(&alone[0]).first_impact.min(tau);
                let until = ((first - bundle.tick_time(0)) / bundle.period()) as u64;
                assert!(
                    shared + TAU_MARGIN_TICKS + 2 >= until && shared <= until,
                    "{} episode {e}: shared {shared} ticks, the first impact or tau at tick {until}",
                    rs.inject
                );
            }
        }
        assert_eq!(
            format!("{:?}", metrics_of_group(&s, &s.plan.cells[2..4], 2)),
            format!(
                "{:?}",
                [&s.plan.cells[2], &s.plan.cells[3]].map(|c| EpisodeMetrics::of(&s.episode(c, 2)))
            )
        );
    }

    #[test]
    fn a_study_cell_from_a_recorded_trace_of_one_period_is_the_one_period_cell_bit_for_bit() {
        use refspread_plant::timing::{Status, TIMING_HEADER, TickTiming, timing_row};
        // 50 ticks of exactly 1 ms (one period at 1 kHz): the trace wraps
        // over the 3000-tick horizon.
        let dir =
            std::env::temp_dir().join(format!("refspread-trace-study-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut text = format!("{TIMING_HEADER}\n");
        for k in 0..50 {
            let r = TickTiming {
                delay: 1e-3,
                status: Status::Applied,
                ..TickTiming::EMPTY
            };
            text += &timing_row(1, k, &r);
            text.push('\n');
        }
        std::fs::write(dir.join("timing.csv"), text).unwrap();
        let common = ["--rates", "1000", "--episodes", "2"];
        let trace = format!("trace:{}", dir.display());
        let traced = study(&[&common[..], &["--delays", "0", "--jitter", &trace]].concat());
        let fixed = study(&[&common[..], &["--delays", "1ms"]].concat());
        assert_eq!(traced.plan.cells.len(), 2);
        for (a, b) in traced.plan.cells.iter().zip(&fixed.plan.cells) {
            for e in 1..=2 {
                let (x, y) = (traced.episode(a, e), fixed.episode(b, e));
                assert!(x.error.is_none(), "{:?}", x.error);
                assert_eq!(x.digests(), y.digests(), "{:?} episode {e}", a.controller);
            }
        }
        assert_eq!(
            format!("{:?}", metrics_of_group(&traced, &traced.plan.cells, 1)),
            format!("{:?}", metrics_of_group(&fixed, &fixed.plan.cells, 1))
        );
        // And it is not the undelayed cell.
        let zero = study(&[&common[..], &["--delays", "0"]].concat());
        assert_ne!(
            traced.episode(&traced.plan.cells[0], 1).digests(),
            zero.episode(&zero.plan.cells[0], 1).digests()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
