//! The reference simulator: all agents of the chain in one loop, one process.
//!
//! It calls the same law, integrator, plan and accounting functions as the robot
//! processes, in the same order per agent, so the multi-process runtime must reproduce
//! its trajectory bit for bit.

use std::time::Instant;

use wavechain_agent::feedback::{absorbing_step, damp_half_step};
use wavechain_agent::integrate::{drift, kick, Kinematics};
use wavechain_agent::law::follower_accel;
use wavechain_agent::metrics::{norm, AgentMetrics};
use wavechain_config::Integrator;
use wavechain_leader::{End, Plan};

use crate::record::Recording;
use crate::setup::Setup;

/// What a run produced.
#[derive(Debug)]
pub struct Outcome {
    pub recording: Recording,
    pub metrics: Vec<AgentMetrics>,
    pub wall_secs: f64,
    /// Steps actually completed (less than `setup.steps` if the run was cut short).
    pub steps_done: u64,
    /// Each leg's error against its own target (simulator only).
    pub legs: Vec<LegError>,
    /// Every robot's state at the last step done.
    pub final_state: Vec<Kinematics>,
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

    /// Whether step `step` is in leg i's window.
    pub fn in_window(&self, i: usize, step: u64) -> bool {
        step >= self.bounds[i][0] && step <= self.bounds[i][1]
    }

    /// Account the chain's positions (agent order) at `step`.
    pub fn observe(&mut self, setup: &Setup, positions: impl Iterator<Item = [f64; 3]> + Clone, step: u64) {
        for (i, leg) in setup.legs.iter().enumerate() {
            let in_window = self.in_window(i, step);
            if !(in_window || step == self.arrive[i]) {
                continue;
            }
            let e = max_error(positions.clone(), &leg.targets);
            if in_window {
                self.errors[i].window_max = self.errors[i].window_max.max(e);
            }
            if step == self.arrive[i] {
                self.errors[i].at_arrival_max = e;
            }
        }
    }
}

/// `max_j |z_j - p_j|`.
pub fn max_error(positions: impl Iterator<Item = [f64; 3]>, targets: &[[f64; 3]]) -> f64 {
    positions.zip(targets).map(|(z, p)| norm(std::array::from_fn(|d| z[d] - p[d]))).fold(0.0f64, f64::max)
}

/// The leaders' source: leg 0's plan is the setup's; later legs' are made at hand-over.
struct Leaders<'a> {
    setup: &'a Setup,
    leg: usize,
    plan: Option<Plan>,
}

impl Leaders<'_> {
    fn sample(&self, end: End, step: u64) -> Kinematics {
        let s = match &self.plan {
            None => self.setup.plan.leader(end, self.setup.t_of(step)),
            Some(p) => p.leader(end, self.setup.leg_time(self.leg, step)),
        };
        Kinematics { position: s.position, velocity: s.velocity, acceleration: s.acceleration }
    }
}

/// Run the chain in-process. `progress` is called now and then with the step reached.
///
/// Legs: at leg i's hand-over step the step-k state `(x_k, v_k)` is complete with the
/// old forcing (the half kick into `v_k` used it); the acceleration the next drift uses
/// is recomputed with the new forcing, and the new plan is made from `(x_k, v_k)`.
/// Post-arrival feedback: see `wavechain_agent::feedback` for the order of operations.
pub fn simulate(setup: &Setup, progress: &mut dyn FnMut(u64)) -> Outcome {
    let started = Instant::now();
    let n = setup.n_agents;
    let mut rec = Recording::new(setup);
    let mut metrics = vec![AgentMetrics::new(); n];
    let mut leg_windows = LegWindows::new(setup);
    let mut leaders = Leaders { setup, leg: 0, plan: None };
    let mut st: Vec<Kinematics> = (0..n)
        .map(|j| Kinematics {
            position: setup.start_position[j],
            velocity: setup.start_velocity[j],
            acceleration: [0.0; 3],
        })
        .collect();
    set_leaders(setup, &mut st, 0);
    compute_accel(setup, &mut st);
    rec.push_leaders(leaders.sample(End::Left, 0), leaders.sample(End::Right, 0));
    observe(setup, &st, &mut metrics, &mut rec, 0);
    leg_windows.observe(setup, st.iter().map(|s| s.position), 0);
    let mut v_half = vec![[0.0; 3]; n];
    let (mut damped, mut spare) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
    let every = (setup.steps / 100).max(1);
    let post = setup.post;
    let mut steps_done = setup.steps;
    for k in 0..setup.steps {
        // plan.csv: the plan the leaders replay at step k+1 (the leg in charge of step k;
        // at a hand-over step the new plan only starts with the next step).
        if setup.records(k + 1) {
            rec.push_leaders(leaders.sample(End::Left, k + 1), leaders.sample(End::Right, k + 1));
        }
        match setup.scenario.integrator {
            Integrator::Verlet => {
                let feedback_on = k >= post.from_step;
                // The absorbing leader steps from the step-k positions (before the drift).
                let absorbed = (feedback_on && post.absorbing).then(|| {
                    absorbing_step(post.c_over_h, setup.dt_secs, &st[n - 1], st[n - 2].position, post.absorb_offset)
                });
                // Drift uses only the agent's own state, so it can update in place.
                for j in 1..n - 1 {
                    (st[j].position, v_half[j]) = drift(&st[j], setup.dt_secs);
                }
                st[0] = leaders.sample(End::Left, k + 1);
                st[n - 1] = absorbed.unwrap_or_else(|| leaders.sample(End::Right, k + 1));
                let leg = setup.leg_at(k);
                let next_leg = setup.leg_at(k + 1);
                let lambda = if feedback_on { post.damping_weight } else { 0.0 };
                // What each robot published with step k+1: followers v_{k+1/2}, leaders v_{k+1}.
                if lambda > 0.0 {
                    // What each robot published with step k+1: followers v_{k+1/2},
                    // leaders v_{k+1}; each further sub-step is one more exchange.
                    damped.copy_from_slice(&v_half);
                    (damped[0], damped[n - 1]) = (st[0].velocity, st[n - 1].velocity);
                    spare.copy_from_slice(&damped);
                    for _ in 0..post.damping_substeps {
                        for j in 1..n - 1 {
                            spare[j] = damp_half_step(lambda, damped[j - 1], damped[j], damped[j + 1]);
                        }
                        std::mem::swap(&mut damped, &mut spare);
                    }
                }
                for j in 1..n - 1 {
                    let vh = if lambda > 0.0 { damped[j] } else { v_half[j] };
                    let (l, me, r) = (st[j - 1].position, st[j].position, st[j + 1].position);
                    let a = follower_accel(setup.gain, l, me, r, setup.legs[leg].forcing[j]);
                    st[j].velocity = kick(vh, a, setup.dt_secs);
                    st[j].acceleration = if next_leg == leg {
                        a
                    } else {
                        follower_accel(setup.gain, l, me, r, setup.legs[next_leg].forcing[j])
                    };
                }
                if next_leg != leg {
                    let pos: Vec<[f64; 3]> = st.iter().map(|s| s.position).collect();
                    let vel: Vec<[f64; 3]> = st.iter().map(|s| s.velocity).collect();
                    match setup.leg_plan(next_leg, &pos, &vel) {
                        Ok(p) => leaders = Leaders { setup, leg: next_leg, plan: Some(p) },
                        Err(e) => {
                            tracing::error!("leg {next_leg}: no plan from the state at step {}: {e}", k + 1);
                            observe(setup, &st, &mut metrics, &mut rec, k + 1);
                            steps_done = k + 1;
                            break;
                        }
                    }
                }
            }
            Integrator::Rk4 => rk4_step(setup, &mut st, k),
        }
        observe(setup, &st, &mut metrics, &mut rec, k + 1);
        leg_windows.observe(setup, st.iter().map(|s| s.position), k + 1);
        if (k + 1) % every == 0 {
            progress(k + 1);
        }
    }
    Outcome {
        recording: rec,
        metrics,
        wall_secs: started.elapsed().as_secs_f64(),
        steps_done,
        legs: leg_windows.errors,
        final_state: st,
    }
}

fn set_leaders(setup: &Setup, st: &mut [Kinematics], step: u64) {
    let t = setup.t_of(step);
    let n = st.len();
    for (j, end) in [(0, End::Left), (n - 1, End::Right)] {
        let s = setup.plan.leader(end, t);
        st[j] = Kinematics { position: s.position, velocity: s.velocity, acceleration: s.acceleration };
    }
}

fn compute_accel(setup: &Setup, st: &mut [Kinematics]) {
    for j in 1..st.len() - 1 {
        st[j].acceleration =
            follower_accel(setup.gain, st[j - 1].position, st[j].position, st[j + 1].position, setup.forcing[j]);
    }
}

fn observe(setup: &Setup, st: &[Kinematics], metrics: &mut [AgentMetrics], rec: &mut Recording, step: u64) {
    // Against the target of the leg in charge (the windows follow the last arrival).
    let targets = &setup.legs[setup.leg_at(step)].targets;
    for (j, (s, m)) in st.iter().zip(metrics.iter_mut()).enumerate() {
        m.observe(&setup.windows, step, s.position, targets[j], s.acceleration);
    }
    if setup.records(step) {
        rec.push(step, st.iter().map(|s| s.position));
    }
}

/// Classical RK4 on the whole chain (simulator only: each stage would need its own
/// neighbour exchange in the multi-process runtime). Leaders follow the plan exactly.
fn rk4_step(setup: &Setup, st: &mut [Kinematics], k: u64) {
    let n = st.len();
    let dt = setup.dt_secs;
    let t0 = setup.t_of(k);
    let leader_at = |t: f64| (setup.plan.leader(End::Left, t).position, setup.plan.leader(End::Right, t).position);
    let accel = |x: &[[f64; 3]], t: f64| -> Vec<[f64; 3]> {
        let (l, r) = leader_at(t);
        (0..n)
            .map(|j| {
                if j == 0 || j + 1 == n {
                    return [0.0; 3];
                }
                let left = if j == 1 { l } else { x[j - 1] };
                let right = if j + 2 == n { r } else { x[j + 1] };
                follower_accel(setup.gain, left, x[j], right, setup.forcing[j])
            })
            .collect()
    };
    let x0: Vec<[f64; 3]> = st.iter().map(|s| s.position).collect();
    let v0: Vec<[f64; 3]> = st.iter().map(|s| s.velocity).collect();
    let axpy = |a: &[[f64; 3]], b: &[[f64; 3]], h: f64| -> Vec<[f64; 3]> {
        a.iter().zip(b).map(|(p, q)| std::array::from_fn(|i| p[i] + h * q[i])).collect()
    };
    let a1 = accel(&x0, t0);
    let (x2, v2) = (axpy(&x0, &v0, dt / 2.0), axpy(&v0, &a1, dt / 2.0));
    let a2 = accel(&x2, t0 + dt / 2.0);
    let (x3, v3) = (axpy(&x0, &v2, dt / 2.0), axpy(&v0, &a2, dt / 2.0));
    let a3 = accel(&x3, t0 + dt / 2.0);
    let (x4, v4) = (axpy(&x0, &v3, dt), axpy(&v0, &a3, dt));
    let a4 = accel(&x4, t0 + dt);
    for j in 1..n - 1 {
        for i in 0..3 {
            st[j].position[i] = x0[j][i] + dt / 6.0 * (v0[j][i] + 2.0 * v2[j][i] + 2.0 * v3[j][i] + v4[j][i]);
            st[j].velocity[i] = v0[j][i] + dt / 6.0 * (a1[j][i] + 2.0 * a2[j][i] + 2.0 * a3[j][i] + a4[j][i]);
        }
    }
    set_leaders(setup, st, k + 1);
    compute_accel(setup, st);
}
