//! Feedback after the last arrival (math note, section 8), as pure per-robot functions.
//! The robot kernel (`crate::robot`) calls them, for the simulator and the robot
//! processes alike; the damping acts through the law's half-step velocity
//! ([`crate::law::FollowerLaw::half_step_velocity`], [`Damping`]).
//!
//! Both laws are on from the **switch step** `k_T`, the first step with `k dt >= T`
//! (T the last arrival time; `wavechain_config::first_step_at`).
//!
//! ## Follower damping: a local split update, sub-stepped
//!
//! The law is `a_j += (beta/h^2) ((v_{j+1} - v_j) - (v_j - v_{j-1}))`. Explicitly it
//! needs `dt < h^2/(2 beta)`, far below the chain's Courant step at large N, and an
//! implicit step needs a global tridiagonal solve. Instead the damping is split off the
//! Verlet step and applied to the **half-step velocity**, between the drift and the kick:
//!
//! ```text
//! drift:    v_{k+1/2} = v_k + dt/2 a_k,  x_{k+1} = x_k + dt v_{k+1/2}    (own state)
//! publish:  x_{k+1} and the UNDAMPED v_{k+1/2}; receive the neighbours' (the one exchange)
//! damp:     s times (if k >= k_T):  v <- v + lambda ((vL + vR)/2 - v)
//!           (sub-step 1 with the velocities of the step's message; sub-step m > 1 needs
//!           the neighbours' velocities after their sub-step m-1: one more exchange each)
//! kick:     a_{k+1} = law(x's) + f_j,  v_{k+1} = v + dt/2 a_{k+1}
//! ```
//!
//! with `vL`, `vR` the neighbours' velocities (leaders: their step-k+1 velocity, fixed
//! over the sub-steps), `s` = `post_arrival.damping_substeps` (default
//! `wavechain_config::auto_substeps`) and `lambda = (1 - exp(-4 beta (dt/s) / h^2)) / 2`
//! ([`damping_weight`] of `dt/s`). What follows is for s = 1; per sub-step likewise,
//! and the highest mode's factor over the step is `exp(-4 beta dt/h^2)` for every s. Per Fourier mode
//! `theta` this multiplies the half-step velocity by `g = 1 - 2 lambda sin^2(theta/2)`:
//! consistent with the law for small `beta dt/h^2` (`lambda ~ 2 beta dt/h^2`), exact for
//! the highest mode (`g = exp(-4 beta dt/h^2)`), and never negative. The split step is
//! stable iff `lambda <= 1 - nu^2` (nu = c dt/h): for every beta when `nu <= 1/sqrt(2)`
//! (the default nu = 0.5 included); above that the scenario check refuses betas past
//! `wavechain_config::max_stable_damping` (the same bound for every s). The price of one
//! exchange a step (s = 1): for `beta dt/h^2 >> 1` the low modes are damped as with
//! `beta_eff = lambda h^2/(2 dt) <= h^2/(4 dt)` ([`effective_damping`]), not beta:
//! information moves one robot a sub-step. Sub-steps buy back beta at one exchange each.
//!
//! What the message must carry: a follower publishes, with `x_{k+1}`, its undamped
//! half-step velocity `v_{k+1/2}` (what `AgentState.velocity` already carries); a leader
//! its own velocity at step k+1 (the plan's, or the absorbing leader's, below).
//!
//! ## Absorbing right leader
//!
//! From step `k_T` on, the right leader (agent N-1) moves with
//! `u_k = -(c/h) ((x_{N-1,k} - x_{N-2,k}) - d)`, `d = p_{N-1} - p_{N-2}` its own target
//! offset (handed to it by the orchestrator), `x_{k+1} = x_k + dt u_k`. It needs its
//! neighbour's step-k position only (the exchange it does anyway), and publishes
//! `u_k` as its velocity at step k+1 ([`absorbing_step`]).

use crate::integrate::State;
use crate::sensed::Sensed;
use crate::Vec3;

/// The post-arrival feedback a run's robots apply (on the board as the header's words).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The switch step `k_T` (u64::MAX: never).
    pub from_step: u64,
    /// The damping weight lambda per sub-step (0: off).
    pub damping_weight: f64,
    /// Whether the right leader absorbs.
    pub absorbing: bool,
    /// The absorbing leader's gain `c/h = c (N-1)`.
    pub c_over_h: f64,
    /// `p_{N-1} - p_{N-2}` of the last target: the absorbing leader's own target offset.
    pub absorb_offset: [f64; 3],
}

impl Default for Settings {
    fn default() -> Self {
        Settings { from_step: u64::MAX, damping_weight: 0.0, absorbing: false, c_over_h: 0.0, absorb_offset: [0.0; 3] }
    }
}

/// Follower damping as a law's half-step velocity feedback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    /// The weight lambda (0: off).
    pub lambda: f64,
    /// The switch step `k_T`: the half-step velocity into `v_k` is damped when
    /// `k - 1 >= k_T`.
    pub from_step: u64,
}

impl Damping {
    /// One sub-step of the damping on `s.v_half`, from the neighbours' published
    /// velocities (a neighbour whose content was lost this step counts as moving with
    /// the robot itself: it adds no damping).
    #[inline]
    pub fn apply(&self, s: &Sensed) -> Vec3 {
        if self.lambda > 0.0 && s.step > self.from_step {
            let vel = |v: Option<Vec3>| v.unwrap_or(s.v_half);
            damp_half_step(self.lambda, vel(s.left.velocity), s.v_half, vel(s.right.velocity))
        } else {
            s.v_half
        }
    }
}

/// The damping's per-step weight `lambda = (1 - exp(-4 beta dt / h^2)) / 2` in `[0, 1/2)`;
/// 0 when beta is 0. `h = 1/(N-1)`.
pub fn damping_weight(beta: f64, n_agents: usize, dt_secs: f64) -> f64 {
    if beta <= 0.0 {
        return 0.0;
    }
    let h = 1.0 / (n_agents as f64 - 1.0);
    let x = -4.0 * beta * dt_secs / (h * h);
    // -expm1(x)/2 = (1 - e^x)/2 without cancellation for small beta.
    -x.exp_m1() / 2.0
}

/// The damping the low modes actually see, `s lambda h^2 / (2 dt)` with s sub-steps:
/// beta while `beta dt/(s h^2)` is small, at most `s h^2/(4 dt)`.
pub fn effective_damping(beta: f64, n_agents: usize, dt_secs: f64, substeps: u32) -> f64 {
    let h = 1.0 / (n_agents as f64 - 1.0);
    let s = f64::from(substeps.max(1));
    s * damping_weight(beta, n_agents, dt_secs / s) * h * h / (2.0 * dt_secs)
}

/// The damped half-step velocity: `v + lambda ((left + right)/2 - v)`, per dimension.
/// `left`, `right`: the neighbours' published (undamped) velocities; `me`: the robot's
/// own undamped half-step velocity.
#[inline]
pub fn damp_half_step(lambda: f64, left: Vec3, me: Vec3, right: Vec3) -> Vec3 {
    me + lambda * (0.5 * (left + right) - me)
}

/// The absorbing leader's velocity `-(c/h) ((me - left) - offset)`, per dimension.
/// `c_over_h = c (N-1)`; `offset = p_{N-1} - p_{N-2}`.
#[inline]
pub fn absorbing_velocity(c_over_h: f64, left: Vec3, me: Vec3, offset: Vec3) -> Vec3 {
    -(c_over_h * ((me - left) - offset))
}

/// One step of the absorbing leader from its step-k state and its neighbour's step-k
/// position: position `x_k + dt u_k`, velocity `u_k`, acceleration `(u_k - v_k)/dt`.
#[inline]
pub fn absorbing_step(c_over_h: f64, dt_secs: f64, me: &State, left: Vec3, offset: Vec3) -> State {
    let u = absorbing_velocity(c_over_h, left, me.x, offset);
    State { x: me.x + dt_secs * u, v: u, a: (u - me.v) / dt_secs }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_is_consistent_and_bounded() {
        let (n, dt) = (101, 1e-4);
        let h2 = 1e-4;
        let small = damping_weight(1e-6, n, dt);
        assert!((small - 2.0 * 1e-6 * dt / h2).abs() < 1e-10, "{small}");
        assert!(damping_weight(1e9, n, dt) <= 0.5);
        assert_eq!(damping_weight(0.0, n, dt), 0.0);
        assert!((effective_damping(1e-6, n, dt, 1) - 1e-6).abs() < 1e-10);
        assert!(effective_damping(1.0, n, dt, 1) < 0.25 && effective_damping(1.0, n, dt, 64) > 0.96);
    }

    #[test]
    fn rigid_motion_is_not_damped() {
        let v = Vec3::new(0.3, -1.0, 2.0);
        assert_eq!(damp_half_step(0.4, v, v, v), v);
        let at_rest =
            absorbing_velocity(10.0, Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.5, 0.5, 0.0), Vec3::new(0.5, 0.5, 0.0));
        assert!(at_rest.iter().all(|u| u.abs() < 1e-12));
    }
}
