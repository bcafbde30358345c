//! The reference simulator: all agents of the chain in one loop, one process.
//!
//! It calls the same law, integrator, plan and accounting functions as the robot
//! processes, in the same order per agent, so the multi-process runtime must reproduce
//! its trajectory bit for bit.

use std::time::Instant;

use wavechain_agent::integrate::{drift, kick, Kinematics};
use wavechain_agent::law::follower_accel;
use wavechain_agent::metrics::AgentMetrics;
use wavechain_config::Integrator;
use wavechain_leader::End;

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
}

/// Run the chain in-process. `progress` is called now and then with the step reached.
pub fn simulate(setup: &Setup, progress: &mut dyn FnMut(u64)) -> Outcome {
    let started = Instant::now();
    let n = setup.n_agents;
    let mut rec = Recording::new(setup);
    let mut metrics = vec![AgentMetrics::new(); n];
    let mut st: Vec<Kinematics> = (0..n)
        .map(|j| Kinematics {
            position: setup.start_position[j],
            velocity: setup.start_velocity[j],
            acceleration: [0.0; 3],
        })
        .collect();
    set_leaders(setup, &mut st, 0);
    compute_accel(setup, &mut st);
    observe(setup, &st, &mut metrics, &mut rec, 0);
    let mut v_half = vec![[0.0; 3]; n];
    let every = (setup.steps / 100).max(1);
    for k in 0..setup.steps {
        match setup.scenario.integrator {
            Integrator::Verlet => {
                // Drift uses only the agent's own state, so it can update in place.
                for j in 1..n - 1 {
                    (st[j].position, v_half[j]) = drift(&st[j], setup.dt_secs);
                }
                set_leaders(setup, &mut st, k + 1);
                for j in 1..n - 1 {
                    let a = follower_accel(
                        setup.gain,
                        st[j - 1].position,
                        st[j].position,
                        st[j + 1].position,
                        setup.forcing[j],
                    );
                    st[j].acceleration = a;
                    st[j].velocity = kick(v_half[j], a, setup.dt_secs);
                }
            }
            Integrator::Rk4 => rk4_step(setup, &mut st, k),
        }
        observe(setup, &st, &mut metrics, &mut rec, k + 1);
        if (k + 1) % every == 0 {
            progress(k + 1);
        }
    }
    Outcome { recording: rec, metrics, wall_secs: started.elapsed().as_secs_f64(), steps_done: setup.steps }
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
    for (j, (s, m)) in st.iter().zip(metrics.iter_mut()).enumerate() {
        m.observe(&setup.windows, step, s.position, setup.targets[j], s.acceleration);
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
