//! The CPU time of a process's tick loop, the window `refspread latency`
//! divides by the round trips (`cpu_us_per_round_trip`) for every row alike.
//!
//! The window opens at the loop's first tick (the plant: before it publishes
//! tick 0; the controller and the analyzer: when they take their first
//! sample) and closes after its last; work between episodes that is not a
//! tick (the plant's and the analyzer's trace files, a new controller) is
//! left out by closing the window around it. Start-up (Bundle open, the
//! handshake) and the report files fall outside it. Read with
//! `CLOCK_PROCESS_CPUTIME_ID` (user + system, all threads), nanosecond
//! resolution, no allocation.

/// This process's CPU time (user + system, all threads) [s].
pub fn process_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the plain struct it is given.
    if unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) } != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// CPU time summed over the open windows of the tick loop; serialized as
/// its [`LoopCpu::seconds`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopCpu {
    /// CPU time when the current window opened, if one is open [s].
    opened: Option<f64>,
    /// The closed windows [s].
    closed_s: f64,
}

impl LoopCpu {
    /// Open a window (nothing if one is open: cheap to call every tick).
    pub fn open(&mut self) {
        if self.opened.is_none() {
            self.opened = Some(process_cpu_s());
        }
    }

    /// Close the open window, if any, and add it.
    pub fn close(&mut self) {
        if let Some(t0) = self.opened.take() {
            self.closed_s += process_cpu_s() - t0;
        }
    }

    /// The CPU time of every window so far, the open one included [s].
    pub fn seconds(&self) -> f64 {
        self.closed_s + self.opened.map_or(0.0, |t0| process_cpu_s() - t0)
    }

    /// Leave `f`'s CPU time out of the window (if one is open, it is closed
    /// around `f` and opened again after).
    pub fn exclude<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let was_open = self.opened.is_some();
        self.close();
        let v = f();
        if was_open {
            self.open();
        }
        v
    }
}

impl serde::Serialize for LoopCpu {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_f64(self.seconds())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Burn about `s` seconds of this thread's CPU.
    fn burn(s: f64) {
        let t0 = process_cpu_s();
        let mut x = 1u64;
        while process_cpu_s() - t0 < s {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }

    #[test]
    fn only_the_open_windows_count() {
        let mut w = LoopCpu::default();
        burn(0.002);
        assert_eq!(w.seconds(), 0.0, "no window opened yet");
        w.open();
        burn(0.002);
        w.close();
        let first = w.seconds();
        assert!(first >= 0.002, "the window saw its own work: {first}");
        burn(0.002);
        assert_eq!(w.seconds(), first, "a closed window does not grow");
        w.exclude(|| burn(0.002));
        assert_eq!(w.seconds(), first, "exclude keeps a closed window closed");
        w.open();
        let before = w.seconds();
        w.exclude(|| burn(0.005));
        let after = w.seconds();
        assert!(after > before, "exclude opens the window again");
        w.close();
        assert_eq!(
            serde_json::to_value(w).unwrap().as_f64(),
            Some(w.seconds()),
            "serialized as its seconds"
        );
    }
}
