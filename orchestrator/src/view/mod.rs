//! Watching the chain: Foxglove scene messages (`scene`), the `trajectory.mcap` recording
//! of every run (`mcap`), and the live WebSocket view for the Foxglove app (`live`).
//!
//! Topics (the same in the file and live):
//! - `/chain` (`foxglove.SceneUpdate`): the robots as spheres (leaders orange, followers
//!   blue; decimated to at most [`scene::MAX_SHOWN`] robots for big N, both leaders
//!   always), the chain as a line strip through them, and the target curve of the leg in
//!   charge as a second, black line strip;
//! - `/plan` (JSON): both leaders' planned position, velocity, acceleration;
//! - `/error` (JSON): every robot's `|z_j - p_j|`, with the max and RMS over the chain;
//! - `/faults` (`foxglove.Log`): each fault as it takes effect, each detected loss.
//!
//! Timestamps are simulated time: step k is logged at `k dt` nanoseconds (Foxglove
//! shows it as a date in January 1970). Positions are protobuf doubles: bit for bit the
//! values of `trajectory.npy`.

pub mod live;
pub mod mcap;
pub mod scene;
