//! Everything a run needs, computed once from a validated scenario: the plan, the
//! sampled targets, each follower's forcing, the start state, the step and the windows.
//! The simulator and the multi-process runtime both start from a `Setup`.

use wavechain_agent::law;
use wavechain_agent::metrics::Windows;
use wavechain_config::Scenario;
use wavechain_leader::{scenario as plan_of, Plan, PlanError};

#[derive(Debug)]
pub struct Setup {
    pub scenario: Scenario,
    pub plan: Plan,
    pub n_agents: usize,
    pub dims: usize,
    pub dt_secs: f64,
    pub steps: u64,
    pub record_stride: u64,
    /// `K = (c/h)^2`.
    pub gain: f64,
    /// `p_j`.
    pub targets: Vec<[f64; 3]>,
    /// `f_j` (zero for the leaders).
    pub forcing: Vec<[f64; 3]>,
    pub start_position: Vec<[f64; 3]>,
    pub start_velocity: Vec<[f64; 3]>,
    pub windows: Windows,
}

impl Setup {
    pub fn new(scenario: Scenario) -> Result<Setup, PlanError> {
        let plan = plan_of::plan(&scenario)?;
        let n = scenario.agents;
        let gain = law::gain(scenario.wave_speed, n);
        let targets = plan.target_points(n);
        let forcing = law::chain_forcing(gain, &targets);
        let (start_position, start_velocity) = plan.start_state(n);
        let dt_secs = scenario.dt_secs();
        Ok(Setup {
            n_agents: n,
            dims: scenario.dims(),
            dt_secs,
            steps: scenario.steps(),
            record_stride: scenario.record_stride(),
            gain,
            targets,
            forcing,
            start_position,
            start_velocity,
            windows: Windows::new(scenario.t_arrive_secs, scenario.wave_speed, dt_secs),
            plan,
            scenario,
        })
    }

    /// Time of step k. Every mode uses this one expression, so times agree bit for bit.
    #[inline]
    pub fn t_of(&self, step: u64) -> f64 {
        step as f64 * self.dt_secs
    }

    /// Whether step k is recorded (every `record_stride` steps, and the last one).
    #[inline]
    pub fn records(&self, step: u64) -> bool {
        step.is_multiple_of(self.record_stride) || step == self.steps
    }

    /// The recorded steps, in order.
    pub fn recorded_steps(&self) -> Vec<u64> {
        (0..=self.steps).filter(|k| self.records(*k)).collect()
    }
}
