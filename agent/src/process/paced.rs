//! Paced mode (`runtime.real_time_factor`): steps follow the wall clock. A robot waits
//! for a neighbour's step-k state only until step k's deadline (release time +
//! (k+1) x the step period) and otherwise uses the newest valid sample it has of that
//! neighbour, whatever its step (counted as stale). Real-time semantics, not
//! reproducible: slow pacing gives the lockstep trajectory, fast pacing does not.

use std::sync::atomic::Ordering;
use std::time::Duration;

use super::io::Io;
use crate::board::Board;
use crate::message::AgentState;
use crate::robot::{usable, Robot};

pub struct Paced {
    ns_per_step: u64,
    /// The newest valid sample of each neighbour.
    latest: [Option<AgentState>; 2],
}

impl Paced {
    pub fn new(ns_per_step: u64) -> Paced {
        Paced { ns_per_step, latest: [None, None] }
    }

    /// A received sample of side `s` (from robot `nb`): kept if valid and newer.
    pub fn offer(&mut self, s: usize, sample: &AgentState, run_id: u64, nb: usize, robot: &mut Robot) {
        match sample.validate(run_id, nb as u32, 0..=u64::MAX) {
            Ok(()) if usable(sample) => {
                if self.latest[s].is_none_or(|l| sample.step >= l.step) {
                    self.latest[s] = Some(*sample);
                }
            }
            _ => robot.count_rejected(),
        }
    }

    /// Whether side `s` has nothing of step k or later yet.
    pub fn lacks(&self, s: usize, k: u64) -> bool {
        self.latest[s].is_none_or(|l| l.step < k)
    }

    /// Time until step k's deadline (`None`: it has passed).
    pub fn time_left(&self, io: &Io, k: u64) -> Option<Duration> {
        let deadline = io.header().release_mono_ns.load(Ordering::Acquire) + (k + 1) * self.ns_per_step;
        let now = Board::mono_ns();
        (now < deadline).then(|| Duration::from_nanos(deadline - now))
    }

    /// What side `s` contributes to step k: the newest sample, counted stale unless it
    /// is step k's own.
    pub fn use_for(&self, s: usize, k: u64, robot: &mut Robot) -> Option<AgentState> {
        if self.latest[s].is_none_or(|l| l.step != k) {
            robot.count_stale();
        }
        self.latest[s]
    }
}
