//! Everything a run needs, computed once from a validated scenario: the plan, the
//! sampled targets, each follower's forcing, the start state, the step and the windows.
//! The simulator and the multi-process runtime both start from a `Setup`.

use wavechain_agent::integrate::Kinematics;
use wavechain_agent::law::{self, LawContext, LawSpec};
use wavechain_agent::metrics::Windows;
use wavechain_config::{first_step_at, LegSpec, Refine, Scenario, TargetSpec};
use wavechain_leader::plan::x_of;
use wavechain_leader::refine::{self, RefineError};
use wavechain_leader::{handover, scenario as plan_of, End, Plan, PlanError};

/// What the run's law is built with: the post-arrival damping (as the robots get it).
pub fn law_context(post: &PostArrival, n_agents: usize, dt_secs: f64) -> LawContext {
    LawContext {
        damping: wavechain_agent::feedback::Damping { lambda: post.damping_weight, from_step: post.from_step },
        n_agents,
        dt_secs,
    }
}

/// Why no plan could be made.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error("refine = \"discrete\": {0}")]
    Refine(#[from] RefineError),
    #[error("key `law.kind`: {0}")]
    Law(String),
}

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
    /// The error windows, after the last arrival time.
    pub windows: Windows,
    /// The manoeuvres in order: leg 0 is `target` with `plan`; the others (`[[legs]]`)
    /// are planned at their hand-over step from the chain's state there.
    pub legs: Vec<Leg>,
    /// The post-arrival feedback, as the robots apply it.
    pub post: PostArrival,
    /// The followers' law (`[law]`), known to this binary's registry
    /// (`wavechain_agent::law::registry`) and buildable with this run's context.
    pub law: LawSpec,
}

/// One manoeuvre of a scenario.
#[derive(Debug, Clone)]
pub struct Leg {
    /// The step at which this leg takes over (0 for leg 0): from it on the followers use
    /// this leg's forcing and the leaders this leg's plan, on the clock
    /// `(k - handover_step) dt`.
    pub handover_step: u64,
    /// Absolute arrival time.
    pub t_arrive_secs: f64,
    /// `p_j` of this leg's target.
    pub targets: Vec<[f64; 3]>,
    /// `f_j` of this leg's target (zero for the leaders).
    pub forcing: Vec<[f64; 3]>,
}

/// The post-arrival feedback (`[post_arrival]`), see `wavechain_agent::feedback`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PostArrival {
    /// First step with `k dt >= T` (T the last arrival): the laws act from this step on.
    pub from_step: u64,
    /// The follower damping's weight lambda per sub-step (0 = off).
    pub damping_weight: f64,
    /// Relaxation sub-steps per step (the first uses the step's exchange, each further
    /// one a velocity exchange of its own).
    pub damping_substeps: u32,
    /// Whether the right leader absorbs.
    pub absorbing: bool,
    /// `c/h = c (N-1)`, the absorbing leader's gain.
    pub c_over_h: f64,
    /// `p_{N-1} - p_{N-2}` of the last target: the absorbing leader's own target offset.
    pub absorb_offset: [f64; 3],
}

impl Setup {
    pub fn new(scenario: Scenario) -> Result<Setup, SetupError> {
        let plan = plan_of::plan(&scenario)?;
        let n = scenario.agents;
        let gain = law::gain(scenario.wave_speed, n);
        let targets = plan.target_points(n);
        let forcing = law::chain_forcing(gain, &targets);
        let (start_position, start_velocity) = plan.start_state(n);
        let dt_secs = scenario.dt_secs();
        let plan = refined(&scenario, plan, &start_position, &start_velocity)?;
        let mut legs = vec![Leg {
            handover_step: 0,
            t_arrive_secs: scenario.t_arrive_secs,
            targets: targets.clone(),
            forcing: forcing.clone(),
        }];
        for leg in &scenario.legs {
            let start = leg.t_start_secs.unwrap_or(legs.last().map_or(0.0, |l: &Leg| l.t_arrive_secs));
            legs.push(leg_of(&scenario, gain, leg, first_step_at(start, dt_secs)));
        }
        let last = legs.last().map_or(&targets, |l| &l.targets);
        let pa = &scenario.post_arrival;
        let substeps = pa.substeps(scenario.h(), dt_secs);
        let post = PostArrival {
            from_step: first_step_at(scenario.t_final_secs(), dt_secs),
            damping_weight: wavechain_agent::feedback::damping_weight(pa.damping, n, dt_secs / substeps as f64),
            damping_substeps: substeps,
            absorbing: pa.absorbing_leader,
            c_over_h: scenario.wave_speed * (n as f64 - 1.0),
            absorb_offset: std::array::from_fn(|i| last[n - 1][i] - last[n - 2][i]),
        };
        let law = LawSpec::new(&scenario.law.kind, scenario.law.params.iter().map(|(k, v)| (k.clone(), *v)).collect());
        let cx = law_context(&post, n, dt_secs);
        law::registry().build(&law, &cx).map_err(SetupError::Law)?;
        Ok(Setup {
            law,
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
            windows: Windows::new(scenario.t_final_secs(), scenario.wave_speed, dt_secs),
            legs,
            post,
            plan,
            scenario,
        })
    }

    /// The leg in charge at `step` (the last one whose hand-over step is at or before it).
    pub fn leg_at(&self, step: u64) -> usize {
        self.legs.iter().rposition(|l| l.handover_step <= step).unwrap_or(0)
    }

    /// The plan of leg `i >= 1`, from the chain's state at its hand-over step (agent
    /// order: positions, and the full-step velocities `v_k`).
    /// With `refine = "discrete"` the leg's plan is refined from that state.
    pub fn leg_plan(&self, i: usize, positions: &[[f64; 3]], velocities: &[[f64; 3]]) -> Result<Plan, SetupError> {
        let s = &self.scenario;
        let leg = &self.legs[i];
        let duration = leg.t_arrive_secs - self.t_of(leg.handover_step);
        let target = plan_of::shaped(&s.legs[i - 1].target, s);
        let plan = handover::leg_plan(
            s.wave_speed,
            duration,
            plan_of::method(s),
            plan_of::step(s),
            target,
            positions,
            velocities,
        )?;
        refined(s, plan, positions, velocities)
    }

    /// Add a leg at the end (a served run's accepted target, `crate::serve`): `spec` goes
    /// into the scenario's `[[legs]]` as it would be written there, so that
    /// `Setup::new(scenario)` makes the same legs (the simulator's replay of a served
    /// run). `spec.t_start_secs` must give `handover_step`.
    pub fn push_leg(&mut self, spec: LegSpec, handover_step: u64) -> &Leg {
        let leg = leg_of(&self.scenario, self.gain, &spec, handover_step);
        self.scenario.legs.push(spec);
        self.legs.push(leg);
        &self.legs[self.legs.len() - 1]
    }

    /// The plan a leg to `target` taking over at `handover_step` and arriving at
    /// `t_arrive_secs` (absolute) would have from the chain state `(positions,
    /// velocities)`, not refined (a served target's check: refining changes no verdict).
    pub fn trial_plan(
        &self,
        target: &TargetSpec,
        handover_step: u64,
        t_arrive_secs: f64,
        positions: &[[f64; 3]],
        velocities: &[[f64; 3]],
    ) -> Result<Plan, PlanError> {
        let s = &self.scenario;
        handover::leg_plan(
            s.wave_speed,
            t_arrive_secs - self.t_of(handover_step),
            plan_of::method(s),
            plan_of::step(s),
            plan_of::shaped(target, s),
            positions,
            velocities,
        )
    }

    /// Leader `end`'s replay table over `steps` from `plan`, the plan of leg `leg` (leg 0:
    /// the setup's own plan, on the run's clock; a later leg on its own clock). The one
    /// copy of the tabulation: the runtime writes these entries on the board and the
    /// simulator steps its leaders from them, so both replay the same bits.
    pub fn replay(&self, plan: &Plan, leg: usize, end: End, steps: std::ops::RangeInclusive<u64>) -> Vec<Kinematics> {
        steps
            .map(|k| {
                let t = if leg == 0 { self.t_of(k) } else { self.leg_time(leg, k) };
                let s = plan.leader(end, t);
                Kinematics { position: s.position, velocity: s.velocity, acceleration: s.acceleration }
            })
            .collect()
    }

    /// A leg's own clock at `step`: `(step - handover_step) dt`.
    #[inline]
    pub fn leg_time(&self, i: usize, step: u64) -> f64 {
        (step - self.legs[i].handover_step) as f64 * self.dt_secs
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

/// A leg of `scenario` to `spec`'s target, taking over at `handover_step`: each robot's
/// target point and forcing (they do not depend on the chain's state).
fn leg_of(scenario: &Scenario, gain: f64, spec: &LegSpec, handover_step: u64) -> Leg {
    let n = scenario.agents;
    let curve = plan_of::shaped(&spec.target, scenario);
    let p: Vec<[f64; 3]> = (0..n).map(|j| curve.point(x_of(j, n))).collect();
    Leg { handover_step, t_arrive_secs: spec.t_arrive_secs, forcing: law::chain_forcing(gain, &p), targets: p }
}

/// The plan as the scenario's `refine` wants it, for a chain starting from `(positions,
/// velocities)`.
fn refined(s: &Scenario, plan: Plan, positions: &[[f64; 3]], velocities: &[[f64; 3]]) -> Result<Plan, SetupError> {
    match s.refine() {
        Refine::None => Ok(plan),
        Refine::Discrete => {
            let chain = refine::Chain { n_agents: s.agents, dt_secs: s.dt_secs() };
            Ok(refine::refine(plan, chain, positions, velocities, &refine::Options::default())?)
        }
    }
}
