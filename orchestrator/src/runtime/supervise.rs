//! Stepping and watching a running chain: the step budget (lockstep, or paced by the
//! wall clock), the supervisor tick (a look at the board every few ms), chaos events,
//! robots that exit before finishing and chains that stop making progress.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use rustix::process::Signal;
use wavechain_agent::board::{status, Board};

use super::children::{describe_exit, proc_state};
use super::{RuntimeError, Swarm};
use crate::faults::ChaosEvent;
use crate::signals;

/// How often the supervisor looks at the board.
const TICK: Duration = Duration::from_millis(5);

/// How long the supervisor waits for a robot it sent SIGSTOP to be seen stopped.
const STOP_SEEN_WITHIN: Duration = Duration::from_millis(100);

impl Swarm {
    /// The chaos schedule with what was fired.
    pub fn chaos(&self) -> &[ChaosEvent] {
        &self.chaos
    }

    /// Allow robots to publish states of steps `< budget` and wake the leaders.
    pub fn grant(&mut self, budget: u64) -> Result<(), RuntimeError> {
        let mut budget = budget.min(self.steps + 1);
        if self.released_at.is_none() {
            self.released_at = Some(Instant::now());
            self.board.header().release_mono_ns.store(Board::mono_ns(), Ordering::Release);
        }
        if self.board.header().paced_ns_per_step > 0 {
            // Paced: the budget follows the wall clock up to what was asked.
            self.paced_target = budget;
            budget = budget.min(self.paced_budget());
        }
        self.board.set_budget(budget);
        let services = self.services.as_mut().ok_or(RuntimeError::Finished)?;
        services.notify(self.local.start)?;
        services.notify(self.local.end - 1)?;
        self.last_progress = (self.progress(), Instant::now());
        Ok(())
    }

    /// Run until every robot has completed step `k` (then they pause there).
    pub fn step_to(&mut self, k: u64) -> Result<(), RuntimeError> {
        self.grant(k + 1)?;
        self.supervise(k.min(self.steps) + 1, &mut |_| {})
    }

    /// Run to the end of the scenario; `progress` gets the chain's step now and then.
    pub fn run_to_end(&mut self, progress: &mut dyn FnMut(u64)) -> Result<(), RuntimeError> {
        self.grant(self.steps + 1)?;
        self.supervise(self.steps + 1, progress)
    }

    /// Paced mode: steps the wall clock allows so far (budget = steps publishable).
    fn paced_budget(&self) -> u64 {
        let ns = self.board.header().paced_ns_per_step.max(1);
        let t0 = self.board.header().release_mono_ns.load(Ordering::Acquire);
        (Board::mono_ns().saturating_sub(t0) / ns + 1).min(self.paced_target)
    }

    /// Fire the chaos events that are due.
    fn fire_chaos(&mut self) {
        let Some(released) = self.released_at else { return };
        let now = released.elapsed().as_secs_f64();
        for i in 0..self.chaos.len() {
            let e = &self.chaos[i];
            if e.fired_at_secs.is_some() || e.at_secs > now {
                continue;
            }
            let (agent, signal) = (e.agent, e.signal);
            let mut step = self.board.slot(agent).progress.load(Ordering::Acquire);
            match self.signal_robot(agent, signal) {
                Err(err) => tracing::warn!("chaos: signal {signal} to robot {agent}: {err}"),
                // The progress a frozen robot holds is the one it has once stopped, not
                // the one read before the signal: it may finish a step or two in between.
                Ok(()) if signal == libc::SIGSTOP => {
                    if self.wait_stopped(agent, STOP_SEEN_WITHIN) {
                        let sent_at = step;
                        step = self.board.slot(agent).progress.load(Ordering::Acquire);
                        tracing::debug!("chaos: robot {agent} stopped at step {step} (at {sent_at} when signalled)");
                    } else {
                        tracing::warn!("chaos: robot {agent} not seen stopped {STOP_SEEN_WITHIN:?} after SIGSTOP");
                    }
                }
                Ok(()) => {}
            }
            self.chaos[i].fired_at_secs = Some(now);
            self.chaos[i].step_at_fire = Some(step);
        }
    }

    /// Watch the chain until its progress reaches `target_progress` (bounded by the step
    /// deadline: a chain that stops making progress is hung).
    pub(super) fn supervise(
        &mut self,
        target_progress: u64,
        progress_cb: &mut dyn FnMut(u64),
    ) -> Result<(), RuntimeError> {
        let mut last_cb = Instant::now();
        loop {
            if self.tick(target_progress)? {
                progress_cb(self.progress().saturating_sub(1));
                return Ok(());
            }
            if last_cb.elapsed() > Duration::from_millis(100) {
                progress_cb(self.progress().saturating_sub(1));
                last_cb = Instant::now();
            }
            std::thread::sleep(TICK);
        }
    }

    /// One look of the supervisor, without waiting: interruption, chaos events due, the
    /// paced budget, exits, the step deadline. `Ok(true)` once the chain's progress reached
    /// `target_progress`. A host daemon calls it between control requests (after
    /// [`Swarm::grant`]); [`Swarm::step_to`] and [`Swarm::run_to_end`] loop over it.
    pub fn tick(&mut self, target_progress: u64) -> Result<bool, RuntimeError> {
        let p = self.progress();
        if p >= target_progress {
            return Ok(true);
        }
        if let Some(signal) = signals::interrupted() {
            return Err(RuntimeError::Interrupted { signal, step: p.saturating_sub(1) });
        }
        self.fire_chaos();
        if self.board.header().paced_ns_per_step > 0 {
            let b = self.paced_budget();
            if b > self.board.budget() {
                self.board.set_budget(b);
                if let Some(services) = self.services.as_mut() {
                    services.notify(self.local.start)?;
                    services.notify(self.local.end - 1)?;
                }
            }
        }
        if self.child_events.pending() {
            self.reap();
            self.handle_exits()?;
        }
        let now = Instant::now();
        // Robots waiting on the budget (paced, or paused) are not stalled.
        let waiting_on_budget = p >= self.board.budget();
        if p != self.last_progress.0 || waiting_on_budget {
            self.last_progress = (p, now);
        } else if now - self.last_progress.1 > self.step_deadline {
            // A stall may be a death whose SIGCHLD we have not seen yet.
            self.reap();
            self.handle_exits()?;
            let hung = self.hung_error((now - self.last_progress.1).as_secs_f64());
            if let RuntimeError::RobotHung { agent, secs, .. } = &hung {
                if let Some(remote) = self.waits_across_cut(*agent) {
                    // Not this robot's stall: its host supervises the remote robot, and the
                    // link's silence is the relay's to judge (`hosts::relay`). The deadline
                    // runs again from now.
                    tracing::info!(
                        "robot {agent} has waited {secs:.1} s for robot {remote} across the cut; its host or the link decides"
                    );
                    self.last_progress = (p, now);
                    self.last_tick = now;
                    return Ok(false);
                }
            }
            match (&hung, self.hold) {
                (RuntimeError::RobotHung { agent, secs, .. }, true) => {
                    // Loss by deadline: make it a real loss, then hold it fixed.
                    let (agent, since) = (*agent, self.last_progress.1);
                    let _ = self.signal_robot(agent, Signal::KILL.as_raw());
                    self.wait_one(agent, Duration::from_secs(5));
                    self.mark_lost(agent, format!("hung (no progress for {secs:.1} s), killed"), since);
                    self.last_progress = (self.progress(), Instant::now());
                }
                _ => return Err(hung),
            }
        }
        self.last_tick = Instant::now();
        Ok(false)
    }

    /// Robots that exited without finishing: under hold they become lost, else the run ends.
    fn handle_exits(&mut self) -> Result<(), RuntimeError> {
        while let Some(e) = self.early_exit() {
            match (&e, self.hold) {
                (RuntimeError::RobotDied { agent, how, .. }, true) => {
                    let (agent, how) = (*agent, how.clone());
                    self.mark_lost(agent, format!("exited ({how})"), self.last_tick);
                }
                _ => return Err(e),
            }
        }
        Ok(())
    }

    /// The first robot that exited without finishing its run, as an error.
    fn early_exit(&self) -> Option<RuntimeError> {
        self.children.iter().enumerate().find_map(|(i, c)| {
            let j = self.local.start + i;
            if self.lost[j] {
                return None;
            }
            let st = c.exit?;
            let slot = self.board.slot(j);
            let finished = slot.status.load(Ordering::Acquire) == status::DONE;
            if finished && st.is_clean() {
                return None;
            }
            Some(RuntimeError::RobotDied {
                agent: j,
                pid: c.pid,
                step: slot.progress.load(Ordering::Acquire).saturating_sub(1),
                how: describe_exit(Some(st)),
            })
        })
    }

    /// On a host's slice: the neighbour across a cut that robot `j` is waiting for, if it
    /// is (the relay playing it on this board has not republished the state `j`'s current
    /// step needs, and it is not lost). Robot j, in `gather(k)` with `progress` k, needs
    /// its neighbours' step-k states, i.e. each one's `published` > k; a neighbour is the
    /// adjacent robot or, once bridged over a lost one, the robot `bridge_to` names.
    fn waits_across_cut(&self, j: usize) -> Option<usize> {
        let me = self.board.slot(j);
        let need = me.progress.load(Ordering::Acquire);
        let neighbour = |side: usize| match me.bridge_to[side].load(Ordering::Acquire) {
            0 if side == 0 => j.checked_sub(1),
            0 => Some(j + 1),
            to => usize::try_from(to - 1).ok(),
        };
        [neighbour(0), neighbour(1)].into_iter().flatten().find(|&r| {
            r < self.n && !self.local.contains(&r) && {
                let slot = self.board.slot(r);
                slot.lost_after.load(Ordering::Acquire) == 0 && slot.published.load(Ordering::Acquire) <= need
            }
        })
    }

    fn hung_error(&self, secs: f64) -> RuntimeError {
        // The robot holding the chain is the least advanced one; among equals prefer a
        // stopped or dead process, then the lowest index.
        let mut best: Option<(u64, bool, usize)> = None;
        for j in self.local.clone().filter(|&j| !self.lost[j]) {
            let p = self.board.slot(j).progress.load(Ordering::Acquire);
            let state = self.child(j).and_then(|c| proc_state(c.pid));
            let odd = !matches!(state, Some('S') | Some('R'));
            let key = (p, !odd, j);
            if best.is_none_or(|b| key < b) {
                best = Some(key);
            }
        }
        let (p, _, j) = best.unwrap_or((0, true, self.local.start));
        let pid = self.child(j).map_or(0, |c| c.pid);
        let state = match proc_state(pid) {
            Some('T') | Some('t') => " (process is stopped)".to_string(),
            Some('Z') => " (process is a zombie)".to_string(),
            Some(c) => format!(" (process state {c})"),
            None => " (process is gone)".to_string(),
        };
        RuntimeError::RobotHung { agent: j, pid, step: p.saturating_sub(1), secs, state }
    }
}

impl Swarm {
    /// After the run ended on a robot's failure (`failed`: the robot the error names):
    /// let the others run on as far as they can and wait, at most `max`, until the chain
    /// is at rest, so that what is read of it next (the recording: every frame all robots
    /// completed; the accounting) depends on the failure and not on how far each robot
    /// happened to be when it was seen. Whether the chain came to rest.
    ///
    /// At rest: every robot neither failed nor lost has finished, waits on the budget, or
    /// has published the step it is on and waits for a neighbour (failed, or at rest
    /// itself) that has not published it. The words are read one robot after another, and
    /// that is enough: a robot between sending a state and storing its `published` word
    /// reads as not at rest itself, and a failed robot's words no longer move.
    pub fn settle_after_failure(&mut self, failed: usize, max: Duration) -> bool {
        let until = Instant::now() + max;
        loop {
            self.reap();
            if self.at_rest(failed) {
                return true;
            }
            if Instant::now() >= until {
                tracing::warn!("the chain did not come to rest within {max:?} of robot {failed}'s failure");
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn at_rest(&self, failed: usize) -> bool {
        let budget = self.board.budget().min(self.steps + 1);
        let dead = |j: usize| {
            j == failed
                || self.child(j).is_some_and(|c| {
                    c.exit.is_some_and(|e| !e.is_clean())
                        || self.board.slot(j).status.load(Ordering::Acquire) == status::DONE
                })
        };
        self.local.clone().filter(|&j| !self.lost[j] && !dead(j)).all(|j| {
            let slot = self.board.slot(j);
            let p = slot.progress.load(Ordering::Acquire);
            if p >= budget {
                return true;
            }
            if slot.published.load(Ordering::Acquire) != p + 1 {
                return false;
            }
            [j.checked_sub(1), (j + 1 < self.n).then_some(j + 1)]
                .into_iter()
                .flatten()
                .filter(|&i| !self.lost[i])
                .any(|i| self.board.slot(i).published.load(Ordering::Acquire) <= p)
        })
    }
}
