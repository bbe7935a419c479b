//! The three-process pipeline, launcher side: `refspread prepare` writes the
//! Bundle, `refspread run` spawns the plant, controller and analyzer (this
//! executable's `plant|controller|analyzer` subcommands, which are the shells
//! of the component crates), waits for them, reaps them on any failure or
//! Ctrl-C, removes the run's iceoryx2 files and reports latency and science.

pub mod prepare;
pub(crate) mod report;
pub mod roles;
pub mod run;
pub(crate) mod spawn;
