//! The per-tick path of every component allocates nothing: a counting
//! global allocator (per thread, so parallel tests do not interfere) checks
//! `Plant::step`, `Controller::on_sample` and `Analyzer::on_sample` /
//! `on_command` over a whole closed-loop episode, impacts included, and
//! over a second episode after `Analyzer::next_episode`, which must start
//! over on the same trace buffer.

use refspread::bundle::LoadedBundle;
use refspread::scenario::{Case, Scenario, UnspecifiedStrategy};
use refspread::sim::SimOptions;
use refspread::study::PlankBlockSetup;
use refspread_analyzer::PlankBlockAnalyzer;
use refspread_controller::PlankBlockController;
use refspread_plant::PlankBlockPlant;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 64]);
    assert!(allocations() > before && v.len() == 64);
}

/// One closed-loop episode from `x0`: (ticks, heap allocations in the tick loop).
fn episode(
    setup: &PlankBlockSetup,
    bundle: &LoadedBundle<8, 3>,
    strategy: UnspecifiedStrategy,
    analyzer: &mut PlankBlockAnalyzer<'_>,
) -> (u64, u64) {
    let x0 = setup.initial_state(1.0, &Case::Case3.direction());
    let mut plant = PlankBlockPlant::new(setup.model.clone(), SimOptions::default(), bundle, x0);
    let mut controller = PlankBlockController::new(bundle, strategy);
    let mut sample = plant.initial_sample();
    let before = allocations();
    let mut ticks = 0;
    while !plant.finished() {
        analyzer.on_sample(&sample, 1);
        let cmd = controller.on_sample(&sample, 1).unwrap();
        analyzer.on_command(&cmd, 1);
        sample = plant.step(Some(&cmd), 1, 0).unwrap();
        ticks += 1;
    }
    (ticks, allocations() - before)
}

#[test]
fn components_allocate_nothing_per_tick() {
    for strategy in [
        UnspecifiedStrategy::Feedforward,
        UnspecifiedStrategy::HoldFeedback,
    ] {
        let mut scenario = Scenario::builtin("thesis").unwrap();
        scenario.control.unspecified = strategy;
        let setup = PlankBlockSetup::new(&scenario).unwrap();
        let bundle = LoadedBundle::<8, 3>::from_bundle(&setup.bundle()).unwrap();
        let mut analyzer = PlankBlockAnalyzer::new(&bundle, Some(1_000_000), strategy);
        let (ticks, during) = episode(&setup, &bundle, strategy, &mut analyzer);
        assert_eq!(ticks, 3000);
        assert_eq!(
            during, 0,
            "{during} heap allocations in {ticks} ticks ({strategy:?})"
        );
        let first = analyzer.summary();
        let buffer = analyzer.trace().as_ptr();
        analyzer.next_episode();
        assert!(analyzer.trace().is_empty());
        let (ticks, during) = episode(&setup, &bundle, strategy, &mut analyzer);
        assert_eq!((ticks, during), (3000, 0), "second episode ({strategy:?})");
        assert_eq!(
            analyzer.trace().as_ptr(),
            buffer,
            "the trace buffer is reused"
        );
        // The same episode again: the same science (the latency histograms carry on).
        // Compared as text: the error at 3.0 s is NaN here (the loop stops
        // before the final sample), and NaN != NaN.
        let science = |s: &refspread_analyzer::Summary| {
            format!(
                "{} {:?} {:e} {:?} {:?} {:e} {:?}",
                s.ticks,
                s.counters,
                s.e_r_final,
                s.e_r_at,
                s.prediction_error_at,
                s.prediction_error_max_after_impact,
                s.final_impact_times
            )
        };
        assert_eq!(science(&analyzer.summary()), science(&first));
    }
}
