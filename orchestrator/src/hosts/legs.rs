//! Re-formations (`[[legs]]`) across hosts, the orchestrator's side. A one-host run
//! pauses its chain at each hand-over step k, reads every robot's state on its board,
//! re-plans and rewrites the leaders' replay (`runtime::Swarm::run_scenario`). Across
//! hosts no board holds the whole chain, so the orchestrator does it in steps: every
//! host's budget is k; once every slice completed k, `States` gathers the chain's states
//! (bit-exact f64); the orchestrator re-plans with the one-host rule
//! (`runtime::handover_replay`) and sends the states and its replay's fingerprint to
//! every host (`Handover`: a host of a leader re-plans itself and rewrites its board's
//! replay from k+1, every host checks that its robots' states are the ones sent); only
//! then is the budget raised. The orchestrator keeps the replay it computed: the
//! recording's leader columns (`plan.csv`) show it, as a one-host board's replay does.

use wavechain_agent::integrate::Kinematics;
use wavechain_leader::End;

use super::assign::{AssignedHost, CONTROL_TIMEOUT};
use super::protocol::{replay_fingerprint, Handover, Reply, Request};
use super::HostError;
use super::RunAcrossError;
use crate::runtime::{handover_replay, handovers};
use crate::setup::Setup;

/// The hand-overs still to come, and both leaders' replay over the whole run so far.
pub(super) struct Handovers {
    pending: std::collections::VecDeque<(usize, u64)>,
    steps: u64,
    /// Left and right leader, steps `0..=steps`: leg 0's plan, rewritten from each
    /// hand-over on.
    pub replay: [Vec<Kinematics>; 2],
}

impl Handovers {
    pub fn new(setup: &Setup) -> Handovers {
        Handovers {
            pending: handovers(setup).into(),
            steps: setup.steps,
            replay: [End::Left, End::Right].map(|end| setup.replay(&setup.plan, 0, end, 0..=setup.steps)),
        }
    }

    /// The step the hosts may run to now: the next hand-over step, or the run's last.
    pub fn budget(&self) -> u64 {
        self.pending.front().map_or(self.steps, |&(_, k)| k)
    }

    /// Whether every slice completed the next hand-over step (`steps`: each host's
    /// slowest robot's last completed step).
    pub fn due(&self, steps: &[u64]) -> bool {
        self.pending.front().is_some_and(|&(_, k)| steps.iter().all(|&s| s >= k))
    }

    /// The next hand-over, once [`Handovers::due`]: gather, re-plan, rewrite, go on.
    pub fn hand_over(&mut self, setup: &Setup, hosts: &[AssignedHost], run: &str) -> Result<(), RunAcrossError> {
        let Some((leg, k)) = self.pending.pop_front() else { return Ok(()) };
        let mut positions = Vec::with_capacity(setup.n_agents);
        let mut velocities = Vec::with_capacity(setup.n_agents);
        for h in hosts {
            let bad =
                |reason: String| RunAcrossError::Control(HostError::Malformed { host: h.hello.name.clone(), reason });
            match h.client.call(&Request::States { run: run.to_string(), step: k }, CONTROL_TIMEOUT)? {
                Reply::States(s)
                    if s.slice == h.slice
                        && s.step == k
                        && s.positions.len() == h.slice.len()
                        && s.velocities.len() == h.slice.len() =>
                {
                    positions.extend_from_slice(&s.positions);
                    velocities.extend_from_slice(&s.velocities);
                }
                Reply::States(s) => {
                    return Err(bad(format!(
                        "states of {} at step {} sent for {} at step {k}",
                        s.slice, s.step, h.slice
                    )))
                }
                other => return Err(bad(format!("answer to states: {other:?}"))),
            }
        }
        let replay = handover_replay(setup, leg, &positions, &velocities)?;
        let handover = Request::Handover(Box::new(Handover {
            run: run.to_string(),
            leg,
            step: k,
            positions,
            velocities,
            replay_fingerprint: replay_fingerprint(&replay),
        }));
        for h in hosts {
            h.client.call(&handover, CONTROL_TIMEOUT)?;
        }
        let from = (k + 1) as usize;
        for (mine, new) in self.replay.iter_mut().zip(&replay) {
            mine.truncate(from);
            mine.extend_from_slice(new);
        }
        let to_step = self.budget();
        for h in hosts {
            h.client.call(&Request::Budget { run: run.to_string(), to_step }, CONTROL_TIMEOUT)?;
        }
        tracing::info!("leg {leg}: re-planned across hosts from the chain's state at step {k}");
        Ok(())
    }
}
