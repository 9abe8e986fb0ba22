//! The library half of the `atoc` command: the run config (every setting of a run, one TOML)
//! and loading a trained run's policies. The commands (`src/main.rs` and its modules) are built
//! on it; a program that evaluates or draws a run without the command line can be too.

pub mod config;
pub mod policies;
