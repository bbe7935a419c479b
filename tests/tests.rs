//! End-to-end tests of the `refspread` binary: every test starts the real
//! executable (`CARGO_BIN_EXE_refspread`) and checks what a user sees on
//! stdout, stderr, in files and in the exit code. Wired into the
//! `refspread-bench` package as the single integration test binary `e2e`
//! (ripgrep style). Tests that start pipeline processes reap them and remove
//! their run's iceoryx2 files, also when they fail ([`pipeline_support::Guard`]).
//!
//! Index:
//! * [`util`]          — running the binary, parsing its JSON, scratch dirs, scenario files
//! * [`cli_help`]      — `--help` documents every subcommand and flag with the thesis's equations; the
//!   README's command table, "every command takes" sentence, command lines and JSON keys hold
//! * [`cli_reference`] — `reference`: keys, psi with the model's mass matrix, the thesis's 1.9843
//! * [`cli_simulate`]  — `simulate`: impact order and times of case2/case3, samples, CSV trace
//! * [`cli_timestep`]  — `--engine timestep` and `compare-timestep` (Moreau-Jean (F.2), (F.5))
//! * [`cli_jump_gains`] — `jump-gains`: keys, shaping (5.26), the (E.5)/(E.6) comparison
//! * [`cli_sweep`]     — `sweep`: CSV + PNG on a tiny range, breakdown report
//! * [`cli_tripod`]    — the tripod through `simulate` and `sweep`: tcase2's order and times against
//!   the cone, closed-loop decay, cases of the wrong system refused
//! * [`cli_errors`]    — bad input as a new user would type it: one line on stderr, exit 2, no panic
//! * [`cli_reproduce`] — `reproduce --only`: PNG + CSV + report.md sections; `simulate --control sampled`
//! * [`cli_soak`]      — `soak`: short soaks (also `--stress`, Ctrl-C) write soak.json/md/png, lose
//!   no tick, count episodes consistently, leave nothing behind
//! * [`cli_timing`]    — `timing`: a small study's keys, CSV rows and figures; its cells bit-identical
//!   through the pipeline; the zero-delay cell is `simulate --control sampled`; bad input refused
//! * [`cli_latency`]   — `latency`: raw ring, timer floor, in-process and pipeline in one run; keys, order, nothing left
//! * [`pipeline_support`]   — start/reap processes, run ids, traces, in-process reference
//! * [`pipeline_lockstep`]  — lockstep case3 / case2 (K = 400 from a file) bit-identical to in-process
//! * [`pipeline_realtime`]  — realtime 1 kHz for 3 s: every tick once, every hop measured, .hgrm + PNG;
//!   the Bundle overwritten and truncated under a running run kills nothing
//! * [`pipeline_timing`]    — realtime commands act at their measured arrival and `replay` reproduces
//!   the run bit for bit; lockstep with injected jitter, loss and the classic controller equals
//!   in-process; bad timing options refused
//! * [`pipeline_isolation`] — two runs at once; Ctrl-C and a killed controller leave nothing behind
//! * [`pipeline_faults`]    — SIGKILL of the controller, analyzer or plant mid-run: noticed, survived, restarted, flushed
//!   (the tripod too: its controller killed in contact, fallback, restart, closed loop resumed)
//! * [`pipeline_bad_input`] — injected NaN / duplicate / out-of-order / foreign-schema messages refused and
//!   counted, another version refused, truncated / corrupted / foreign Bundles refused in one line
//! * [`pipeline_tripod`]    — the tripod through the three processes (`StateSample<14, 6>`): lockstep
//!   bit-identical to in-process through the three-foot impact; a plank-block `--case` refused
//! * [`pipeline_zenoh`]     — `--transport zenoh` on this host: lockstep bit-identical, a killed controller
//!   seen through its liveliness token and restarted, the handshake's refusals and bad locators/ports
//! * [`pipeline_zenoh_netns`] — plant and controller+analyzer in two network namespaces joined by a veth:
//!   lockstep over zenoh bit-identical; a link set down for 200 and 600 ms (fallback, resume, the rate kept, nothing applied
//!   twice or late); a delaying relay on the path (round trip +2D, missed ticks, the plant feels it)
//!   (needs root and `ip`; fails, never skips, without them)
//! * [`pipeline_zenoh_relay`] — the user-space TCP relay that delays each direction (no netem here)
//! * [`pipeline_by_hand`]   — processes started by hand (analyzer, plant, controller); a stalled
//!   analyzer makes a long lockstep run wait, not lose samples; a mismatching
//!   Bundle is refused naming both hashes

mod cli_errors;
mod cli_gains;
mod cli_help;
mod cli_jump_gains;
mod cli_latency;
mod cli_reference;
mod cli_reproduce;
mod cli_simulate;
mod cli_soak;
mod cli_sweep;
mod cli_timestep;
mod cli_timing;
mod cli_tripod;
mod pipeline_bad_input;
mod pipeline_by_hand;
mod pipeline_faults;
mod pipeline_isolation;
mod pipeline_lockstep;
mod pipeline_realtime;
mod pipeline_support;
mod pipeline_timing;
mod pipeline_tripod;
mod pipeline_zenoh;
mod pipeline_zenoh_netns;
mod pipeline_zenoh_relay;
mod util;
