//! Absolute `CLOCK_MONOTONIC` deadlines, timer slack and CPU pinning.
//!
//! Measured on these 2-vCPU machines (`/work/iox-report.md` §8): a plain
//! `clock_nanosleep(TIMER_ABSTIME)` wakes ~90 us late (50 us default timer
//! slack plus ~40 us VM wake-up); with the slack at 1 ns and the sleep ending
//! ~100 us before the deadline followed by a spin on the clock, p50/p90 of
//! the wake-up error are below 1 us, at ~10 % CPU at 1 kHz. p99 and beyond
//! are hypervisor stalls (ms) whatever the method.

use crate::wire::monotonic_ns;

/// Set this thread's timer slack (`PR_SET_TIMERSLACK`); 1 ns is the finest.
pub fn set_timer_slack_ns(ns: u64) {
    // SAFETY: prctl with PR_SET_TIMERSLACK takes one unsigned long and touches no memory.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
}

/// Sleep on an absolute `CLOCK_MONOTONIC` deadline (no drift). Returns early
/// (false) when a signal interrupted the sleep and `stop()` says to stop.
pub fn sleep_until_ns(deadline_ns: u64, stop: impl Fn() -> bool) -> bool {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return true;
        }
        if stop() {
            return false;
        }
    }
}

/// Sleep until `spin_ns` before `deadline_ns`, then spin on the clock until
/// the deadline; returns the wake-up time (>= the deadline unless stopped).
pub fn wait_until_ns(deadline_ns: u64, spin_ns: u64, stop: impl Fn() -> bool) -> u64 {
    let now = monotonic_ns();
    if now >= deadline_ns {
        return now;
    }
    if deadline_ns - now > spin_ns && !sleep_until_ns(deadline_ns - spin_ns, &stop) {
        return monotonic_ns();
    }
    loop {
        let now = monotonic_ns();
        if now >= deadline_ns {
            return now;
        }
        std::hint::spin_loop();
    }
}

/// Pin the calling thread (the process's main thread) to one CPU; a CPU
/// beyond the kernel's CPU set (`CPU_SETSIZE`) is refused, not indexed.
pub fn pin_to_cpu(cpu: usize) -> std::io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("CPU numbers end at {}", libc::CPU_SETSIZE - 1),
        ));
    }
    // SAFETY: cpu_set_t is plain data; CPU_SET writes inside it (cpu < CPU_SETSIZE); sched_setaffinity reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// `--cpu` of a process: pin to it if given; if that fails, say so in one
/// line on stderr (as `who`) and run unpinned.
pub fn pin_or_say(who: &str, cpu: Option<usize>) {
    if let Some(cpu) = cpu
        && let Err(e) = pin_to_cpu(cpu)
    {
        crate::say!("{who}: cannot pin to CPU {cpu}: {e}; running unpinned");
    }
}

/// The CPUs this process may run on, in order.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data filled by sched_getaffinity; CPU_ISSET only reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return vec![];
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}
