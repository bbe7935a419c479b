//! Criterion benchmark of the gain design and the certificate (issue 16):
//! targets 1 s for the plank-block, 5 s for the tripod (designed for the
//! scenarios' 1 kHz control rate, the default of `design-gains`). BENCHMARKS.md has
//! the results; `cargo bench -p refspread-bench --bench design`.

use criterion::{Criterion, criterion_group, criterion_main};
use refspread::design::{Weights, certify_setup, design_table};
use refspread::scenario::{Scenario, SystemScenario};
use refspread::study::{PlankBlockSetup, TripodSetup};
use std::hint::black_box;

fn all(c: &mut Criterion) {
    let mut g = c.benchmark_group("design");
    g.sample_size(10);
    let pb = PlankBlockSetup::new(&Scenario::builtin("thesis").unwrap()).unwrap();
    let w = Weights::defaults(&pb.reference);
    for (name, rate) in [
        ("plank-block design + certify, 1 kHz", Some(1000.0)),
        ("plank-block design + certify, continuous", None),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                let t = design_table(&pb, "thesis", &w, rate).unwrap();
                black_box(certify_setup(&pb, Some(&t)).certified)
            })
        });
    }
    g.bench_function("plank-block certify hand gains", |b| {
        b.iter(|| black_box(certify_setup(&pb, None).certified))
    });
    let SystemScenario::Tripod(tripod) = SystemScenario::load("tripod").unwrap() else {
        unreachable!("the built-in tripod scenario")
    };
    let tr = TripodSetup::new(&tripod).unwrap();
    let wt = Weights::defaults(&tr.reference);
    match design_table(&tr, "tripod", &wt, Some(1000.0)) {
        Ok(_) => {
            g.bench_function("tripod design + certify, 1 kHz", |b| {
                b.iter(|| {
                    let t = design_table(&tr, "tripod", &wt, Some(1000.0)).unwrap();
                    black_box(certify_setup(&tr, Some(&t)).certified)
                })
            });
        }
        Err(e) => eprintln!("tripod design + certify: not benchmarked, the design refuses: {e}"),
    }
    g.finish();
}

criterion_group!(benches, all);
criterion_main!(benches);
