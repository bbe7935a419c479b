//! The in-process runner: the plant, controller and analyzer components
//! connected by direct calls, or by crossbeam channels with one thread per
//! component. One code path computes; only the transport differs, and both
//! transports give bit-identical plant traces.

use crossbeam_channel::bounded;
use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::scenario::UnspecifiedStrategy;
use refspread::sim::SimOptions;
use refspread::study::PlankBlockSetup;
use refspread::wire::{Command, StateSample, monotonic_ns};
use refspread_analyzer::{PlankBlockAnalyzer, Summary, TraceRow};
use refspread_controller::PlankBlockController;
use refspread_plant::{PlankBlockPlant, PlantError};

/// What one episode produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The plant trace: one sample per tick, the record of truth.
    pub samples: Vec<StateSample<8, 3>>,
    /// The analyzer's per-tick trace.
    pub trace: Vec<TraceRow>,
    /// The analyzer's summary.
    pub summary: Summary,
    /// Why the plant stopped early, if it did.
    pub error: Option<PlantError>,
}

impl Outcome {
    /// Digests of every plant sample, without timestamps.
    pub fn digests(&self) -> Vec<u64> {
        self.samples.iter().map(|s| s.science_digest()).collect()
    }
}

/// Everything an in-process episode needs.
pub struct InProcess<'a> {
    /// The prepared scenario.
    pub setup: &'a PlankBlockSetup,
    /// The Bundle all components read.
    pub bundle: &'a LoadedBundle<8, 3>,
    /// Plant integration settings.
    pub sim: SimOptions,
    /// (3.18) or (3.19).
    pub strategy: UnspecifiedStrategy,
}

impl InProcess<'_> {
    fn parts(
        &self,
        x0: SVector<f64, 8>,
    ) -> (
        PlankBlockPlant<'_>,
        PlankBlockController<'_>,
        PlankBlockAnalyzer<'_>,
    ) {
        (
            PlankBlockPlant::new(self.setup.model.clone(), self.sim, self.bundle, x0),
            PlankBlockController::new(self.bundle, self.strategy),
            PlankBlockAnalyzer::new(self.bundle, None, self.strategy),
        )
    }

    /// All three components called in turn on one thread.
    pub fn run_direct(&self, x0: SVector<f64, 8>) -> Outcome {
        let (mut plant, mut controller, mut analyzer) = self.parts(x0);
        let mut samples = Vec::with_capacity(self.bundle.ticks() as usize + 1);
        let mut sample = plant.initial_sample();
        let mut error = None;
        loop {
            samples.push(sample);
            analyzer.on_sample(&sample, 0);
            if plant.finished() {
                break;
            }
            let cmd = controller.on_sample(&sample, 0).ok();
            if let Some(c) = &cmd {
                analyzer.on_command(c, 0);
            }
            match plant.step(cmd.as_ref(), 0, 0) {
                Ok(s) => sample = s,
                Err(e) => {
                    error = Some(e);
                    break;
                }
            }
        }
        Outcome {
            samples,
            trace: analyzer.trace().to_vec(),
            summary: analyzer.summary(),
            error,
        }
    }

    /// One thread per component, connected by crossbeam channels, stamped
    /// with `CLOCK_MONOTONIC` like the multi-process pipeline.
    pub fn run_threaded(&self, x0: SVector<f64, 8>) -> Outcome {
        let (mut plant, mut controller, mut analyzer) = self.parts(x0);
        let (to_ctl, ctl_in) = bounded::<StateSample<8, 3>>(1);
        let (to_plant, plant_in) = bounded::<Option<Command<8, 3>>>(1);
        let n = self.bundle.ticks() as usize + 2;
        let (to_an_s, an_s) = bounded::<StateSample<8, 3>>(n);
        let (to_an_c, an_c) = bounded::<Command<8, 3>>(n);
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
                let mut pending: Option<Command<8, 3>> = None;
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
    use std::sync::OnceLock;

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

    fn runner(w: &(PlankBlockSetup, LoadedBundle<8, 3>)) -> InProcess<'_> {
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
