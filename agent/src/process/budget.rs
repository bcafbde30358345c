//! The step budget: the orchestrator owns time; a robot publishes step k only once the
//! budget exceeds k. While it waits, any neighbour's publish (the release wave travels
//! down the chain) or the orchestrator's notification wakes it.

use std::sync::atomic::{fence, Ordering};

use super::io::Io;
use super::{RobotEnd, RobotError};
use crate::board::wait;

/// Wait until step `k` may be published. `Some(end)`: the run stopped meanwhile.
pub fn wait_for(io: &mut Io, k: u64) -> Result<Option<RobotEnd>, RobotError> {
    let slot = io.slot();
    while io.board.budget() <= k {
        if io.board.stop_requested() {
            return Ok(Some(RobotEnd::Stopped));
        }
        // Say we wait for anything, then look once more: a raise between our first look
        // and the mask store would otherwise go unnoticed (see `wake`).
        slot.wait_mask.store(wait::ANY, Ordering::SeqCst);
        fence(Ordering::SeqCst);
        if io.board.budget() > k {
            break;
        }
        let slice = io.slice();
        // Not counted: waiting for the release or through a pause is no stall.
        if let Some(end) = io.wait_uncounted(slice)? {
            return Ok(Some(end));
        }
    }
    slot.wait_mask.store(0, Ordering::SeqCst);
    Ok(None)
}
