//! The wake protocol: a robot sleeps on its port's event; a neighbour wakes it only when
//! its sample completes what the sleeper waits for (the sleeper's `wait_mask` on the
//! board), so a robot is woken about once per step, not once per sample.
//!
//! The sleeper stores its mask, fences, and looks at its subscribers once more before it
//! sleeps; the publisher publishes, fences, and then clears its bit of the mask. With a
//! SeqCst fence on both sides one of the two always sees the other: either the sleeper
//! sees the sample, or the publisher sees the mask and wakes it.

use std::sync::atomic::{fence, Ordering};

use super::io::Io;
use super::RobotError;
use crate::board::{wait, Board};
use crate::robot::LEFT;
use crate::transport::{Port, Side};

/// The transport side of kernel side `s`.
pub fn side(s: usize) -> Side {
    if s == LEFT {
        Side::Left
    } else {
        Side::Right
    }
}

/// The mask bit that says "waiting for the neighbour on side `s`".
pub fn bit(s: usize) -> u64 {
    if s == LEFT {
        wait::FROM_LEFT
    } else {
        wait::FROM_RIGHT
    }
}

/// After publishing: clear our bit in each neighbour's mask, and wake it if that was the
/// last bit it waited for (or it waits for anything).
pub fn after_publish(io: &mut Io, neighbour: &[Option<usize>; 2]) -> Result<(), RobotError> {
    wake_after_publish(io.board, &mut io.port, neighbour)
}

/// [`after_publish`] for whoever holds a robot's port outside a robot process: the
/// relay of a chain across hosts plays the remote neighbour of a cut robot with it, so
/// the cut robot is woken by the same rule as by a local neighbour.
pub fn wake_after_publish(board: &Board, port: &mut Port, neighbour: &[Option<usize>; 2]) -> Result<(), RobotError> {
    fence(Ordering::SeqCst);
    for (s, nb) in neighbour.iter().enumerate() {
        let Some(nb) = *nb else { continue };
        // We are the right neighbour of our left neighbour, and vice versa.
        let ours = bit(1 - s);
        let mask = &board.slot(nb).wait_mask;
        // Not waiting for us: nothing to clear, and its look after announcing will see
        // our sample. A load leaves the sleeper's cache line shared; the read-modify-write
        // only when there is a bit to clear.
        if mask.load(Ordering::SeqCst) & (ours | wait::ANY) == 0 {
            continue;
        }
        let prev = mask.fetch_and(!ours, Ordering::SeqCst);
        let completes = prev & ours != 0 && prev & (wait::FROM_LEFT | wait::FROM_RIGHT) & !ours == 0;
        if completes || prev & wait::ANY != 0 {
            port.wake(side(s))?;
        }
    }
    Ok(())
}

/// Before sleeping: say which neighbours' samples we still lack. The caller then looks
/// once more whether one arrived meanwhile (then it must not sleep: its sender may have
/// read the old mask); the fence orders that look after this store.
pub fn announce_missing(io: &Io, missing: u64) {
    io.slot().wait_mask.store(missing, Ordering::SeqCst);
    fence(Ordering::SeqCst);
}

/// Not waiting any more.
pub fn clear(io: &Io) {
    io.slot().wait_mask.store(0, Ordering::SeqCst);
}
