//! Heap allocations of the process shells' per-tick path (issue 6: none in
//! the per-tick path of any process). The components are checked by
//! `tests/no_alloc.rs`; this counts what the real processes do around them,
//! iceoryx2 included, when a binary installs [`CountingAllocator`].
//!
//! Found with it: with `ipc::Service`, iceoryx2 0.10's
//! `Publisher::loan_uninit` allocates one reference-counted shared state per
//! loan (freed when the sample is sent), one allocation per publication;
//! [`super::Ipc`] recycles those blocks instead. Nothing in the tick loops
//! allocates; `tests/pipeline_lockstep.rs` checks it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

/// The system allocator, counting the allocations of each thread.
pub struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}
static INSTALLED: AtomicBool = AtomicBool::new(false);

// SAFETY: forwards every call to the system allocator; it only counts.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's contract is forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

fn count() {
    INSTALLED.store(true, Ordering::Relaxed);
    // try_with: a thread being torn down has no counter any more.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

/// Heap allocations made by this thread so far, or `None` when the binary
/// does not count them (no [`CountingAllocator`]).
pub fn thread_allocations() -> Option<u64> {
    INSTALLED
        .load(Ordering::Relaxed)
        .then(|| ALLOCATIONS.with(|c| c.get()))
}

/// Allocations over a stretch of ticks: from [`TickAllocations::start`] to
/// [`TickAllocations::stop`], less what was [`TickAllocations::exclude`]d
/// (episode ends: files, a new component), per tick. A report serializes it
/// as [`TickAllocations::per_tick`].
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct TickAllocations {
    started: Option<u64>,
    excluded: u64,
    stopped: Option<u64>,
    ticks: u64,
}

impl TickAllocations {
    /// Start counting (again: the first call counts).
    pub fn start(&mut self) {
        if self.started.is_none() {
            self.started = thread_allocations();
        }
    }

    /// Run `f` without counting its allocations.
    pub fn exclude<R>(&mut self, f: impl FnOnce() -> R) -> R {
        let before = thread_allocations();
        let r = f();
        self.exclude_since(before);
        r
    }

    /// Do not count the allocations since `before` (a [`thread_allocations`]).
    pub fn exclude_since(&mut self, before: Option<u64>) {
        let counting = self.started.is_some() && self.stopped.is_none();
        if let (Some(a), Some(b), true) = (before, thread_allocations(), counting) {
            self.excluded += b - a;
        }
    }

    /// `n` more ticks counted (none before [`TickAllocations::start`]).
    pub fn ticks(&mut self, n: u64) {
        if self.started.is_some() && self.stopped.is_none() {
            self.ticks += n;
        }
    }

    /// Stop counting.
    pub fn stop(&mut self) {
        if self.started.is_some() && self.stopped.is_none() {
            self.stopped = thread_allocations();
        }
    }

    /// Allocations per counted tick; `None` without a counting allocator or ticks.
    pub fn per_tick(&self) -> Option<f64> {
        let (a, b) = (self.started?, self.stopped.or_else(thread_allocations)?);
        let counted = b.saturating_sub(a).saturating_sub(self.excluded);
        (self.ticks > 0).then(|| counted as f64 / self.ticks as f64)
    }
}

impl serde::Serialize for TickAllocations {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.per_tick().serialize(s)
    }
}
