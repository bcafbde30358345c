//! The leaders of a wavechain: flatness-based planning of their boundary trajectories on
//! the wave-equation limit of the chain (pure math: no IO, no clock, no transport), and
//! the leader robot process that replays a plan.
//!
//! The planning contract is `shared/design/planning-math.md`; [`plan::Plan`] implements
//! its one-sided (the paper's, corrected) and two-sided plans for any start formation.

pub mod curve;
pub mod handover;
pub mod jet;
pub mod plan;
pub mod refine;
pub mod scenario;
pub mod step;

pub use plan::{End, LeaderSample, Method, Plan, PlanError, PlanSpec};
