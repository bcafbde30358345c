//! The RK4 reference integrator of the chain (`integrator = "rk4"`): the paper's law on
//! every follower, the leaders on their plan, no faults, no legs, no post-arrival
//! feedback (the scenario's checks refuse them with RK4).

use std::time::Instant;

use wavechain_agent::integrate::Kinematics;
use wavechain_agent::law;
use wavechain_agent::metrics::AgentMetrics;
use wavechain_agent::robot::{Counters, LEFT, RIGHT};
use wavechain_leader::End;

use super::{leader_state, Ended, LegWindows, Outcome};
use crate::record::Recording;
use crate::setup::Setup;

/// The RK4 simulator (no faults, no legs, no post-arrival feedback).
pub(super) fn simulate_rk4(setup: &Setup, progress: &mut dyn FnMut(u64)) -> Outcome {
    let started = Instant::now();
    let n = setup.n_agents;
    let mut rec = Recording::new(setup);
    let mut metrics = vec![AgentMetrics::new(); n];
    let mut leg_windows = LegWindows::new(setup);
    let mut st: Vec<Kinematics> = (0..n)
        .map(|j| Kinematics {
            position: setup.start_position[j],
            velocity: setup.start_velocity[j],
            acceleration: [0.0; 3],
        })
        .collect();
    set_leaders(setup, &mut st, 0);
    compute_accel(setup, &mut st);
    rec.push_leaders(leader_state(setup, LEFT, 0), leader_state(setup, RIGHT, 0));
    observe(setup, &st, &mut metrics, &mut rec, 0);
    leg_windows.observe(setup, st.iter().map(|s| s.position), 0, None);
    let every = (setup.steps / 100).max(1);
    for k in 0..setup.steps {
        rk4_step(setup, &mut st, k);
        if setup.records(k + 1) {
            rec.push_leaders(leader_state(setup, LEFT, k + 1), leader_state(setup, RIGHT, k + 1));
        }
        observe(setup, &st, &mut metrics, &mut rec, k + 1);
        leg_windows.observe(setup, st.iter().map(|s| s.position), k + 1, None);
        if (k + 1) % every == 0 {
            progress(k + 1);
        }
    }
    Outcome {
        recording: rec,
        metrics,
        wall_secs: started.elapsed().as_secs_f64(),
        // RK4 evaluates the plan at every stage, inside its steps.
        plan_table_secs: 0.0,
        steps_done: setup.steps,
        legs: leg_windows.errors,
        final_state: st,
        counters: vec![Counters::default(); n],
        lost: Vec::new(),
        losses: Vec::new(),
        ended: Ended::Completed,
    }
}

fn set_leaders(setup: &Setup, st: &mut [Kinematics], step: u64) {
    let n = st.len();
    st[0] = leader_state(setup, LEFT, step);
    st[n - 1] = leader_state(setup, RIGHT, step);
}

fn accel(setup: &Setup, left: [f64; 3], me: [f64; 3], right: [f64; 3], f: [f64; 3]) -> [f64; 3] {
    law::paper(setup.gain, left.into(), me.into(), right.into(), f.into()).into()
}

fn compute_accel(setup: &Setup, st: &mut [Kinematics]) {
    for j in 1..st.len() - 1 {
        st[j].acceleration = accel(setup, st[j - 1].position, st[j].position, st[j + 1].position, setup.forcing[j]);
    }
}

fn observe(setup: &Setup, st: &[Kinematics], metrics: &mut [AgentMetrics], rec: &mut Recording, step: u64) {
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
                accel(setup, left, x[j], right, setup.forcing[j])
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
