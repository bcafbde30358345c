//! Velocity Verlet (kick-drift-kick), split at the one point where a follower needs its
//! neighbours' new positions: `drift` before the exchange, `kick` after it.
//!
//! A follower holds `(x_k, v_k, a_k)`. It drifts to `x_{k+1}` and a half-step velocity,
//! publishes `x_{k+1}`, receives its neighbours' `x_{k+1}`, evaluates the law for
//! `a_{k+1}`, and kicks to `v_{k+1}`. Symplectic, one force evaluation a step, stable for
//! Courant number `c dt / h <= 1`.

pub use crate::protocol::layout::Kinematics;
use crate::Vec3;

/// A robot's state at one step, as the kernel computes with it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    pub x: Vec3,
    pub v: Vec3,
    pub a: Vec3,
}

impl From<Kinematics> for State {
    #[inline]
    fn from(k: Kinematics) -> State {
        State { x: k.position.into(), v: k.velocity.into(), a: k.acceleration.into() }
    }
}

impl From<State> for Kinematics {
    #[inline]
    fn from(s: State) -> Kinematics {
        Kinematics { position: s.x.into(), velocity: s.v.into(), acceleration: s.a.into() }
    }
}

/// First half: `v_{k+1/2} = v_k + dt/2 a_k`, `x_{k+1} = x_k + dt v_{k+1/2}`.
/// Returns `(x_{k+1}, v_{k+1/2})`.
#[inline]
pub fn drift(s: &State, dt_secs: f64) -> (Vec3, Vec3) {
    let v_half = s.v + 0.5 * dt_secs * s.a;
    (s.x + dt_secs * v_half, v_half)
}

/// Second half: `v_{k+1} = v_{k+1/2} + dt/2 a_{k+1}`.
#[inline]
pub fn kick(v_half: Vec3, a_next: Vec3, dt_secs: f64) -> Vec3 {
    v_half + 0.5 * dt_secs * a_next
}
