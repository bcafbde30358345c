//! The bridge handshake (loss policy `bridge`): the two robots around a lost follower
//! link to each other at the step it was lost. Each opens ports to the other, says so on
//! the board (`bridged_at`), waits until the other has said so too (so each is
//! subscribed before the other re-sends), then publishes that step's state again: no
//! sample is lost, and the result does not depend on timing.

use std::sync::atomic::Ordering;

use super::io::Io;
use super::wake::side;
use super::{RobotEnd, RobotError};
use crate::message::{flags, AgentState};

/// Link side `s` to robot `other` at step k and re-send `msg` (our step-k state).
pub fn link(io: &mut Io, s: usize, other: usize, k: u64, msg: &AgentState) -> Result<Option<RobotEnd>, RobotError> {
    io.port.rebind(side(s), other, k)?;
    io.slot().bridged_at[s].store(k + 1, Ordering::SeqCst);
    io.port.wake(side(s))?;
    // The partner's side facing us is the other one.
    while io.board.slot(other).bridged_at[1 - s].load(Ordering::SeqCst) != k + 1 {
        if io.board.stop_requested() {
            return Ok(Some(RobotEnd::Stopped));
        }
        let slice = io.slice();
        if let Some(end) = io.wait(slice)? {
            return Ok(Some(end));
        }
    }
    let mut again = *msg;
    again.flags |= flags::REPUBLISHED;
    io.port.publish_quiet(&again)?;
    io.port.wake(side(s))?;
    Ok(None)
}
