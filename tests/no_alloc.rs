//! The per-tick path of every component allocates nothing: a counting
//! global allocator (per thread, so parallel tests do not interfere) checks
//! `Plant::step`, `Controller::on_sample` and `Analyzer::on_sample` /
//! `on_command` over a whole closed-loop episode, impacts included, and
//! over a second episode after `Analyzer::next_episode`, which must start
//! over on the same trace buffer; for every registered system.

use refspread::bundle::LoadedBundle;
use refspread::scenario::{SystemScenario, UnspecifiedStrategy};
use refspread::sim::SimOptions;
use refspread::system::{Setup, SetupVisitor, prepare};
use refspread_analyzer::Analyzer;
use refspread_controller::Controller;
use refspread_plant::Plant;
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

/// One closed-loop episode from the scenario's perturbed initial state:
/// (ticks, heap allocations in the tick loop).
fn episode<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    bundle: &LoadedBundle<NX, NU>,
    strategy: UnspecifiedStrategy,
    analyzer: &mut Analyzer<'_, NX, NU>,
) -> (u64, u64)
where
    Y: refspread::system::System<NQ, NX, NC, NU>,
{
    let (direction, eps) = setup.perturbation();
    let x0 = setup.initial_state(eps, &direction);
    let mut plant = Plant::new(setup.model.clone(), SimOptions::default(), bundle, x0);
    let mut controller = Controller::new(bundle, strategy);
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

/// Two closed-loop episodes of the system's Bundle, the analyzer reused.
struct TwoEpisodes(UnspecifiedStrategy);

impl SetupVisitor for TwoEpisodes {
    type Output = ();
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        setup: Setup<Y, NQ, NX, NC, NU>,
    ) where
        Y: refspread::system::System<NQ, NX, NC, NU>,
    {
        let strategy = self.0;
        let name = Y::ID.name();
        let bundle = LoadedBundle::<NX, NU>::from_bundle(&setup.bundle()).unwrap();
        let mut analyzer = Analyzer::new(&bundle, Some(1_000_000), strategy);
        let (ticks, during) = episode(&setup, &bundle, strategy, &mut analyzer);
        assert_eq!(ticks, 3000, "{name}");
        assert_eq!(
            during, 0,
            "{name}: {during} heap allocations in {ticks} ticks ({strategy:?})"
        );
        let first = analyzer.summary();
        let buffer = analyzer.trace().as_ptr();
        analyzer.next_episode();
        assert!(analyzer.trace().is_empty());
        let (ticks, during) = episode(&setup, &bundle, strategy, &mut analyzer);
        assert_eq!(
            (ticks, during),
            (3000, 0),
            "{name}: second episode ({strategy:?})"
        );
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

/// The built-in scenario `name` with the input `strategy` in the unspecified modes.
fn scenario(name: &str, strategy: UnspecifiedStrategy) -> SystemScenario {
    let mut s = SystemScenario::builtin(name).unwrap();
    match &mut s {
        SystemScenario::PlankBlock(s) => {
            // (5.32) at eps = 1: both corners' impacts, the unspecified mode in between.
            s.perturbation.direction = refspread::scenario::Case::Case3.direction();
            s.perturbation.eps = 1.0;
            s.control.unspecified = strategy;
        }
        SystemScenario::Tripod(s) => s.control.unspecified = strategy,
    }
    s
}

#[test]
fn components_allocate_nothing_per_tick() {
    for strategy in [
        UnspecifiedStrategy::Feedforward,
        UnspecifiedStrategy::HoldFeedback,
    ] {
        prepare(&scenario("thesis", strategy), TwoEpisodes(strategy)).unwrap();
    }
}

#[test]
fn the_tripods_components_allocate_nothing_per_tick() {
    // The built-in perturbation: the three feet close one after another.
    for strategy in [
        UnspecifiedStrategy::Feedforward,
        UnspecifiedStrategy::HoldFeedback,
    ] {
        prepare(&scenario("tripod", strategy), TwoEpisodes(strategy)).unwrap();
    }
}
