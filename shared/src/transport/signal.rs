//! SIGINT/SIGTERM: a latched stop flag.
//!
//! iceoryx2's `SignalHandler` captures SIGINT and SIGTERM once it is first
//! used (without it SIGTERM kills the process at once and leaks its shared
//! memory, see `/work/iox-report.md` §5). Its `termination_requested()`
//! consumes the signal, so the answer is latched here: every loop asks
//! [`stop_requested`] (an uncontended mutex and an atomic, ~20 ns) and ends
//! cleanly, flushing its files.

use iceoryx2_bb_posix::signal::SignalHandler;
use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// Install the handlers for SIGINT and SIGTERM (idempotent).
pub fn install_signal_handlers() {
    if SignalHandler::termination_requested() {
        STOP.store(true, Ordering::Relaxed);
    }
}

/// True once SIGINT or SIGTERM was received (latched).
pub fn stop_requested() -> bool {
    if STOP.load(Ordering::Relaxed) {
        return true;
    }
    if SignalHandler::termination_requested() {
        STOP.store(true, Ordering::Relaxed);
        return true;
    }
    false
}

/// Ask every loop of this process to stop, as a signal would.
pub fn request_stop() {
    STOP.store(true, Ordering::Relaxed);
}
