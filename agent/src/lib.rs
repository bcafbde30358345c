//! The robot of a wavechain: the kernel that steps it ([`robot`]: law, integrator,
//! feedback, faults, accounting, the same code in the simulator and in every robot
//! process), the types that cross a process boundary ([`protocol`]), the run board
//! ([`board`]), the transport, and the robot process around the kernel ([`process`]).

// Every unsafe block states, in a `// SAFETY:` comment above it, why it is sound.
#![deny(clippy::undocumented_unsafe_blocks)]

pub mod board;
pub mod fault;
pub mod feedback;
pub mod integrate;
pub mod law;
pub mod metrics;
pub mod orphan;
pub mod process;
pub mod procstat;
pub mod protocol;
pub mod robot;
pub mod sensed;
pub mod transport;

pub use protocol::message;

/// A point or velocity in space: what the kernel computes with. The boundary types
/// (`message::AgentState`, the board) hold `[f64; 3]`; conversions are at the edge.
pub type Vec3 = nalgebra::Vector3<f64>;
