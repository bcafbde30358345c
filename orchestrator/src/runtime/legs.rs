//! Re-formation in the runtime (`[[legs]]`): the chain pauses at each hand-over step,
//! the next leg's plan is made from the robots' states on the board (the simulator's
//! `Setup::leg_plan`), and the leaders' replay is rewritten for the steps after it.
//!
//! The re-plan rule (which legs hand over within the run, and the states -> plan ->
//! replay entries step) has one copy here: a one-host run ([`Swarm::run_scenario`]) and a
//! chain across hosts (`hosts::legs`, the orchestrator, and `hosts::slice`, each host
//! with a leader) both call [`handovers`] and [`handover_replay`], so both write the
//! same bits on their boards.

use wavechain_agent::integrate::Kinematics;
use wavechain_leader::End;

use super::{RuntimeError, Swarm};
use crate::setup::Setup;

/// The hand-overs within the run, in order: `(leg, step)` for every leg `i >= 1` whose
/// hand-over step `k` the run reaches (the chain pauses once step `k` is complete).
pub fn handovers(setup: &Setup) -> Vec<(usize, u64)> {
    (1..setup.legs.len()).map(|i| (i, setup.legs[i].handover_step)).take_while(|&(_, k)| k <= setup.steps).collect()
}

/// Both leaders' replay entries (left, right) for steps `k+1..=steps` of leg `leg`, from
/// the whole chain's positions and velocities at its hand-over step `k` (robot order).
pub fn handover_replay(
    setup: &Setup,
    leg: usize,
    positions: &[[f64; 3]],
    velocities: &[[f64; 3]],
) -> Result<[Vec<Kinematics>; 2], RuntimeError> {
    let k = setup.legs[leg].handover_step;
    let plan = setup.leg_plan(leg, positions, velocities).map_err(|e| RuntimeError::Replan {
        leg,
        step: k,
        reason: e.to_string(),
    })?;
    Ok([End::Left, End::Right].map(|end| setup.replay(&plan, leg, end, k + 1..=setup.steps)))
}

impl Swarm {
    /// Run a scenario to its end, re-planning at each re-formation hand-over: the chain
    /// pauses at the hand-over step, the next leg's plan is made from the robots' states
    /// there (as the simulator does), the leaders' replay is rewritten, and the run goes on.
    pub fn run_scenario(&mut self, setup: &Setup, progress: &mut dyn FnMut(u64)) -> Result<(), RuntimeError> {
        for (i, k) in handovers(setup) {
            self.grant(k + 1)?;
            self.supervise(k + 1, progress)?;
            let states = self.states();
            let pos: Vec<[f64; 3]> = states.iter().map(|s| s.position).collect();
            let vel: Vec<[f64; 3]> = states.iter().map(|s| s.velocity).collect();
            let replay = handover_replay(setup, i, &pos, &vel)?;
            self.write_replay_from(k + 1, &replay);
            tracing::info!("leg {i}: re-planned from the chain's state at step {k}");
        }
        self.run_to_end(progress)
    }

    /// Rewrites both leaders' replay on the board from `from_step` on (left, right). Only
    /// while the chain is paused before `from_step`: a leader reads its entry of a step
    /// only once the budget lets it compute that step.
    pub fn write_replay_from(&self, from_step: u64, replay: &[Vec<Kinematics>; 2]) {
        for (side, entries) in replay.iter().enumerate() {
            self.board.write_replay(side, from_step, entries);
        }
    }
}
