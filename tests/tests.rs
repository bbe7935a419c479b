//! End-to-end tests: every test starts the real `refspread` executable
//! (`CARGO_BIN_EXE_refspread`) and checks what comes out. Wired into the
//! `refspread-bench` package as the single integration test binary `e2e`.
//! Every test reaps the processes it started and removes its run's iceoryx2
//! files, also when it fails ([`pipeline_support::Guard`]).
//!
//! Index:
//! * [`pipeline_support`]   — start/reap processes, run ids, traces, in-process reference
//! * [`pipeline_lockstep`]  — lockstep case3 / case2 (K = 400 from a file) bit-identical to in-process
//! * [`pipeline_realtime`]  — realtime 1 kHz for 3 s: every tick once, every hop measured, .hgrm + PNG
//! * [`pipeline_isolation`] — two runs at once; Ctrl-C and a killed controller leave nothing behind
//! * [`pipeline_by_hand`]   — processes started by hand (analyzer, plant, controller); a stalled
//!   analyzer makes a long lockstep run wait, not lose samples; a mismatching
//!   Bundle is refused naming both hashes

mod pipeline_by_hand;
mod pipeline_isolation;
mod pipeline_lockstep;
mod pipeline_realtime;
mod pipeline_support;
