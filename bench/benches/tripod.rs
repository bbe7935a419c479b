//! Criterion benchmarks of the tripod (issue 14): one plant tick without
//! an impact and one closed-loop episode, in-process. `cargo bench -p
//! refspread-bench --bench tripod`; BENCHMARKS.md has the results.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use refspread::bundle::LoadedBundle;
use refspread::scenario::{TripodCase, TripodScenario, UnspecifiedStrategy};
use refspread::sim::{EventSimulator, SimOptions};
use refspread::study::{TripodSetup, run_episode};
use refspread::wire::StateSample;
use refspread_controller::AnyController;
use refspread_plant::Plant;
use std::hint::black_box;

type TripodPlant<'b> = Plant<'b, refspread::model::Tripod, 7, 14, 3, 6>;

struct World {
    setup: TripodSetup,
    bundle: LoadedBundle<14, 6>,
}

/// tcase1 at eps = 0.1, closed loop (the scenario's 1 kHz, contact gains 100).
const EPS: f64 = 0.1;

fn world() -> World {
    let sc = TripodScenario::builtin().with_case(TripodCase::TCase1);
    let setup = TripodSetup::new(&sc).unwrap();
    let bundle = LoadedBundle::from_bundle(&setup.bundle()).unwrap();
    World { setup, bundle }
}

fn controller(w: &World) -> AnyController<'_, 14, 6> {
    AnyController::new(
        Default::default(),
        &w.bundle,
        UnspecifiedStrategy::Feedforward,
    )
}

/// The closed-loop episode advanced to `tick`.
fn plant_at(
    w: &World,
    tick: u64,
) -> (
    TripodPlant<'_>,
    AnyController<'_, 14, 6>,
    StateSample<14, 6>,
) {
    let x0 = w.setup.initial_state(EPS, &TripodCase::TCase1.direction());
    let mut plant = TripodPlant::new(w.setup.model.clone(), SimOptions::default(), &w.bundle, x0);
    let mut ctl = controller(w);
    let mut s = plant.initial_sample();
    while s.tick < tick {
        let cmd = ctl.on_sample(&s, 0).unwrap();
        s = plant.step(Some(&cmd), 0, 0).unwrap();
    }
    (plant, ctl, s)
}

fn tick(c: &mut Criterion, w: &World) {
    // t = 0.5 s: free flight, no impact inside the tick.
    let (plant, mut ctl, s) = plant_at(w, 500);
    let cmd = ctl.on_sample(&s, 0).unwrap();
    let probe = plant.clone().step(Some(&cmd), 0, 0).unwrap();
    assert_eq!(probe.n_events, 0, "no impact at 0.5 s");
    c.bench_function("tripod plant tick without impact", |b| {
        b.iter_batched(
            || plant.clone(),
            |mut p| black_box(p.step(Some(&cmd), 0, 0).unwrap()),
            BatchSize::SmallInput,
        )
    });
    // t = 2 s: all three feet closed.
    let (plant, mut ctl, s) = plant_at(w, 2000);
    let cmd = ctl.on_sample(&s, 0).unwrap();
    c.bench_function("tripod plant tick in contact (mode 111)", |b| {
        b.iter_batched(
            || plant.clone(),
            |mut p| black_box(p.step(Some(&cmd), 0, 0).unwrap()),
            BatchSize::SmallInput,
        )
    });
}

fn episodes(c: &mut Criterion, w: &World) {
    let mut g = c.benchmark_group("tripod episode");
    g.sample_size(10);
    let x0 = w.setup.initial_state(EPS, &TripodCase::TCase1.direction());
    g.bench_function(
        "closed loop 3 s, sampled at 1 kHz (plant + controller, direct calls)",
        |b| {
            b.iter(|| {
                let mut plant =
                    TripodPlant::new(w.setup.model.clone(), SimOptions::default(), &w.bundle, x0);
                let mut ctl = controller(w);
                let mut s = plant.initial_sample();
                while !plant.finished() {
                    let cmd = ctl.on_sample(&s, 0).unwrap();
                    s = plant.step(Some(&cmd), 0, 0).unwrap();
                }
                black_box(s)
            })
        },
    );
    g.bench_function("closed loop 3 s, continuous (tol 1e-10)", |b| {
        b.iter(|| {
            let mut sim = EventSimulator::new(w.setup.model.clone(), SimOptions::default());
            let mut law = w.setup.law(true);
            black_box(run_episode(
                &mut sim,
                &w.setup.reference,
                &mut law,
                &x0,
                &[0.8, 1.2, 1.8, 3.0],
            ))
        })
    });
    g.finish();
}

fn all(c: &mut Criterion) {
    let w = world();
    tick(c, &w);
    episodes(c, &w);
}

criterion_group!(benches, all);
criterion_main!(benches);
