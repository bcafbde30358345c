//! Velocity Verlet (kick-drift-kick), split at the one point where a follower needs its
//! neighbours' new positions: `drift` before the exchange, `kick` after it.
//!
//! A follower holds `(x_k, v_k, a_k)`. It drifts to `x_{k+1}` and a half-step velocity,
//! publishes `x_{k+1}`, receives its neighbours' `x_{k+1}`, evaluates the law for
//! `a_{k+1}`, and kicks to `v_{k+1}`. Symplectic, one force evaluation a step, stable for
//! Courant number `c dt / h <= 1`.

/// A follower's state at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematics {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub acceleration: [f64; 3],
}

/// First half: `v_{k+1/2} = v_k + dt/2 a_k`, `x_{k+1} = x_k + dt v_{k+1/2}`.
/// Returns `(x_{k+1}, v_{k+1/2})`.
#[inline]
pub fn drift(s: &Kinematics, dt_secs: f64) -> ([f64; 3], [f64; 3]) {
    let half = 0.5 * dt_secs;
    let v_half: [f64; 3] = std::array::from_fn(|i| s.velocity[i] + half * s.acceleration[i]);
    let x: [f64; 3] = std::array::from_fn(|i| s.position[i] + dt_secs * v_half[i]);
    (x, v_half)
}

/// Second half: `v_{k+1} = v_{k+1/2} + dt/2 a_{k+1}`.
#[inline]
pub fn kick(v_half: [f64; 3], a_next: [f64; 3], dt_secs: f64) -> [f64; 3] {
    let half = 0.5 * dt_secs;
    std::array::from_fn(|i| v_half[i] + half * a_next[i])
}
