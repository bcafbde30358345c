//! Gathering step k: receive the neighbours' samples, check the wire fields (run,
//! sender, step), let the kernel admit their content, and apply the loss policy to a
//! neighbour the orchestrator declared lost. A sample whose content was lost (dropped,
//! corrupt, implausible) still marks its step as arrived, so lockstep goes on; the
//! kernel then holds the last valid content.

use std::sync::atomic::Ordering;

use super::io::Io;
use super::paced::Paced;
use super::wake::{self, side};
use super::{bridge, RobotEnd, RobotError};
use crate::board::loss;
use crate::message::{flags, AgentState, Reject};
use crate::robot::{Robot, LEFT, RIGHT};

/// Up to two pending step carriers per neighbour (it can be one step ahead of us).
#[derive(Debug, Default)]
struct Inbox {
    slots: [Option<(u64, Option<AgentState>)>; 2],
}

impl Inbox {
    fn put(&mut self, step: u64, content: Option<AgentState>) {
        self.slots[(step % 2) as usize] = Some((step, content));
    }
    fn get(&self, step: u64) -> Option<&Option<AgentState>> {
        self.slots[(step % 2) as usize].as_ref().filter(|s| s.0 == step).map(|s| &s.1)
    }
    fn take(&mut self, step: u64) {
        let i = (step % 2) as usize;
        if self.slots[i].is_some_and(|s| s.0 == step) {
            self.slots[i] = None;
        }
    }
}

/// A robot's two links and what arrived on them.
pub struct Links {
    /// Who is on each side (changes when bridged over a lost robot).
    pub neighbour: [Option<usize>; 2],
    /// A neighbour lost under the hold policy: a fixed point from then on.
    lost: [bool; 2],
    inbox: [Inbox; 2],
    /// Per side, the neighbour's steps received so far, judged against its board counter
    /// `published`: a receive is tried only when the neighbour has published a step not
    /// yet received, and "has a sample arrived" before sleeping is the same comparison.
    /// (An empty iceoryx2 receive costs as much as a full one: it re-checks the
    /// service's connections; this saves two receives and two `has_pending` a step.)
    /// `None` on a link the counter does not describe: after a bridge rebind (the partner
    /// re-sends a step it counted before we subscribed) and in paced mode (the latest
    /// sample is wanted, whatever arrived): those drain and look as the transport says.
    got: [Option<u64>; 2],
    policy: u64,
    paced: Option<Paced>,
}

impl Links {
    pub fn new(io: &Io) -> Links {
        let h = io.header();
        Links {
            neighbour: [io.j.checked_sub(1), (io.j + 1 < io.n).then_some(io.j + 1)],
            lost: [false; 2],
            inbox: [Inbox::default(), Inbox::default()],
            got: if h.paced_ns_per_step > 0 { [None; 2] } else { [Some(0); 2] },
            policy: h.on_neighbor_loss,
            paced: (h.paced_ns_per_step > 0).then(|| Paced::new(h.paced_ns_per_step)),
        }
    }

    /// The usable content of side `s` at step k (`None`: hold the last valid one).
    pub fn content(&self, s: usize, k: u64) -> Option<&AgentState> {
        if self.lost[s] {
            return None;
        }
        self.inbox[s].get(k).and_then(Option::as_ref)
    }

    /// Step k is done: forget its samples.
    pub fn take(&mut self, k: u64) {
        self.inbox[LEFT].take(k);
        self.inbox[RIGHT].take(k);
    }

    /// Whether side `s` still lacks its step-k sample.
    fn lacks(&self, s: usize, k: u64) -> bool {
        self.neighbour[s].is_some()
            && !self.lost[s]
            && match &self.paced {
                Some(p) => p.lacks(s, k),
                None => self.inbox[s].get(k).is_none(),
            }
    }

    /// Wait until both neighbours' step-k samples are in (or, paced, until step k's
    /// deadline). `msg`: our own step-k message (re-sent after a bridge handshake).
    pub fn gather(
        &mut self,
        io: &mut Io,
        robot: &mut Robot,
        k: u64,
        msg: &AgentState,
    ) -> Result<Option<RobotEnd>, RobotError> {
        loop {
            let mut complete = true;
            for s in [LEFT, RIGHT] {
                let Some(nb) = self.neighbour[s] else { continue };
                if self.lost[s] {
                    continue;
                }
                self.drain(io, robot, s, nb, k)?;
                if !self.lacks(s, k) || self.paced.is_some() {
                    complete &= !self.lacks(s, k);
                    continue;
                }
                // Lost neighbour: `lost_after` is (steps it published) + 1; from its first
                // unpublished step on the policy applies.
                let after = io.board.slot(nb).lost_after.load(Ordering::Acquire);
                if self.policy != loss::ABORT && after != 0 && k + 1 >= after {
                    let to = io.slot().bridge_to[s].load(Ordering::Acquire);
                    if self.policy == loss::BRIDGE && to != 0 {
                        let other = (to - 1) as usize;
                        if let Some(end) = bridge::link(io, s, other, k, msg)? {
                            return Ok(Some(end));
                        }
                        robot.bridge(s, other);
                        self.neighbour[s] = Some(other);
                        self.inbox[s] = Inbox::default();
                        self.got[s] = None;
                    } else {
                        self.lost[s] = true;
                        continue;
                    }
                }
                complete = false;
            }
            if complete {
                break;
            }
            if io.board.stop_requested() {
                return Ok(Some(RobotEnd::Stopped));
            }
            // Tell the neighbours what we still lack, then look once more before sleeping.
            let missing = [LEFT, RIGHT].into_iter().filter(|&s| self.lacks(s, k)).map(wake::bit).fold(0, |a, b| a | b);
            wake::announce_missing(io, missing);
            if [LEFT, RIGHT].into_iter().any(|s| self.lacks(s, k) && self.arrived(io, s)) {
                // Its sender may have read the old mask: do not sleep.
                continue;
            }
            let mut wait_for = io.slice();
            if let Some(p) = &self.paced {
                match p.time_left(io, k) {
                    None => break,
                    Some(left) => wait_for = wait_for.min(left),
                }
                // Not woken (ran out, or a signal): the loop looks at the stop word first.
                if io.wait_once(wait_for)? != Some(true) {
                    continue;
                }
            } else if let Some(end) = io.wait(wait_for)? {
                return Ok(Some(end));
            }
        }
        wake::clear(io);
        if let Some(p) = &self.paced {
            for s in [LEFT, RIGHT] {
                if self.neighbour[s].is_some() {
                    if let Some(latest) = p.use_for(s, k, robot) {
                        self.inbox[s].put(k, Some(latest));
                    }
                }
            }
        }
        Ok(None)
    }

    /// Whether a sample is waiting on side `s` (see `got`).
    fn arrived(&self, io: &Io, s: usize) -> bool {
        match (self.got[s], self.neighbour[s]) {
            (Some(got), Some(nb)) => io.board.slot(nb).published.load(Ordering::Acquire) > got,
            _ => io.port.has_pending(side(s)),
        }
    }

    /// Take every sample waiting on side `s` (neighbour `nb`).
    fn drain(&mut self, io: &mut Io, robot: &mut Robot, s: usize, nb: usize, k: u64) -> Result<(), RobotError> {
        loop {
            let published = match self.got[s] {
                Some(got) => {
                    let published = io.board.slot(nb).published.load(Ordering::Acquire);
                    if published <= got {
                        break;
                    }
                    Some(published)
                }
                None => None,
            };
            let Some(sample) = io.port.receive(side(s))? else { break };
            if let (Some(got), Some(published)) = (&mut self.got[s], published) {
                // A re-sent step (the sender bridged on its other side) is not a new one;
                // a step field beyond the counter is not believed.
                *got = (*got).max((sample.step + 1).min(published));
            }
            if let Some(p) = &mut self.paced {
                p.offer(s, &sample, io.run_id, nb, robot);
                continue;
            }
            let again = sample.flags & flags::REPUBLISHED != 0;
            match sample.validate(io.run_id, nb as u32, k..=k + 1) {
                // A re-sent step we already have (the partner of a bridge may have sent it
                // before and after we subscribed) is taken once.
                Ok(()) | Err(Reject::NonFinite) if again && self.inbox[s].get(sample.step).is_some() => {}
                // A non-finite state is still this step's carrier: the kernel refuses its content.
                Ok(()) | Err(Reject::NonFinite) => {
                    let content = robot.admit(s, &sample);
                    self.inbox[s].put(sample.step, content);
                }
                // A re-sent step we are past is no fault of the sender.
                Err(_) if again => {}
                Err(_) => robot.count_rejected(),
            }
        }
        Ok(())
    }
}
