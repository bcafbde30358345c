//! The chain in ROS 2 (`--ros2`, `docs/ros2.md`): the orchestrator as the node
//! `wavechain` over DDS (ros2-client on RustDDS; no ROS install), and the rosbag2
//! recording `trajectory.ros2.mcap`. Robots never link it; nothing here starts unless a
//! scenario has `ros2.enabled` (`tests/process/ros2.rs` checks that a `simulate` without
//! it holds no UDP socket).
//!
//! - `msg`: the message types (serde, `.msg` field order) and their rosbag2 schemas;
//! - `cdr`: the one CDR encoder, the DDS writers' own (for the bag);
//! - `frame`: one frame's messages, built from `view::scene`'s frame data;
//! - `node`: the live node: its publishers, `/rosout`, watching a run's board or
//!   streaming a recording at the pace of simulated time;
//! - `bag`: `trajectory.ros2.mcap`;
//! - `target`: the `<ns>/target` subscription (`nav_msgs/msg/Path`) and its validation.

pub mod bag;
pub mod cdr;
pub mod frame;
pub mod msg;
pub mod node;
pub mod target;

pub use node::{Ros2Error, Ros2Node};
