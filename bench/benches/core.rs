//! Criterion benchmarks of the per-tick and per-episode work (issue 6).
//! `cargo bench -p refspread-bench` runs them; BENCHMARKS.md has the results.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nalgebra::{SVector, Vector3};
use refspread::bundle::LoadedBundle;
use refspread::control::RsLaw;
use refspread::hybrid::Mode;
use refspread::model::PlankBlock;
use refspread::scenario::{Case, Scenario, UnspecifiedStrategy};
use refspread::sim::{Dopri5, EventSimulator, SimOptions};
use refspread::study::{PlankBlockSetup, run_episode};
use refspread::system::TripodSetup;
use refspread_analyzer::Analyzer;
use refspread_bench::inprocess::InProcess;
use refspread_controller::Controller;
use refspread_plant::Plant;
use std::hint::black_box;

struct World {
    setup: PlankBlockSetup,
    bundle: LoadedBundle<8, 3>,
}

fn world() -> World {
    let setup = PlankBlockSetup::new(&Scenario::builtin("thesis").unwrap()).unwrap();
    let bundle = LoadedBundle::from_bundle(&setup.bundle()).unwrap();
    World { setup, bundle }
}

fn model(c: &mut Criterion, w: &World) {
    let x = w.setup.reference.nominal_state(0.5);
    let u = w.setup.reference.nominal_input(0.5);
    let m = &w.setup.model;
    c.bench_function("vector_field mode 11", |b| {
        b.iter(|| black_box(m.vector_field(Mode(3), black_box(&x), &u)))
    });
    c.bench_function("linearize (f, A, B) mode 11", |b| {
        b.iter(|| black_box(m.linearize(Mode(3), black_box(&x), &u)))
    });
    let mut f = |_t: f64, x: &SVector<f64, 8>| {
        m.vector_field(Mode::FREE, x, &Vector3::new(0.0, 19.62, 0.0))
    };
    c.bench_function("dopri5 step (1 ms, mode 00)", |b| {
        b.iter_batched(
            || Dopri5::<8>::new(Default::default()),
            |mut s| black_box(s.step(&mut f, 0.0, &x, 1e-3).unwrap()),
            BatchSize::SmallInput,
        )
    });
}

/// A closed-loop case3 episode advanced to `tick` (case3's impacts are at about 1.051 s and 1.119 s).
fn plant_at(
    w: &World,
    tick: u64,
) -> (
    Plant<'_, PlankBlock, 4, 8, 2, 3>,
    Controller<'_, 8, 3>,
    refspread::wire::StateSample<8, 3>,
) {
    let x0 = w.setup.initial_state(1.0, &Case::Case3.direction());
    let mut plant = Plant::new(w.setup.model.clone(), SimOptions::default(), &w.bundle, x0);
    let mut controller = Controller::new(&w.bundle, UnspecifiedStrategy::Feedforward);
    let mut s = plant.initial_sample();
    while s.tick < tick {
        let cmd = controller.on_sample(&s, 0).unwrap();
        s = plant.step(Some(&cmd), 0, 0).unwrap();
    }
    (plant, controller, s)
}

/// The first tick of the closed-loop case3 episode whose integration has an impact inside.
fn first_impact_tick(w: &World) -> u64 {
    let (mut plant, mut controller, mut s) = plant_at(w, 0);
    loop {
        let cmd = controller.on_sample(&s, 0).unwrap();
        let next = plant.step(Some(&cmd), 0, 0).unwrap();
        if next.n_events > 0 {
            return s.tick;
        }
        s = next;
    }
}

fn components(c: &mut Criterion, w: &World) {
    let impact = first_impact_tick(w);
    for (name, tick) in [
        ("plant tick without impact", 500),
        ("plant tick with an impact", impact),
    ] {
        let (plant, mut controller, s) = plant_at(w, tick);
        let cmd = controller.on_sample(&s, 0).unwrap();
        let probe = plant.clone().step(Some(&cmd), 0, 0).unwrap();
        assert_eq!(probe.n_events > 0, tick == impact, "{name}: tick {tick}");
        c.bench_function(name, |b| {
            b.iter_batched(
                || plant.clone(),
                |mut p| black_box(p.step(Some(&cmd), 0, 0).unwrap()),
                BatchSize::SmallInput,
            )
        });
    }
    let (_, _, s) = plant_at(w, 1500);
    c.bench_function("controller tick", |b| {
        b.iter_batched(
            || Controller::new(&w.bundle, UnspecifiedStrategy::Feedforward),
            |mut ctl| black_box(ctl.on_sample(&s, 0).unwrap()),
            BatchSize::SmallInput,
        )
    });
    let mut analyzer = Analyzer::new(&w.bundle, None, UnspecifiedStrategy::Feedforward);
    let (_, mut controller, mut s) = plant_at(w, 0);
    let mut plant = Plant::new(
        w.setup.model.clone(),
        SimOptions::default(),
        &w.bundle,
        w.setup.initial_state(1.0, &Case::Case3.direction()),
    );
    let mut samples = Vec::new();
    while !plant.finished() {
        samples.push(s);
        let cmd = controller.on_sample(&s, 0).unwrap();
        s = plant.step(Some(&cmd), 0, 0).unwrap();
    }
    let mut k = 0;
    c.bench_function("analyzer tick", |b| {
        b.iter(|| {
            if k == samples.len() {
                analyzer = Analyzer::new(&w.bundle, None, UnspecifiedStrategy::Feedforward);
                k = 0;
            }
            let r = analyzer.on_sample(&samples[k], 0);
            k += 1;
            black_box(r)
        })
    });
}

fn episodes(c: &mut Criterion, w: &World) {
    let mut g = c.benchmark_group("episode");
    g.sample_size(20);
    let sc = Scenario::builtin("thesis").unwrap();
    g.bench_function(
        "bundle preparation (design + jump gains + tables + archive, 1 kHz)",
        |b| b.iter(|| black_box(PlankBlockSetup::new(&sc).unwrap().bundle().to_bytes())),
    );
    let tripod = refspread::scenario::TripodScenario::builtin();
    g.bench_function(
        "tripod bundle preparation (design + jump gains + tables + archive, 1 kHz)",
        |b| b.iter(|| black_box(TripodSetup::new(&tripod).unwrap().bundle().to_bytes())),
    );
    g.bench_function("bundle preparation: design + jump gains only", |b| {
        b.iter(|| black_box(PlankBlockSetup::new(&sc).unwrap()))
    });
    g.bench_function("bundle preparation: tables only (Bundle::build)", |b| {
        b.iter(|| black_box(w.setup.bundle()))
    });
    let x0 = w.setup.initial_state(1.0, &Case::Case3.direction());
    let runner = InProcess {
        setup: &w.setup,
        bundle: &w.bundle,
        sim: SimOptions::default(),
        strategy: UnspecifiedStrategy::Feedforward,
    };
    g.bench_function(
        "closed loop 3 s, sampled at 1 kHz (components, direct calls)",
        |b| b.iter(|| black_box(runner.run_direct(x0))),
    );
    g.bench_function("closed loop 3 s, continuous (tol 1e-10)", |b| {
        b.iter(|| {
            let mut sim = EventSimulator::new(w.setup.model.clone(), SimOptions::default());
            let mut law = RsLaw::new(
                &w.setup.reference,
                &w.setup.gains,
                UnspecifiedStrategy::Feedforward,
            );
            black_box(run_episode(
                &mut sim,
                &w.setup.reference,
                &mut law,
                &x0,
                &[0.8, 1.2, 1.8, 3.0],
            ))
        })
    });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    g.bench_function(
        "sweep of 100 perturbed episodes, continuous, 2 threads",
        |b| {
            b.iter(|| {
                use rayon::prelude::*;
                pool.install(|| {
                    (0..100)
                        .into_par_iter()
                        .map(|i| {
                            let eps = 1e-3 * (1.0 + i as f64);
                            let mut sim =
                                EventSimulator::new(w.setup.model.clone(), SimOptions::default());
                            let mut law = RsLaw::new(
                                &w.setup.reference,
                                &w.setup.gains,
                                UnspecifiedStrategy::Feedforward,
                            );
                            run_episode(
                                &mut sim,
                                &w.setup.reference,
                                &mut law,
                                &w.setup.initial_state(eps, &Case::Case3.direction()),
                                &[0.8, 1.2, 1.8, 3.0],
                            )
                            .samples
                            .len()
                        })
                        .sum::<usize>()
                })
            })
        },
    );
    g.finish();
}

/// One sampled episode through the components (no analyzer, as the timing
/// study runs them) under a timing model, against the same undelayed.
fn timed_episodes(c: &mut Criterion, w: &World) {
    use refspread::control::ControllerKind;
    use refspread_bench::inprocess::{Feed, drive_episode};
    use refspread_controller::AnyController;
    use refspread_plant::Actuation;
    use refspread_plant::timing::{Delay, DelaySource, Schedule};
    let mut g = c.benchmark_group("timed episode");
    g.sample_size(20);
    let x0 = w.setup.initial_state(1.0, &Case::Case3.direction());
    let cases = [
        ("rs, undelayed", ControllerKind::Rs, "0"),
        (
            "rs, delay 0.5 ms (inside the 1 ms step)",
            ControllerKind::Rs,
            "500us",
        ),
        (
            "rs, delay uniform 0..4 ms (several periods)",
            ControllerKind::Rs,
            "uniform:0..4ms",
        ),
        ("classic, undelayed", ControllerKind::Classic, "0"),
        ("classic, delay 0.5 ms", ControllerKind::Classic, "500us"),
    ];
    for (name, controller, delay) in cases {
        let schedule = Schedule {
            delay: DelaySource::Dist(Delay::parse(delay, "bench").unwrap()),
            ..Schedule::default()
        };
        let actuation = Actuation {
            controller,
            ..Actuation::default()
        };
        g.bench_function(format!("closed loop 3 s at 1 kHz, {name}"), |b| {
            b.iter(|| {
                let mut plant = Plant::with(
                    w.setup.model.clone(),
                    SimOptions::default(),
                    &w.bundle,
                    x0,
                    actuation,
                );
                let mut ctl =
                    AnyController::new(controller, &w.bundle, UnspecifiedStrategy::Feedforward);
                let mut ticks = 0u64;
                let mut feed = Feed::Schedule(schedule.episode(1));
                let e = drive_episode(&mut plant, &mut ctl, &mut feed, |_, _| {
                    ticks += 1;
                    std::ops::ControlFlow::Continue(())
                });
                black_box((e, ticks))
            })
        });
    }
    g.finish();
}

fn all(c: &mut Criterion) {
    let w = world();
    model(c, &w);
    components(c, &w);
    episodes(c, &w);
    timed_episodes(c, &w);
}

criterion_group!(benches, all);
criterion_main!(benches);
