//! The per-tick path of every component allocates nothing: a counting
//! global allocator (per thread, so parallel tests do not interfere) checks
//! `Plant::step`, `Controller::on_sample` and `Analyzer::on_sample` /
//! `on_command` over a whole closed-loop episode, impacts included.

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
        let x0 = setup.initial_state(1.0, &Case::Case3.direction());
        let mut plant =
            PlankBlockPlant::new(setup.model.clone(), SimOptions::default(), &bundle, x0);
        let mut controller = PlankBlockController::new(&bundle, strategy);
        let mut analyzer = PlankBlockAnalyzer::new(&bundle, Some(1_000_000), strategy);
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
        let during = allocations() - before;
        assert_eq!(ticks, 3000);
        assert_eq!(
            during, 0,
            "{during} heap allocations in {ticks} ticks ({strategy:?})"
        );
    }
}
