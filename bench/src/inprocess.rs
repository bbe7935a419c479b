//! The in-process runner: the plant, controller and analyzer components
//! connected by direct calls, or by crossbeam channels with one thread per
//! component. One code path computes; only the transport differs, and both
//! transports give bit-identical plant traces.
//!
//! [`drive_episode`] is that code path for direct calls, generic in the
//! system: the controller answers sample k, the episode's [`Schedule`]
//! decides when (or whether) command k reaches the plant, and the plant
//! integrates tick k with what its actuator bus holds. Under the default
//! [`Conditions`] (RS, no delay, no loss, no limits) it makes exactly the
//! calls the plant's `step` makes: today's results, bit for bit.

use crossbeam_channel::bounded;
use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::model::MechanicalSystem;
use refspread::scenario::UnspecifiedStrategy;
use refspread::sim::SimOptions;
use refspread::system::{Setup, System};
use refspread::wire::{Command, StateSample, flags, monotonic_ns};
use refspread_analyzer::{Analyzer, Summary, TraceRow};
use refspread_controller::{AnyController, Controller};
use refspread_plant::timing::{EpisodeSchedule, Fate, Schedule, TickTiming};
use refspread_plant::{Actuation, Plant, PlantError};
use std::ops::ControlFlow;

/// What an episode runs under: the controller and the actuators
/// ([`Actuation`]), and when commands reach the plant ([`Schedule`]). The
/// default is today's pipeline: RS, every command acting from its tick,
/// unlimited actuators.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Conditions<const NU: usize> {
    /// Controller and actuator limits.
    pub actuation: Actuation<NU>,
    /// Command latency and loss.
    pub schedule: Schedule,
}

/// When the commands of an episode reach the plant.
#[derive(Clone)]
pub enum Feed<'a> {
    /// Drawn command by command from a schedule.
    Schedule(EpisodeSchedule<'a>),
    /// What a recorded run experienced (`timing.csv`, one row per tick):
    /// where each command came due, which ticks ran on the feedforward
    /// alone, the pacing flags; `lockstep`: its plant knew each next
    /// command's fate ahead ([`Plant::forecast`]), as a lockstep plant does.
    Recorded {
        /// The rows of the episode.
        rows: &'a [TickTiming],
        /// The run was lockstep.
        lockstep: bool,
    },
}

impl Feed<'_> {
    /// Put command `c` on the plant's bus as this feed says.
    fn deliver<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        &mut self,
        plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
        c: &Command<NX, NU>,
    ) where
        S: MechanicalSystem<NQ, NC, NU>,
    {
        let own = "the controller answers the plant's own sample";
        match self {
            Feed::Schedule(s) => {
                if let Fate::Delivered(d) = s.fate(c.tick) {
                    plant.deliver(c, d).expect(own);
                }
            }
            Feed::Recorded { rows: r, .. } => {
                if let Some(t) = r.get(c.tick as usize)
                    && let Some(due) = t.due
                {
                    plant.deliver_due(c, due, t.delay).expect(own);
                }
            }
        }
    }

    /// Tell the plant when the next command will come due, if the feed
    /// knows it ahead ([`Plant::forecast`]): a drawn schedule, or a lockstep
    /// run's record (a realtime plant did not know).
    fn forecast<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        &mut self,
        plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
    ) where
        S: MechanicalSystem<NQ, NC, NU>,
    {
        let next = plant.tick() + 1;
        match self {
            Feed::Schedule(s) => plant.forecast(next, s.peek(next).delay()),
            // The next command's recorded due; none: it was lost (or never
            // came, which its plant could not know ahead: the one case a
            // lockstep run does not replay bit for bit).
            Feed::Recorded {
                rows,
                lockstep: true,
            } => plant.forecast_due(next, rows.get(next as usize).and_then(|t| t.due)),
            Feed::Recorded { .. } => {}
        }
    }

    /// Whether tick `k` ran on the feedforward alone, and its pacing flags.
    fn tick(&self, k: u64) -> (bool, u32) {
        match self {
            Feed::Schedule(_) => (false, 0),
            Feed::Recorded { rows: r, .. } => r.get(k as usize).map_or((false, 0), |t| {
                let late = if t.late { flags::LATE } else { 0 };
                let missed = if t.missed { flags::MISSED } else { 0 };
                (t.fallback, late | missed)
            }),
        }
    }
}

/// One episode by direct calls: sample k goes to `observe` with the
/// command that answers it (none for the last sample, or when the
/// controller refused the sample: that tick runs on the feedforward alone),
/// the command reaches the plant as `feed` says, and the plant integrates
/// tick k. `observe` may stop the episode. Returns why the plant stopped
/// early, if it did.
pub fn drive_episode<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
    controller: &mut AnyController<'_, NX, NU>,
    feed: &mut Feed<'_>,
    mut observe: impl FnMut(&StateSample<NX, NU>, Option<&Command<NX, NU>>) -> ControlFlow<()>,
) -> Option<PlantError>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let mut sample = plant.initial_sample();
    loop {
        if let ControlFlow::Break(stopped) =
            drive_tick(plant, controller, feed, &mut sample, &mut observe)
        {
            return stopped;
        }
    }
}

/// One tick of [`drive_episode`]: `sample` (the plant's last) goes to
/// `observe` with the command that answers it, and the plant integrates the
/// tick; `sample` becomes the new one. Breaks at the end of the episode
/// (after observing the last sample), when `observe` stops it, or with why
/// the plant stopped early.
pub fn drive_tick<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
    controller: &mut AnyController<'_, NX, NU>,
    feed: &mut Feed<'_>,
    sample: &mut StateSample<NX, NU>,
    observe: &mut impl FnMut(&StateSample<NX, NU>, Option<&Command<NX, NU>>) -> ControlFlow<()>,
) -> ControlFlow<Option<PlantError>>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    if plant.finished() {
        let _ = observe(sample, None);
        return ControlFlow::Break(None);
    }
    let cmd = controller.on_sample(sample, 0).ok();
    if observe(sample, cmd.as_ref()).is_break() {
        return ControlFlow::Break(None);
    }
    let (fallback, extra) = feed.tick(plant.tick());
    let next = match &cmd {
        Some(c) if !fallback => {
            feed.deliver(plant, c);
            feed.forecast(plant);
            plant.step_on_bus(0, extra)
        }
        _ => plant.step_fallback(0, extra),
    };
    match next {
        Ok(s) => {
            *sample = s;
            ControlFlow::Continue(())
        }
        Err(e) => ControlFlow::Break(Some(e)),
    }
}

/// What one episode produced.
#[derive(Debug, Clone)]
pub struct Outcome<const NX: usize, const NU: usize> {
    /// The plant trace: one sample per tick, the record of truth.
    pub samples: Vec<StateSample<NX, NU>>,
    /// The analyzer's per-tick trace.
    pub trace: Vec<TraceRow>,
    /// The analyzer's summary.
    pub summary: Summary,
    /// Why the plant stopped early, if it did.
    pub error: Option<PlantError>,
}

impl<const NX: usize, const NU: usize> Outcome<NX, NU> {
    /// Digests of every plant sample, without timestamps.
    pub fn digests(&self) -> Vec<u64> {
        self.samples.iter().map(|s| s.science_digest()).collect()
    }
}

/// Everything an in-process episode of system `Y` needs.
pub struct InProcess<'a, Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
where
    Y: System<NQ, NX, NC, NU>,
{
    /// The prepared scenario.
    pub setup: &'a Setup<Y, NQ, NX, NC, NU>,
    /// The Bundle all components read.
    pub bundle: &'a LoadedBundle<NX, NU>,
    /// Plant integration settings.
    pub sim: SimOptions,
    /// (3.18) or (3.19).
    pub strategy: UnspecifiedStrategy,
}

/// The plant of an in-process episode of system `Y`.
type PlantOf<'b, Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> =
    Plant<'b, <Y as System<NQ, NX, NC, NU>>::Mechanics, NQ, NX, NC, NU>;

impl<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    InProcess<'_, Y, NQ, NX, NC, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    fn parts(
        &self,
        x0: SVector<f64, NX>,
    ) -> (
        PlantOf<'_, Y, NQ, NX, NC, NU>,
        Controller<'_, NX, NU>,
        Analyzer<'_, NX, NU>,
    ) {
        (
            Plant::new(self.setup.model.clone(), self.sim, self.bundle, x0),
            Controller::new(self.bundle, self.strategy),
            Analyzer::new(self.bundle, None, self.strategy),
        )
    }

    /// All three components called in turn on one thread.
    pub fn run_direct(&self, x0: SVector<f64, NX>) -> Outcome<NX, NU> {
        self.run_direct_under(x0, &Conditions::default(), 1)
    }

    /// [`InProcess::run_direct`] under `conditions`, drawing the schedule
    /// of `episode` (1-based).
    pub fn run_direct_under(
        &self,
        x0: SVector<f64, NX>,
        conditions: &Conditions<NU>,
        episode: u32,
    ) -> Outcome<NX, NU> {
        let mut plant = Plant::with(
            self.setup.model.clone(),
            self.sim,
            self.bundle,
            x0,
            conditions.actuation,
        );
        let mut controller =
            AnyController::new(conditions.actuation.controller, self.bundle, self.strategy);
        let mut analyzer = Analyzer::new(self.bundle, None, self.strategy);
        let mut samples = Vec::with_capacity(self.bundle.ticks() as usize + 1);
        let mut feed = Feed::Schedule(conditions.schedule.episode(episode));
        let error = drive_episode(&mut plant, &mut controller, &mut feed, |s, c| {
            samples.push(*s);
            analyzer.on_sample(s, 0);
            if let Some(c) = c {
                analyzer.on_command(c, 0);
            }
            ControlFlow::Continue(())
        });
        Outcome {
            samples,
            trace: analyzer.trace().to_vec(),
            summary: analyzer.summary(),
            error,
        }
    }

    /// One thread per component, connected by crossbeam channels, stamped
    /// with `CLOCK_MONOTONIC` like the multi-process pipeline.
    pub fn run_threaded(&self, x0: SVector<f64, NX>) -> Outcome<NX, NU> {
        let (mut plant, mut controller, mut analyzer) = self.parts(x0);
        let (to_ctl, ctl_in) = bounded::<StateSample<NX, NU>>(1);
        let (to_plant, plant_in) = bounded::<Option<Command<NX, NU>>>(1);
        let n = self.bundle.ticks() as usize + 2;
        let (to_an_s, an_s) = bounded::<StateSample<NX, NU>>(n);
        let (to_an_c, an_c) = bounded::<Command<NX, NU>>(n);
        std::thread::scope(|scope| {
            let plant_thread = scope.spawn(move || {
                let mut samples = Vec::with_capacity(n);
                let mut sample = plant.initial_sample();
                let mut error = None;
                let mut received = 0;
                loop {
                    sample.sent_ns = monotonic_ns();
                    samples.push(sample);
                    let _ = to_an_s.send(sample);
                    if plant.finished() || to_ctl.send(sample).is_err() {
                        break;
                    }
                    let Ok(cmd) = plant_in.recv() else { break };
                    if cmd.is_some() {
                        received = monotonic_ns();
                    }
                    match plant.step(cmd.as_ref(), received, 0) {
                        Ok(s) => sample = s,
                        Err(e) => {
                            error = Some(e);
                            break;
                        }
                    }
                }
                (samples, error)
            });
            scope.spawn(move || {
                for s in ctl_in.iter() {
                    let received = monotonic_ns();
                    // A refused sample gets no command: the plant runs the tick on fallback.
                    let cmd = controller.on_sample(&s, received).ok().map(|mut c| {
                        c.sent_ns = monotonic_ns();
                        let _ = to_an_c.send(c);
                        c
                    });
                    if to_plant.send(cmd).is_err() {
                        break;
                    }
                }
            });
            let analyzer_thread = scope.spawn(move || {
                // Merge the two streams in the direct runner's order: before
                // sample k, the commands of ticks below k. (Taking whichever
                // channel is ready let a lagging analyzer see the streams
                // more than the latency ring's 64 ticks apart, and lose
                // round trips.) Command k is sent to the analyzer before the
                // plant can integrate tick k, so it is queued by then.
                let mut pending: Option<Command<NX, NU>> = None;
                for s in an_s.iter() {
                    loop {
                        let c = match pending.take() {
                            Some(c) => c,
                            None => match an_c.try_recv() {
                                Ok(c) => c,
                                Err(_) => break,
                            },
                        };
                        if c.tick >= s.tick {
                            pending = Some(c);
                            break;
                        }
                        analyzer.on_command(&c, monotonic_ns());
                    }
                    analyzer.on_sample(&s, monotonic_ns());
                }
                for c in pending.into_iter().chain(an_c.iter()) {
                    analyzer.on_command(&c, monotonic_ns());
                }
                (analyzer.trace().to_vec(), analyzer.summary())
            });
            let (samples, error) = plant_thread.join().expect("plant thread");
            let (trace, summary) = analyzer_thread.join().expect("analyzer thread");
            Outcome {
                samples,
                trace,
                summary,
                error,
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use refspread::scenario::{Case, Scenario};
    use refspread::sim::Tolerances;
    use refspread::system::{PlankBlockSetup, PlankBlockSystem};
    use std::sync::OnceLock;

    type Runner<'a> = InProcess<'a, PlankBlockSystem, 4, 8, 2, 3>;

    fn world(contact: f64) -> &'static (PlankBlockSetup, LoadedBundle<8, 3>) {
        static A: OnceLock<(PlankBlockSetup, LoadedBundle<8, 3>)> = OnceLock::new();
        static B: OnceLock<(PlankBlockSetup, LoadedBundle<8, 3>)> = OnceLock::new();
        let cell = if contact == 40.0 { &A } else { &B };
        cell.get_or_init(|| {
            let mut sc = Scenario::builtin("thesis").unwrap();
            sc.control.contact.kp = contact;
            sc.control.contact.kd = contact;
            let setup = PlankBlockSetup::new(&sc).unwrap();
            let bundle = LoadedBundle::from_bundle(&setup.bundle()).unwrap();
            (setup, bundle)
        })
    }

    fn runner(w: &(PlankBlockSetup, LoadedBundle<8, 3>)) -> Runner<'_> {
        InProcess {
            setup: &w.0,
            bundle: &w.1,
            sim: SimOptions::default(),
            strategy: UnspecifiedStrategy::Feedforward,
        }
    }

    #[test]
    fn direct_calls_and_threads_give_bit_identical_plant_traces() {
        for (case, gain) in [(Case::Case3, 40.0), (Case::Case2, 400.0)] {
            let w = world(gain);
            let r = runner(w);
            let x0 = w.0.initial_state(1.0, &case.direction());
            let a = r.run_direct(x0);
            let b = r.run_threaded(x0);
            assert!(a.error.is_none(), "{:?}", a.error);
            assert_eq!(a.samples.len(), 3001);
            assert_eq!(a.digests(), b.digests(), "{case}");
            assert_eq!(a.trace.len(), b.trace.len());
            assert!(
                a.trace
                    .iter()
                    .zip(&b.trace)
                    .all(|(p, q)| p.e_r.to_bits() == q.e_r.to_bits()
                        && p.eps_z.to_bits() == q.eps_z.to_bits())
            );
            assert!(
                b.summary.latency_us["round_trip"].count > 2900,
                "threads are stamped"
            );
        }
    }

    /// Everything a sample says about the plant, bit for bit, except which
    /// command it names (a shifted schedule names another tick).
    fn same_trajectory(a: &StateSample<8, 3>, b: &StateSample<8, 3>) -> bool {
        let unnamed = |s: &StateSample<8, 3>| StateSample {
            command_tick: 0,
            ..*s
        };
        unnamed(a).science_digest() == unnamed(b).science_digest()
    }

    /// The legacy loop: the plant's `step` with each tick's own command.
    fn stepped(r: &Runner<'_>, x0: SVector<f64, 8>) -> Vec<StateSample<8, 3>> {
        let (mut plant, mut controller, _) = r.parts(x0);
        let mut out = vec![plant.initial_sample()];
        while !plant.finished() {
            let cmd = controller.on_sample(out.last().unwrap(), 0).ok();
            out.push(plant.step(cmd.as_ref(), 0, 0).unwrap());
        }
        out
    }

    #[test]
    fn zero_delay_no_loss_and_no_saturation_reproduce_todays_sampled_results_bit_for_bit() {
        use refspread_plant::timing::{Delay, DelaySource};
        for (case, gain) in [(Case::Case3, 40.0), (Case::Case2, 400.0)] {
            let w = world(gain);
            let r = runner(w);
            let x0 = w.0.initial_state(1.0, &case.direction());
            let legacy: Vec<u64> = stepped(&r, x0).iter().map(|s| s.science_digest()).collect();
            assert_eq!(r.run_direct(x0).digests(), legacy, "{case}: defaults");
            // Written out: a zero delay, no loss, limits at infinity, another seed.
            let zero = Conditions {
                actuation: Actuation {
                    limit: Some(SVector::from_element(f64::INFINITY)),
                    ..Actuation::default()
                },
                schedule: Schedule {
                    delay: DelaySource::Dist(Delay::parse("0", "--inject").unwrap()),
                    loss: 0.0,
                    seed: 12345,
                },
            };
            assert_eq!(
                r.run_direct_under(x0, &zero, 3).digests(),
                legacy,
                "{case}: zeros"
            );
        }
    }

    #[test]
    fn a_delay_of_exactly_one_period_is_tick_k_command_applied_over_step_k_plus_1() {
        use refspread_plant::timing::{Delay, DelaySource};
        let w = world(40.0);
        let r = runner(w);
        let x0 = w.0.initial_state(1.0, &Case::Case3.direction());
        let conditions = Conditions {
            schedule: Schedule {
                delay: DelaySource::Dist(Delay::Fixed(w.1.period())),
                ..Schedule::default()
            },
            ..Conditions::default()
        };
        let delayed = r.run_direct_under(x0, &conditions, 1);
        assert!(delayed.error.is_none(), "{:?}", delayed.error);
        // By hand: tick 0 on the feedforward alone, tick k on the command
        // computed from sample k - 1.
        let (mut plant, mut controller, _) = r.parts(x0);
        let mut shifted = vec![plant.initial_sample()];
        let mut previous: Option<Command<8, 3>> = None;
        while !plant.finished() {
            let cmd = controller.on_sample(shifted.last().unwrap(), 0).ok();
            let late = previous.map(|c| Command {
                tick: plant.tick(),
                ..c
            });
            shifted.push(plant.step(late.as_ref(), 0, 0).unwrap());
            previous = cmd;
        }
        assert_eq!(delayed.samples.len(), shifted.len());
        let differ = delayed
            .samples
            .iter()
            .zip(&shifted)
            .position(|(a, b)| !same_trajectory(a, b));
        assert_eq!(differ, None, "first differing tick");
        // And it is another trajectory than the undelayed one.
        assert!(!same_trajectory(
            delayed.samples.last().unwrap(),
            r.run_direct(x0).samples.last().unwrap()
        ));
    }

    #[test]
    fn the_tick_by_tick_local_model_predicts_the_sampled_plant_to_first_order() {
        let w = world(40.0);
        let mut r = runner(w);
        r.sim.tol = Tolerances {
            rtol: 1e-12,
            atol: 1e-12,
        };
        r.sim.simultaneity = 1e-12;
        for case in [Case::Case2, Case::Case3] {
            let eps = [1e-2, 1e-3, 1e-4];
            let errs: Vec<Vec<f64>> = eps
                .iter()
                .map(|&e| {
                    let out = r.run_direct(w.0.initial_state(e, &case.direction()));
                    assert!(out.error.is_none(), "{:?}", out.error);
                    [1200usize, 1800, 3000]
                        .iter()
                        .map(|&k| out.trace[k].prediction_error / e)
                        .collect()
                })
                .collect();
            eprintln!("{case}: {errs:?}");
            for j in 0..3 {
                let e: Vec<f64> = errs.iter().map(|v| v[j]).collect();
                assert!(
                    e[2] / e[1] <= 0.12 && e[1] / e[0] <= 0.25,
                    "{case} sample {j}: {e:?}"
                );
            }
        }
    }
}
