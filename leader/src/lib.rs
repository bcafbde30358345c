//! The leaders of a wavechain: flatness-based planning of their boundary trajectories on
//! the wave-equation limit of the chain (pure math: no IO, no clock, no transport).
//! The leader robot *process* that replays a plan lives with the robot code
//! (`wavechain-agent`'s `wavechain-leader` binary): this crate depends on the scenario
//! schema only.
//!
//! The planning math is `docs/planning.md`; [`plan::Plan`] implements
//! its one-sided (the paper's, corrected) and two-sided plans for any start formation.

// No unsafe code here: the crates that need it (agent, orchestrator) document each block.
#![forbid(unsafe_code)]

pub mod correction;
pub mod curve;
pub mod handover;
pub mod jet;
pub mod plan;
pub mod refine;
pub mod scenario;
pub mod step;

pub use plan::{End, LeaderSample, Method, Plan, PlanError, PlanSpec};
