//! The follower robot of a wavechain: its local acceleration law, the integrator it
//! steps with, the per-agent accounting, the message types that cross a process
//! boundary, the transport that carries them, and the follower process loop.

pub mod board;
pub mod fault;
pub mod feedback;
pub mod integrate;
pub mod law;
pub mod message;
pub mod metrics;
pub mod orphan;
pub mod process;
pub mod transport;
