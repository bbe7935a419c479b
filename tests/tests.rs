//! End-to-end tests of the `refspread` binary: every test starts the real
//! executable (`CARGO_BIN_EXE_refspread`) and checks what a user sees on
//! stdout, stderr and in the exit code. Wired into the `refspread-bench`
//! package as the single integration test binary `e2e` (ripgrep style).
//!
//! Index:
//! * [`util`]          — running the binary, parsing its JSON, scratch dirs, scenario files
//! * [`cli_help`]      — `--help` documents every subcommand and flag with the thesis's equations
//! * [`cli_reference`] — `reference`: keys, psi with the model's mass matrix, the thesis's 1.9843
//! * [`cli_simulate`]  — `simulate`: impact order and times of case2/case3, samples, CSV trace
//! * [`cli_timestep`]  — `--engine timestep` and `compare-timestep` (Moreau-Jean (F.2), (F.5))
//! * [`cli_jump_gains`] — `jump-gains`: keys, shaping (5.26), the (E.5)/(E.6) comparison
//! * [`cli_sweep`]     — `sweep`: CSV + PNG on a tiny range, breakdown report
//! * [`cli_errors`]    — bad input as a new user would type it: one line on stderr, exit 2, no panic
//! * [`cli_reproduce`] — `reproduce --only`: PNG + CSV + report.md sections; `simulate --control sampled`

mod cli_errors;
mod cli_help;
mod cli_jump_gains;
mod cli_reference;
mod cli_reproduce;
mod cli_simulate;
mod cli_sweep;
mod cli_timestep;
mod util;
