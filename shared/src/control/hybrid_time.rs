//! The multi-scale hybrid time `(t, i, k)` of Section 3.2.2 tracked from the
//! plant's mode: `i` counts the nominal events initiated, `k` the guards
//! closed within the current one (with Assumption 4.1 every closing counts,
//! so `k = c(i)` when the event is completed). Nothing here assumes two guards.

use crate::hybrid::Mode;
use crate::reference::{NominalEvent, SegmentKey};

/// Whether the error `e_R` is defined (3.15)-(3.16).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Before nominal event `i+1` is initiated or after event `i` is
    /// completed: compare with segment `key` (3.16).
    Measurable {
        /// The extended reference segment `(i, sigma)` to compare with.
        key: SegmentKey,
    },
    /// Nominal event `i` is initiated but not completed: unspecified modes.
    Unspecified {
        /// The ante-event segment `(i-1, sigma_0(i))`, whose feedforward
        /// (3.18)/(3.19) applies.
        ante: SegmentKey,
        /// The segment of the current (unspecified) mode, for reporting.
        current: SegmentKey,
    },
}

impl Phase {
    /// The segment the state is compared with for reporting `e_R` (mode-matched).
    pub fn reporting_key(&self) -> SegmentKey {
        match *self {
            Phase::Measurable { key } => key,
            Phase::Unspecified { current, .. } => current,
        }
    }
}

/// Tracks `(i, k)` against the nominal events.
#[derive(Debug, Clone, PartialEq)]
pub struct HybridClock {
    events: Vec<NominalEvent>,
    /// Macro counter `i`.
    pub i: u32,
    mode: Mode,
}

impl HybridClock {
    /// At `t0`: `i = 0`, in the first event's ante-event mode.
    pub fn new(events: &[NominalEvent]) -> Self {
        let mode = events.first().map_or(Mode::FREE, |e| e.before);
        Self {
            events: events.to_vec(),
            i: 0,
            mode,
        }
    }

    /// Rebuild from a reported macro counter and mode (e.g. after a restart).
    pub fn rebuild(events: &[NominalEvent], i: u32, mode: Mode) -> Self {
        Self {
            events: events.to_vec(),
            i,
            mode,
        }
    }

    /// The plant entered `mode` (after an event). Initiates the next nominal
    /// event when the mode leaves that event's ante-event mode.
    pub fn observe(&mut self, mode: Mode) {
        if let Some(next) = self.events.get(self.i as usize)
            && self.mode == next.before
            && mode != next.before
            && next.before.is_subset_of(mode)
        {
            self.i += 1;
        }
        self.mode = mode;
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Micro counter `k`: the guards closed so far within nominal event `i`
    /// (every closing counts, Assumption 4.1), so `k = c(i)` once it is
    /// completed; 1 before the first event is initiated (Section 3.2.2).
    pub fn k(&self) -> u32 {
        match self
            .i
            .checked_sub(1)
            .and_then(|j| self.events.get(j as usize))
        {
            Some(e) => Mode(self.mode.0 & !e.before.0).count().max(1),
            None => 1,
        }
    }

    /// True when nominal event `i` has been completed (or none initiated yet).
    pub fn measurable(&self) -> bool {
        match self
            .i
            .checked_sub(1)
            .and_then(|j| self.events.get(j as usize))
        {
            Some(e) => self.mode == e.after,
            None => true,
        }
    }

    /// The phase of the control law.
    pub fn phase(&self) -> Phase {
        Self::phase_of(&self.events, self.i, self.mode)
    }

    /// The phase at macro counter `i` in `mode`, without building a clock
    /// (allocation-free, for per-tick use).
    pub fn phase_of(events: &[NominalEvent], i: u32, mode: Mode) -> Phase {
        let current = SegmentKey {
            macro_index: i,
            mode,
        };
        match i.checked_sub(1).and_then(|j| events.get(j as usize)) {
            Some(e) if mode != e.after => Phase::Unspecified {
                ante: SegmentKey {
                    macro_index: i - 1,
                    mode: e.before,
                },
                current,
            },
            _ => Phase::Measurable { key: current },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_the_tetrahedron_example_generically() {
        // Figure 3.12/3.13 style: one three-guard impact event.
        let ev = [NominalEvent {
            tau: 1.0,
            before: Mode(0),
            after: Mode(0b111),
        }];
        let mut c = HybridClock::new(&ev);
        assert_eq!((c.i, c.k(), c.measurable()), (0, 1, true));
        c.observe(Mode(0b001));
        assert_eq!((c.i, c.k(), c.measurable()), (1, 1, false));
        c.observe(Mode(0b111)); // the other two close simultaneously
        assert_eq!((c.i, c.measurable()), (1, true));
        assert_eq!(
            c.phase(),
            Phase::Measurable {
                key: SegmentKey {
                    macro_index: 1,
                    mode: Mode(0b111)
                }
            }
        );
    }

    #[test]
    fn unspecified_modes_use_the_ante_event_segment() {
        let ev = [NominalEvent {
            tau: 1.0,
            before: Mode(0),
            after: Mode(0b11),
        }];
        let mut c = HybridClock::new(&ev);
        c.observe(Mode(0b10));
        assert_eq!(
            c.phase(),
            Phase::Unspecified {
                ante: SegmentKey {
                    macro_index: 0,
                    mode: Mode(0)
                },
                current: SegmentKey {
                    macro_index: 1,
                    mode: Mode(0b10)
                }
            }
        );
        let r = HybridClock::rebuild(&ev, 1, Mode(0b10));
        assert_eq!(r.phase(), c.phase());
    }
}
