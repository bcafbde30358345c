//! Re-formation in the runtime (`[[legs]]`): the chain pauses at each hand-over step,
//! the next leg's plan is made from the robots' states on the board (the simulator's
//! `Setup::leg_plan`), and the leaders' replay is rewritten for the steps after it.

use wavechain_leader::End;

use super::{RuntimeError, Swarm};
use crate::setup::Setup;

impl Swarm {
    /// Run a scenario to its end, re-planning at each re-formation hand-over: the chain
    /// pauses at the hand-over step, the next leg's plan is made from the robots' states
    /// there (as the simulator does), the leaders' replay is rewritten, and the run goes on.
    pub fn run_scenario(&mut self, setup: &Setup, progress: &mut dyn FnMut(u64)) -> Result<(), RuntimeError> {
        for i in 1..setup.legs.len() {
            let k = setup.legs[i].handover_step;
            if k > self.steps {
                break;
            }
            self.grant(k + 1)?;
            self.supervise(k + 1, progress)?;
            let states = self.states();
            let pos: Vec<[f64; 3]> = states.iter().map(|s| s.position).collect();
            let vel: Vec<[f64; 3]> = states.iter().map(|s| s.velocity).collect();
            let plan = setup.leg_plan(i, &pos, &vel).map_err(|e| RuntimeError::Replan {
                leg: i,
                step: k,
                reason: e.to_string(),
            })?;
            for (side, end) in [(0, End::Left), (1, End::Right)] {
                let entries = setup.replay(&plan, i, end, k + 1..=self.steps);
                self.board.write_replay(side, k + 1, &entries);
            }
            tracing::info!("leg {i}: re-planned from the chain's state at step {k}");
        }
        self.run_to_end(progress)
    }
}
