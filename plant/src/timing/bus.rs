//! The actuator bus: commands come into force when they arrive, in the
//! order of arrival; a command that arrives after a newer one is in force
//! is stale and dropped, as a fieldbus actuator with sequence numbers
//! would do; a tick in which nothing arrives holds the command in force.

use nalgebra::SVector;
use std::collections::VecDeque;

/// When a command comes into force: inside the step of `tick`
/// (`[t_tick, t_tick+1)`), at time `t` (`t = t_tick`: from the start of the
/// step, over all of it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Due {
    /// The tick whose step it falls in.
    pub tick: u64,
    /// The time it comes into force [s].
    pub t: f64,
}

/// A command on its way to the actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending<const NU: usize> {
    due: Due,
    /// The tick of the sample it answers (its sequence number).
    tick: u64,
    feedback: SVector<f64, NU>,
}

/// Commands in flight and the one in force.
#[derive(Debug, Clone, PartialEq)]
pub struct Bus<const NU: usize> {
    /// In flight, sorted by `(due.tick, due.t, tick)`.
    pending: VecDeque<Pending<NU>>,
    /// Feedback and tick of the command in force.
    in_force: Option<(SVector<f64, NU>, u64)>,
    /// Commands dropped because a newer one was in force when they came due.
    pub stale: u64,
}

impl<const NU: usize> Default for Bus<NU> {
    fn default() -> Self {
        Self {
            // Room for the commands of a delay of many periods: no allocation per tick.
            pending: VecDeque::with_capacity(64),
            in_force: None,
            stale: 0,
        }
    }
}

impl<const NU: usize> Bus<NU> {
    /// Put command `tick` with `feedback` on the bus, due at `due`.
    pub fn send(&mut self, tick: u64, feedback: SVector<f64, NU>, due: Due) {
        let p = Pending {
            due,
            tick,
            feedback,
        };
        let key = |p: &Pending<NU>| (p.due.tick, p.due.t, p.tick);
        // Arrivals come nearly in order: search from the back.
        let at = self
            .pending
            .iter()
            .rposition(|q| key(q).partial_cmp(&key(&p)) != Some(std::cmp::Ordering::Greater))
            .map_or(0, |i| i + 1);
        self.pending.insert(at, p);
    }

    /// The command in force (feedback, tick).
    pub fn in_force(&self) -> Option<(SVector<f64, NU>, u64)> {
        self.in_force
    }

    /// Bring into force every command due in `tick` at or before `t`, in
    /// order, telling `on` each one's tick and whether it came into force
    /// (`false`: stale); returns true when the command in force changed.
    pub fn arrive_until(&mut self, tick: u64, t: f64, mut on: impl FnMut(u64, bool)) -> bool {
        let mut changed = false;
        while let Some(p) = self.pending.front() {
            if p.due.tick > tick || (p.due.tick == tick && p.due.t > t) {
                break;
            }
            let p = self.pending.pop_front().expect("front exists");
            match self.in_force {
                Some((_, newest)) if p.tick <= newest => {
                    self.stale += 1;
                    on(p.tick, false);
                }
                _ => {
                    self.in_force = Some((p.feedback, p.tick));
                    changed = true;
                    on(p.tick, true);
                }
            }
        }
        changed
    }

    /// The next time inside the step of `tick` at which a command comes due.
    pub fn next_due_in(&self, tick: u64) -> Option<f64> {
        self.pending
            .front()
            .filter(|p| p.due.tick == tick)
            .map(|p| p.due.t)
    }

    /// Drop every command due in `tick` (a fallback tick runs on the
    /// feedforward alone; what came due during it is not applied later).
    pub fn drop_due_in(&mut self, tick: u64) {
        while self.pending.front().is_some_and(|p| p.due.tick <= tick) {
            self.pending.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fb(v: f64) -> SVector<f64, 1> {
        SVector::from_element(v)
    }

    #[test]
    fn commands_come_into_force_in_arrival_order_and_stale_ones_are_dropped() {
        let mut bus = Bus::<1>::default();
        // Command 1 arrives late (in tick 3), command 2 on time (tick 2): 1 is stale.
        bus.send(1, fb(1.0), Due { tick: 3, t: 3.5 });
        bus.send(2, fb(2.0), Due { tick: 2, t: 2.1 });
        assert!(!bus.arrive_until(1, 1.9, |_, _| {}));
        assert_eq!(bus.next_due_in(2), Some(2.1));
        assert!(bus.arrive_until(2, 2.1, |_, _| {}));
        assert_eq!(bus.in_force(), Some((fb(2.0), 2)));
        assert_eq!(bus.next_due_in(3), Some(3.5));
        assert!(!bus.arrive_until(3, 3.5, |_, _| {}));
        assert_eq!(bus.stale, 1);
        assert_eq!(bus.in_force(), Some((fb(2.0), 2)));
    }

    #[test]
    fn equal_arrival_times_apply_in_sequence_order() {
        let mut bus = Bus::<1>::default();
        bus.send(5, fb(5.0), Due { tick: 6, t: 6.0 });
        bus.send(4, fb(4.0), Due { tick: 6, t: 6.0 });
        assert!(bus.arrive_until(6, 6.0, |_, _| {}));
        assert_eq!(bus.in_force(), Some((fb(5.0), 5)));
        assert_eq!(
            bus.stale, 0,
            "4 was superseded in the same instant, not stale"
        );
    }
}
