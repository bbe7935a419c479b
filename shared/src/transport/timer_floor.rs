//! The timer-only loop: the operating system's floor for realtime pacing.
//!
//! It waits for the absolute deadlines `D_k = D_0 + k h` exactly as the
//! plant's realtime loop does ([`wait_until_ns`]: sleep with 1 ns timer
//! slack, then spin the last `spin_ns`) and does nothing else, so its
//! lateness is what the machine alone costs. The latency study and the soak
//! compare the pipeline's late/missed fractions with this loop's, run at the
//! same rate in the same invocation (these VMs' timers are coarse: a
//! hypervisor stall of milliseconds happens whatever the program does).

use super::clock::{set_timer_slack_ns, wait_until_ns};
use crate::wire::monotonic_ns;
use hdrhistogram::Histogram;

/// What the timer-only loop measured.
#[derive(Debug, Clone)]
pub struct TimerFloor {
    /// Deadlines waited for.
    pub ticks: u64,
    /// Wake-ups later than 0.2 period after their deadline (the pipeline's "late" threshold).
    pub late: u64,
    /// Wake-ups later than one period after their deadline (the pipeline's "missed" threshold).
    pub missed: u64,
    /// Wake-up time minus deadline [ns] (at least 1 ns, so on-time wake-ups are counted).
    pub lateness_ns: Histogram<u64>,
}

impl TimerFloor {
    /// Fraction of ticks that were late (> 0.2 period).
    pub fn late_fraction(&self) -> f64 {
        self.late as f64 / self.ticks.max(1) as f64
    }

    /// Fraction of ticks that were missed (> 1 period).
    pub fn missed_fraction(&self) -> f64 {
        self.missed as f64 / self.ticks.max(1) as f64
    }
}

/// Wait for `ticks` absolute deadlines `period_ns` apart (the first one
/// period from now) and record how late each wake-up was. Like the plant, a
/// wake-up more than one period late re-anchors the schedule instead of
/// firing the skipped deadlines back to back. Stops early when `stop()`.
pub fn timer_floor(
    period_ns: u64,
    ticks: u64,
    spin_ns: u64,
    stop: impl Fn() -> bool,
) -> TimerFloor {
    set_timer_slack_ns(1);
    let mut floor = TimerFloor {
        ticks: 0,
        late: 0,
        missed: 0,
        lateness_ns: Histogram::new_with_bounds(1, 100_000_000_000, 3)
            .expect("valid histogram bounds"),
    };
    let mut base = monotonic_ns() + period_ns;
    for k in 0..ticks {
        if stop() {
            break;
        }
        let deadline = base + k * period_ns;
        let woke = wait_until_ns(deadline, spin_ns.min(period_ns / 4), &stop);
        let late_ns = woke.saturating_sub(deadline);
        floor.ticks += 1;
        floor.late += u64::from(late_ns * 5 > period_ns);
        if late_ns > period_ns {
            floor.missed += 1;
            base += late_ns;
        }
        floor.lateness_ns.saturating_record(late_ns.max(1));
    }
    floor
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_deadline_is_counted_once_and_never_early() {
        let f = timer_floor(1_000_000, 50, 100_000, || false);
        assert_eq!(f.ticks, 50);
        assert_eq!(f.lateness_ns.len(), 50);
        assert!(f.missed <= f.late && f.late <= f.ticks);
        // wait_until_ns returns at or after the deadline, so every sample is >= 1 ns.
        assert!(f.lateness_ns.min() >= 1);
    }

    #[test]
    fn a_stop_request_ends_the_loop_before_the_first_deadline() {
        let f = timer_floor(1_000_000_000, 10, 0, || true);
        assert_eq!(f.ticks, 0);
        assert_eq!(f.late_fraction(), 0.0);
    }
}
