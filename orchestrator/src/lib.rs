//! The wavechain orchestrator: the CLI a person runs and the library behind it. It
//! validates a scenario, computes the plan, and either simulates the chain in-process or
//! runs it as one OS process per robot; it records the run and writes its directory.
//!
//! See `ARCHITECTURE.md` at the repository root for the map and the invariants.

// Every unsafe block states, in a `// SAFETY:` comment above it, why it is sound.
#![deny(clippy::undocumented_unsafe_blocks)]

// First: the stdout macros (`outln!`, `out!`) are in scope in every module below.
#[macro_use]
mod stdout;

pub mod affinity;
pub mod bench;
pub mod cli;
pub mod conform;
pub mod error;
pub mod execute;
pub mod experiment;
pub mod faults;
pub mod hosts;
pub mod output;
pub mod paper;
pub mod progress;
pub mod record;
pub mod report;
pub mod ros2;
pub mod runtime;
pub mod serve;
pub mod setup;
pub mod signals;
pub mod sim;
pub mod study;
pub mod summary;
pub mod view;

pub use setup::{Setup, SetupError};
