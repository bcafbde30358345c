//! The reference simulator: all robots of the chain in one loop, one process.
//!
//! Each robot is a [`Robot`], the kernel every robot process runs too: the simulator
//! hands each one its neighbours' messages of the step, as the transport would, so the
//! multi-process runtime reproduces its trajectory bit for bit. Step-exact faults
//! ([`simulate_with_faults`]) run here the same way, with the loss policy applied as the
//! orchestrator does (hold, bridge, or end the run).

use std::time::Instant;

use wavechain_agent::fault::FaultRecord;
use wavechain_agent::feedback::Settings;
use wavechain_agent::integrate::Kinematics;
use wavechain_agent::law;
use wavechain_agent::message::AgentState;
use wavechain_agent::metrics::{error_sq, AgentMetrics};
use wavechain_agent::protocol::layout::LegParams;
use wavechain_agent::robot::{Counters, Robot, RobotParams, Role, LEFT, RIGHT};
use wavechain_agent::Vec3;
use wavechain_config::{Integrator, NeighborLoss};
use wavechain_leader::{End, Plan};

use crate::record::Recording;
use crate::setup::Setup;

mod nominal;
mod rk4;
pub mod wide;

/// What a run produced.
#[derive(Debug)]
pub struct Outcome {
    pub recording: Recording,
    pub metrics: Vec<AgentMetrics>,
    pub wall_secs: f64,
    /// Of `wall_secs`, the time spent tabulating the leaders' plans (once for the run,
    /// again from each hand-over): the work the runtime does before its robots start, in
    /// its launch. `wall_secs - plan_table_secs` is the stepping alone.
    pub plan_table_secs: f64,
    /// Steps actually completed (less than `setup.steps` if the run was cut short).
    pub steps_done: u64,
    /// Each leg's error against its own target (simulator only).
    pub legs: Vec<LegError>,
    /// Every robot's state at the last step done.
    pub final_state: Vec<Kinematics>,
    /// Per robot: what it counted of its neighbours' samples.
    pub counters: Vec<Counters>,
    /// Robots lost to a crash fault, in the order they were lost.
    pub lost: Vec<usize>,
    /// Each loss, as the orchestrator's detection reports it (`faults.json`).
    pub losses: Vec<Loss>,
    /// How the run ended.
    pub ended: Ended,
}

/// How a simulated run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ended {
    /// Every step ran.
    Completed,
    /// A robot crashed under `on_neighbor_loss = "abort"` after publishing step `step`:
    /// the run ends there, the frames of the steps before it kept (the runtime's
    /// recording of the same abort).
    Aborted { agent: usize, step: u64 },
    /// The run could not go on (steps done and frames kept up to where it stopped).
    Failed(SimError),
}

impl Ended {
    pub fn is_completed(&self) -> bool {
        *self == Ended::Completed
    }
}

/// Why a simulated run could not go on: what the runtime fails with in the same case.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("law {law}: robot {agent}'s law could not be built: {reason}")]
    Law { law: String, agent: usize, reason: String },
    #[error("leg {leg}: no plan from the chain's state at step {step}: {reason}")]
    Replan { leg: usize, step: u64, reason: String },
    #[error("integrator = \"rk4\" {0}")]
    Rk4(String),
}

/// A robot lost during the run (a crash fault under `hold` or `bridge`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Loss {
    pub agent: usize,
    /// Its last published step (its crash step).
    pub last_published_step: u64,
    /// The two robots linked around it under `bridge`.
    pub bridged: Option<[usize; 2]>,
}

/// One leg's error against its own target: at its arrival, and over
/// `[T_i, T_i + 2/c]` cut at the next hand-over (a single instant if the next leg takes
/// over at the arrival).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LegError {
    pub t_arrive_secs: f64,
    pub at_arrival_max: f64,
    pub window_max: f64,
    pub window_end_secs: f64,
}

/// Per-leg accounting: steps `[first, last]` of each leg's window, the arrival step.
/// The one copy of that rule: the report reads its per-leg figures with it too.
pub struct LegWindows {
    pub arrive: Vec<u64>,
    pub bounds: Vec<[u64; 2]>,
    pub errors: Vec<LegError>,
}

impl LegWindows {
    pub fn new(setup: &Setup) -> LegWindows {
        let dt = setup.dt_secs;
        let cross = 2.0 / setup.scenario.wave_speed;
        let (mut arrive, mut bounds, mut errors) = (Vec::new(), Vec::new(), Vec::new());
        for (i, leg) in setup.legs.iter().enumerate() {
            let next = setup.legs.get(i + 1).map_or(u64::MAX, |l| l.handover_step);
            let lo = wavechain_config::first_step_at(leg.t_arrive_secs, dt);
            let hi = (((leg.t_arrive_secs + cross) / dt + 1e-9).floor() as u64).min(next).min(setup.steps);
            arrive.push((leg.t_arrive_secs / dt).round() as u64);
            bounds.push([lo, hi]);
            errors.push(LegError {
                t_arrive_secs: leg.t_arrive_secs,
                at_arrival_max: f64::NAN,
                window_max: 0.0,
                window_end_secs: setup.t_of(hi),
            });
        }
        LegWindows { arrive, bounds, errors }
    }

    /// Each leg's error from the frames of `rec` (the recorded steps in a leg's window
    /// or at its arrival; a served run's `summary.json` `legs`).
    pub fn of_recording(setup: &Setup, rec: &crate::record::Recording) -> Vec<LegError> {
        let mut w = LegWindows::new(setup);
        let n = rec.n_agents;
        for (f, &step) in rec.steps.iter().enumerate() {
            if w.wants(step) {
                w.observe(setup, rec.positions[f * n..(f + 1) * n].iter().copied(), step, None);
            }
        }
        w.errors
    }

    /// Whether step `step` falls in some leg's window or is its arrival.
    fn wants(&self, step: u64) -> bool {
        (0..self.arrive.len()).any(|i| self.in_window(i, step) || step == self.arrive[i])
    }

    /// Whether step `step` is in leg i's window.
    pub fn in_window(&self, i: usize, step: u64) -> bool {
        step >= self.bounds[i][0] && step <= self.bounds[i][1]
    }

    /// Account the chain's positions (agent order) at `step`. `known`: `(leg, e)`, the
    /// chain's largest error at `step` against that leg's targets if the caller has it
    /// already ([`max_error`]'s bits: the nominal chain's accounting computes it), taken
    /// instead of computing it again.
    pub fn observe(
        &mut self,
        setup: &Setup,
        positions: impl Iterator<Item = [f64; 3]> + Clone,
        step: u64,
        known: Option<(usize, f64)>,
    ) {
        for (i, leg) in setup.legs.iter().enumerate() {
            let in_window = self.in_window(i, step);
            if !(in_window || step == self.arrive[i]) {
                continue;
            }
            let e = match known {
                Some((l, e)) if l == i => e,
                _ => max_error(positions.clone(), &leg.targets),
            };
            if in_window {
                self.errors[i].window_max = self.errors[i].window_max.max(e);
            }
            if step == self.arrive[i] {
                self.errors[i].at_arrival_max = e;
            }
        }
    }
}

/// `max_j |z_j - p_j|`, as the root of `max_j |z_j - p_j|^2`: one square root a call
/// instead of one an agent (the leg windows ask it at every step inside them), and the
/// same bits as the max over the norms, as for [`PeakSq`](wavechain_agent::metrics::PeakSq):
/// the square root is monotone and correctly rounded, `max` ignores NaNs alike, and
/// `sqrt(0) = 0` is the fold's start.
pub fn max_error(positions: impl Iterator<Item = [f64; 3]>, targets: &[[f64; 3]]) -> f64 {
    positions.zip(targets).map(|(z, p)| error_sq(z, *p)).fold(0.0f64, f64::max).sqrt()
}

/// The leaders' replay, tabulated once per plan as the runtime tabulates it on the board
/// (`Setup::replay`): leg 0's for the whole run, rewritten from each hand-over on.
struct Leaders {
    table: [Vec<Kinematics>; 2],
}

impl Leaders {
    fn new(setup: &Setup) -> Leaders {
        Leaders { table: [End::Left, End::Right].map(|end| setup.replay(&setup.plan, 0, end, 0..=setup.steps)) }
    }

    /// Leg `leg`'s plan takes over after step `k`.
    fn hand_over(&mut self, setup: &Setup, leg: usize, plan: &Plan, k: u64) {
        for (side, end) in [(LEFT, End::Left), (RIGHT, End::Right)] {
            let tail = setup.replay(plan, leg, end, k + 1..=setup.steps);
            let from = (k + 1) as usize;
            self.table[side].truncate(from);
            self.table[side].extend(tail);
        }
    }

    #[inline]
    fn sample(&self, side: usize, step: u64) -> Kinematics {
        self.table[side][step as usize]
    }
}

/// Run the chain in-process, without faults (the nominal chain). `progress` is called
/// now and then with the step reached.
pub fn simulate(setup: &Setup, progress: &mut dyn FnMut(u64)) -> Outcome {
    simulate_with_faults(setup, &[], progress)
}

/// Run the chain in-process with these step-exact fault records (as the orchestrator
/// puts them on the run board, `crate::faults::records`).
///
/// Legs: at leg i's hand-over step the step-k state `(x_k, v_k)` is complete with the
/// old forcing (the half kick into `v_k` used it); the acceleration the next drift uses
/// is the new forcing's (the kernel's leg switch), and the new plan is made from
/// `(x_k, v_k)`. Post-arrival feedback: see `wavechain_agent::feedback` for the order of
/// operations; more than one damping sub-step exchanges velocities once more per sub-step.
///
/// A crashed robot publishes its crash step and stops. Under `hold` its neighbours hold
/// its last valid state from its next step on; under `bridge` the two robots around a
/// lost follower link to each other at that step; under `abort` the run ends before the
/// crash step. As in the runtime's recording, a lost robot stays at its last recorded
/// position and keeps the accounting of its last recorded frame.
///
/// Two ways of stepping, the same numbers: a run [`nominal::Nominal`] covers (see
/// [`nominal::law_for`]: no faults, the reference law, at most one damping sub-step)
/// steps the chain as arrays through the kernel's own functions; every other run, and a
/// nominal run in which a robot publishes a state its neighbours would refuse (not
/// finite, not plausible), steps one [`Robot`] per agent with their messages
/// ([`Chain`]), the latter from step 0 again.
pub fn simulate_with_faults(setup: &Setup, faults: &[FaultRecord], progress: &mut dyn FnMut(u64)) -> Outcome {
    if setup.scenario.integrator == Integrator::Rk4 {
        // The scenario's checks refuse both; a caller with its own records is told too.
        if !faults.is_empty() {
            return failed(setup, SimError::Rk4("runs no faults: they act on the robots' Verlet steps".into()));
        }
        if setup.law.kind != law::REFERENCE {
            let why = format!("steps the paper's law only, not law `{}`", setup.law.kind);
            return failed(setup, SimError::Rk4(why));
        }
        return rk4::simulate_rk4(setup, progress);
    }
    let started = Instant::now();
    // A run started again reports only the steps past those it reached.
    let mut reached = 0;
    let mut progress = |k: u64| {
        if k > reached {
            reached = k;
            progress(k);
        }
    };
    if let Some(law) = nominal::law_for(setup, faults) {
        let (outcome, diverged) = run(setup, nominal::Nominal::new(setup, law), started, &mut progress);
        match diverged {
            None => return outcome,
            Some(k) => tracing::debug!("step {k}: a robot publishes an unusable state; the chain of robots runs"),
        }
    }
    match Chain::new(setup, faults) {
        Ok(chain) => run(setup, chain, started, &mut progress).0,
        Err(e) => failed(setup, e),
    }
}

/// A run that did not start: no step, no frame.
fn failed(setup: &Setup, e: SimError) -> Outcome {
    let n = setup.n_agents;
    Outcome {
        recording: Recording::new(setup),
        metrics: vec![AgentMetrics::new(); n],
        wall_secs: 0.0,
        plan_table_secs: 0.0,
        steps_done: 0,
        legs: LegWindows::new(setup).errors,
        final_state: Vec::new(),
        counters: vec![Counters::default(); n],
        lost: Vec::new(),
        losses: Vec::new(),
        ended: Ended::Failed(e),
    }
}

/// What a step of a [`Stepper`] leads to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Flow {
    /// Step done.
    Go,
    /// The run ends before this step: this robot published it and crashed, under `abort`.
    Abort(usize),
    /// The stepper does not cover what happened at this step (its results stop here).
    Diverged,
}

/// A way of stepping the chain: the robots of [`Chain`], or the arrays of
/// [`nominal::Nominal`].
trait Stepper {
    /// Step k (every robot publishes, receives and completes it).
    fn step(&mut self, k: u64, leaders: &Leaders) -> Flow;
    /// Keep step k's frame if it is recorded.
    fn observe(&mut self, setup: &Setup, rec: &mut Recording, k: u64);
    /// Every robot's state at the last step done, in agent order.
    fn states(&self) -> impl Iterator<Item = Kinematics> + Clone + '_;
    /// `(leg, e)`: the chain's largest error at the last step done against that leg's
    /// targets, if the stepper's accounting computed it (see [`LegWindows::observe`]).
    fn largest_error(&self) -> Option<(usize, f64)> {
        None
    }
    /// The accounting, per-robot counters and the robots lost, in their order.
    fn into_parts(self) -> (Vec<AgentMetrics>, Vec<Counters>, Vec<Loss>);
}

/// The run's outer loop around a stepper: recording, leg windows, progress, hand-overs.
/// The second value is the step a stepper did not cover, if any.
fn run(
    setup: &Setup,
    mut chain: impl Stepper,
    started: Instant,
    progress: &mut dyn FnMut(u64),
) -> (Outcome, Option<u64>) {
    let mut rec = Recording::new(setup);
    let mut leg_windows = LegWindows::new(setup);
    let tabulating = Instant::now();
    let mut leaders = Leaders::new(setup);
    let mut plan_table_secs = tabulating.elapsed().as_secs_f64();
    let every = (setup.steps / 100).max(1);
    let mut steps_done = setup.steps;
    let mut diverged = None;
    let mut ended = Ended::Completed;
    for k in 0..=setup.steps {
        match chain.step(k, &leaders) {
            Flow::Go => {}
            Flow::Abort(agent) => {
                // The runtime ends the run on the death; what every robot completed stays.
                steps_done = k.saturating_sub(1);
                ended = Ended::Aborted { agent, step: k };
                break;
            }
            Flow::Diverged => {
                diverged = Some(k);
                break;
            }
        }
        chain.observe(setup, &mut rec, k);
        // plan.csv: the plan the leaders replayed at step k (at a hand-over step the new
        // plan only starts with the next step).
        if setup.records(k) {
            rec.push_leaders(leaders.sample(LEFT, k), leaders.sample(RIGHT, k));
        }
        let handover = k > 0 && setup.leg_at(k) != setup.leg_at(k - 1);
        if leg_windows.wants(k) {
            leg_windows.observe(setup, chain.states().map(|s| s.position), k, chain.largest_error());
        }
        if k > 0 && k % every == 0 {
            progress(k);
        }
        // A leg takes over at step k: its plan starts from the chain's state at k.
        if handover {
            let pos: Vec<[f64; 3]> = chain.states().map(|s| s.position).collect();
            let vel: Vec<[f64; 3]> = chain.states().map(|s| s.velocity).collect();
            let leg = setup.leg_at(k);
            match setup.leg_plan(leg, &pos, &vel) {
                Ok(p) => {
                    let tabulating = Instant::now();
                    leaders.hand_over(setup, leg, &p, k);
                    plan_table_secs += tabulating.elapsed().as_secs_f64();
                }
                Err(e) => {
                    // As the runtime: the run fails here, what was recorded is kept.
                    steps_done = k;
                    ended = Ended::Failed(SimError::Replan { leg, step: k, reason: e.to_string() });
                    break;
                }
            }
        }
    }
    let final_state = chain.states().collect();
    let (metrics, counters, losses) = chain.into_parts();
    let outcome = Outcome {
        recording: rec,
        metrics,
        wall_secs: started.elapsed().as_secs_f64(),
        plan_table_secs,
        steps_done,
        legs: leg_windows.errors,
        final_state,
        counters,
        lost: losses.iter().map(|l| l.agent).collect(),
        losses,
        ended,
    };
    (outcome, diverged)
}

impl Stepper for Chain {
    fn step(&mut self, k: u64, leaders: &Leaders) -> Flow {
        let crashed = self.publish(k, leaders);
        if let (Some(&first), NeighborLoss::Abort) = (crashed.first(), self.loss) {
            return Flow::Abort(first);
        }
        self.complete(k, &crashed);
        self.lose(k, &crashed, self.loss == NeighborLoss::Bridge);
        Flow::Go
    }

    fn observe(&mut self, setup: &Setup, rec: &mut Recording, k: u64) {
        Chain::observe(self, setup, rec, k);
    }

    fn states(&self) -> impl Iterator<Item = Kinematics> + Clone + '_ {
        self.robots.iter().map(Robot::state)
    }

    fn into_parts(self) -> (Vec<AgentMetrics>, Vec<Counters>, Vec<Loss>) {
        let metrics = self.board_metrics();
        (metrics, self.robots.iter().map(Robot::counters).collect(), self.losses)
    }
}

/// The robots of the chain and their links, as the transport and the orchestrator keep them.
struct Chain {
    robots: Vec<Robot>,
    /// Who is on each side of each robot (changes when bridged).
    links: Vec<[Option<usize>; 2]>,
    /// Step k's messages (`None`: the robot is gone).
    msgs: Vec<Option<AgentState>>,
    alive: Vec<bool>,
    /// The robots lost, in the order they were lost.
    losses: Vec<Loss>,
    /// What the run does when a robot is lost.
    loss: NeighborLoss,
    /// Per robot: position and accounting of its last recorded frame.
    recorded: Vec<Option<([f64; 3], AgentMetrics)>>,
    substeps: u32,
    /// Half-step velocities under damping sub-steps (scratch).
    v: Vec<Vec3>,
    /// Which robots complete the current step (scratch).
    live: Vec<bool>,
}

impl Chain {
    fn new(setup: &Setup, faults: &[FaultRecord]) -> Result<Chain, SimError> {
        let n = setup.n_agents;
        let bridge = law::bridge_forcings(setup.gain, &setup.targets);
        let post = setup.post;
        let robots = (0..n)
            .map(|j| {
                let params = RobotParams {
                    run_id: 0,
                    index: j,
                    n_agents: n,
                    dt_secs: setup.dt_secs,
                    gain: setup.gain,
                    windows: setup.windows,
                    start: match Role::of(j, n) {
                        Role::Leader { side } => leader_state(setup, side, 0),
                        Role::Follower => Kinematics {
                            position: setup.start_position[j],
                            velocity: setup.start_velocity[j],
                            acceleration: [0.0; 3],
                        },
                    },
                    legs: setup
                        .legs
                        .iter()
                        .map(|l| (l.handover_step, LegParams { forcing: l.forcing[j], target: l.targets[j] }))
                        .collect(),
                    bridge_forcing: bridge[j],
                    feedback: Settings {
                        from_step: post.from_step,
                        damping_weight: post.damping_weight,
                        absorbing: post.absorbing,
                        c_over_h: post.c_over_h,
                        absorb_offset: post.absorb_offset,
                    },
                    faults: faults.iter().filter(|f| f.agent as usize == j).copied().collect(),
                };
                // The law was built with this same context when the setup was made; a
                // factory that fails now fails the run (never another law in its place).
                let cx = params.law_context();
                let law = law::registry().build(&setup.law, &cx).map_err(|reason| SimError::Law {
                    law: setup.law.to_text(),
                    agent: j,
                    reason,
                })?;
                Ok(Robot::with_law(params, law))
            })
            .collect::<Result<Vec<Robot>, SimError>>()?;
        Ok(Chain {
            robots,
            links: (0..n).map(|j| [j.checked_sub(1), (j + 1 < n).then_some(j + 1)]).collect(),
            msgs: vec![None; n],
            alive: vec![true; n],
            losses: Vec::new(),
            loss: setup.scenario.on_neighbor_loss,
            recorded: vec![None; n],
            substeps: if post.damping_weight > 0.0 { post.damping_substeps.max(1) } else { 1 },
            v: vec![Vec3::zeros(); n],
            live: Vec::with_capacity(n),
        })
    }

    /// Every live robot publishes step k. Returns the robots that crash after it.
    fn publish(&mut self, k: u64, leaders: &Leaders) -> Vec<usize> {
        let mut crashed = Vec::new();
        for (j, robot) in self.robots.iter_mut().enumerate() {
            if !self.alive[j] {
                self.msgs[j] = None;
                continue;
            }
            let side = match robot.role() {
                Role::Leader { side } => side,
                Role::Follower => LEFT,
            };
            let p = robot.outgoing(k, || leaders.sample(side, k));
            self.msgs[j] = Some(p.msg);
            if p.crash_after {
                crashed.push(j);
            }
        }
        crashed
    }

    /// What robot j receives of its neighbour on `side` at step k (admitted by it).
    #[inline(always)]
    fn heard(robot: &mut Robot, msgs: &[Option<AgentState>], link: Option<usize>, side: usize) -> Option<usize> {
        let i = link?;
        let m = msgs[i].as_ref()?;
        robot.admits(side, m).then_some(i)
    }

    /// Robot j's two neighbours' admitted messages of this step, by index into `msgs`.
    #[inline]
    fn hear(&mut self, j: usize) -> [Option<usize>; 2] {
        let (robot, links) = (&mut self.robots[j], self.links[j]);
        let left = Self::heard(robot, &self.msgs, links[LEFT], LEFT);
        [left, Self::heard(robot, &self.msgs, links[RIGHT], RIGHT)]
    }

    /// Every live robot that did not just crash completes step k.
    fn complete(&mut self, k: u64, crashed: &[usize]) {
        let n = self.robots.len();
        let mut live = std::mem::take(&mut self.live);
        live.clear();
        live.extend((0..n).map(|j| self.alive[j] && !crashed.contains(&j)));
        if self.substeps <= 1 {
            for j in (0..n).filter(|&j| live[j]) {
                let [l, r] = self.hear(j);
                let msg = |i: Option<usize>| i.and_then(|i| self.msgs[i].as_ref());
                self.robots[j].complete(k, msg(l), msg(r));
            }
            self.live = live;
            return;
        }
        // Damping sub-steps (simulator only): measure, damp s times, then kick.
        for j in (0..n).filter(|&j| live[j]) {
            let [l, r] = self.hear(j);
            let msg = |i: Option<usize>| i.and_then(|i| self.msgs[i].as_ref());
            self.robots[j].sense(k, msg(l), msg(r));
            self.v[j] = match self.robots[j].role() {
                Role::Follower => self.robots[j].half_step_velocity(),
                Role::Leader { .. } => self.robots[j].state().velocity.into(),
            };
        }
        let mut spare = self.v.clone();
        for _ in 1..self.substeps {
            for j in (0..n).filter(|&j| live[j]) {
                if self.robots[j].role() == Role::Follower {
                    let nb = |s: usize| self.links[j][s].filter(|&i| live[i]).map_or(self.v[j], |i| self.v[i]);
                    spare[j] = self.robots[j].damp_again(nb(LEFT), self.v[j], nb(RIGHT));
                }
            }
            std::mem::swap(&mut self.v, &mut spare);
        }
        for j in (0..n).filter(|&j| live[j]) {
            let vh = (self.robots[j].role() == Role::Follower).then_some(self.v[j]);
            self.robots[j].finish(k, vh);
        }
        self.live = live;
    }

    /// Robots that crashed at step k are lost from the next one on.
    fn lose(&mut self, k: u64, crashed: &[usize], bridge: bool) {
        let n = self.robots.len();
        for &j in crashed {
            self.alive[j] = false;
            let mut bridged = None;
            // As the orchestrator decides: bridge a single lost follower whose
            // neighbours are alive and not bridged yet; otherwise hold it.
            let (l, r) = (j.checked_sub(1), (j + 1 < n).then_some(j + 1));
            if let (true, Some(l), Some(r)) = (bridge, l, r) {
                let unbridged = self.links[l][RIGHT] == Some(j) && self.links[r][LEFT] == Some(j);
                if self.alive[l] && self.alive[r] && unbridged && !self.losses.iter().any(|x| x.agent == l) {
                    self.links[l][RIGHT] = Some(r);
                    self.links[r][LEFT] = Some(l);
                    self.robots[l].bridge(RIGHT, r);
                    self.robots[r].bridge(LEFT, l);
                    bridged = Some([l, r]);
                }
            }
            self.losses.push(Loss { agent: j, last_published_step: k, bridged });
        }
    }

    fn observe(&mut self, setup: &Setup, rec: &mut Recording, k: u64) {
        if !setup.records(k) {
            return;
        }
        for (j, robot) in self.robots.iter().enumerate() {
            if self.alive[j] {
                self.recorded[j] = Some((robot.state().position, *robot.metrics()));
            }
        }
        rec.push(k, self.recorded.iter().map(|r| r.map_or([0.0; 3], |r| r.0)));
    }

    /// The accounting as the runtime's board holds it: a live robot's final one, a lost
    /// robot's as of its last recorded frame.
    fn board_metrics(&self) -> Vec<AgentMetrics> {
        (0..self.robots.len())
            .map(|j| {
                if self.alive[j] {
                    *self.robots[j].metrics()
                } else {
                    self.recorded[j].map_or_else(AgentMetrics::new, |r| r.1)
                }
            })
            .collect()
    }
}

/// A leader's plan state at `step` (leg 0's plan).
fn leader_state(setup: &Setup, side: usize, step: u64) -> Kinematics {
    let end = if side == LEFT { End::Left } else { End::Right };
    let s = setup.plan.leader(end, setup.t_of(step));
    Kinematics { position: s.position, velocity: s.velocity, acceleration: s.acceleration }
}

#[cfg(test)]
mod tests {
    use wavechain_config::{load, Source};

    use super::*;

    fn setup(overrides: &[(&str, &str)], faults: &[&str]) -> Setup {
        let mut o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        for f in faults {
            o.push(("fault[]".into(), wavechain_config::fault_flag_to_toml(f).unwrap_or_else(|e| panic!("{f}: {e}"))));
        }
        let source = Source { preset: Some("circle".into()), file: None, overrides: o };
        Setup::new(load(&source).unwrap_or_else(|e| panic!("{e}"))).unwrap_or_else(|e| panic!("{e}"))
    }

    const SHORT: &[(&str, &str)] = &[("agents", "12"), ("duration_secs", "2.5"), ("record_stride", "1")];

    fn with_faults(s: &Setup) -> Outcome {
        simulate_with_faults(s, &crate::faults::records(&s.scenario), &mut |_| {})
    }

    #[test]
    fn a_crash_under_abort_ends_the_run_before_its_step() {
        let s = setup(SHORT, &["crash:agent=5,at_step=40"]);
        let o = with_faults(&s);
        assert_eq!(o.ended, Ended::Aborted { agent: 5, step: 40 });
        assert_eq!(o.steps_done, 39);
        assert_eq!(o.recording.steps.last(), Some(&39), "the frames of the steps before the crash, no more");
        assert!(o.losses.is_empty(), "an abort loses no robot: it ends the run");
    }

    #[test]
    fn a_crash_under_hold_and_bridge_is_reported_as_a_loss() {
        for (policy, bridged) in [("hold", None), ("bridge", Some([4, 6]))] {
            let mut o = SHORT.to_vec();
            o.push(("on_neighbor_loss", policy));
            let out = with_faults(&setup(&o, &["crash:agent=5,at_step=40"]));
            assert_eq!(out.ended, Ended::Completed, "{policy}");
            assert_eq!(out.losses, vec![Loss { agent: 5, last_published_step: 40, bridged }], "{policy}");
            assert_eq!(out.lost, vec![5]);
        }
    }

    #[test]
    fn a_law_that_cannot_be_built_fails_the_run_instead_of_another_law() {
        let mut s = setup(SHORT, &["drop:agent=3,p=0.2"]);
        // Past `Setup::new`'s own check, as a factory that fails only for a robot would.
        s.law = law::LawSpec::new("paper", vec![("gain".into(), 2.0)]);
        for faults in [crate::faults::records(&s.scenario), Vec::new()] {
            let o = simulate_with_faults(&s, &faults, &mut |_| {});
            match &o.ended {
                Ended::Failed(SimError::Law { agent: 0, reason, .. }) => {
                    assert!(reason.contains("law.gain"), "{reason}")
                }
                e => panic!("{e:?}"),
            }
            assert_eq!(o.recording.frames(), 0);
        }
    }

    #[test]
    fn rk4_runs_no_fault_records_and_no_other_law() {
        let s = setup(&[("agents", "12"), ("duration_secs", "2.5"), ("integrator", "rk4")], &[]);
        assert!(simulate(&s, &mut |_| {}).ended.is_completed());
        let drop = setup(SHORT, &["drop:agent=3,p=0.2"]);
        let o = simulate_with_faults(&s, &crate::faults::records(&drop.scenario), &mut |_| {});
        assert!(matches!(o.ended, Ended::Failed(SimError::Rk4(_))), "{:?}", o.ended);
        let mut other = setup(&[("agents", "12"), ("duration_secs", "2.5"), ("integrator", "rk4")], &[]);
        other.law = law::LawSpec::new("saturated", vec![("a_max".into(), 20.0)]);
        let o = simulate(&other, &mut |_| {});
        assert!(matches!(o.ended, Ended::Failed(SimError::Rk4(_))), "{:?}", o.ended);
    }
}
