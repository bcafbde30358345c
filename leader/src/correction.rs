//! What a refined plan carries: the smooth correction of each leader's path and the
//! report of the refinement that made it (`refine` computes both, `plan::Plan` holds and
//! evaluates them). Below both, so the plan needs nothing of the refinement itself.

use std::f64::consts::PI;

use crate::jet::{const3, mul3, Jet, Jet3};

/// A smooth correction of one leader's path:
/// `sum_m c_m sin^4(pi t/t_s) sin(m pi t/t_s)` for `0 < t < t_s`, zero elsewhere. It
/// vanishes with its first three derivatives at both ends, so the corrected plan keeps
/// the continuum plan's rest conditions and a continuous acceleration (and jerk).
#[derive(Debug, Clone, PartialEq)]
pub struct Correction {
    /// `t_s`: the correction is zero from here on (and before 0).
    pub settle_secs: f64,
    /// `c_m` per space dimension, `m = 1 ..= len`.
    pub coefficients: Vec<[f64; 3]>,
}

impl Correction {
    /// The correction and its two time derivatives at `t_secs`, per dimension.
    pub fn eval(&self, t_secs: f64) -> Jet3 {
        let ts = self.settle_secs;
        if !(t_secs > 0.0 && t_secs < ts) {
            return const3([0.0; 3]);
        }
        let g = PI / ts;
        let x = g * t_secs;
        let mut sum = [Jet::ZERO; 3];
        for ((i, c), (s, co)) in self.coefficients.iter().enumerate().zip(Harmonics::new(x)) {
            let b = harmonic_jet((i + 1) as f64, g, s, co);
            for d in 0..3 {
                sum[d] = sum[d] + b * c[d];
            }
        }
        mul3(sum, window(g, x))
    }
}

/// `sin^4(x)` with `x = g t`, on jets in t.
pub(crate) fn window(g: f64, x: f64) -> Jet {
    Jet::new(x, g, 0.0).sin().powi(4)
}

/// `(sin(m x), cos(m x))` for `m = 1, 2, ...` by the rotation recurrence: one `sin_cos`
/// for all of them (the plan is evaluated, and the basis tabled, at every step with up to
/// 300 harmonics per leader). The rounding grows about linearly in m, like that of the
/// argument `m x` itself: below 1e-13 for m <= 300.
pub(crate) struct Harmonics {
    step: (f64, f64),
    next: (f64, f64),
}

impl Harmonics {
    pub(crate) fn new(x: f64) -> Harmonics {
        let step = x.sin_cos();
        Harmonics { step, next: step }
    }
}

impl Iterator for Harmonics {
    type Item = (f64, f64);
    fn next(&mut self) -> Option<(f64, f64)> {
        let (s, c) = self.next;
        let (s1, c1) = self.step;
        self.next = (s * c1 + c * s1, c * c1 - s * s1);
        Some((s, c))
    }
}

/// `sin(m x)` with `x = g t`, on jets in t, from `(sin(m x), cos(m x))`.
pub(crate) fn harmonic_jet(m: f64, g: f64, s: f64, c: f64) -> Jet {
    let mg = m * g;
    Jet::new(s, mg * c, -mg * mg * s)
}

/// What the refinement did (all on the planner's chain model, up to the arrival step).
#[derive(Debug, Clone, PartialEq)]
pub struct RefineReport {
    /// Basis functions of the left and right leader's correction (0: not corrected).
    pub basis: [usize; 2],
    /// The arrival step (first step at or after T) whose state is zeroed.
    pub arrival_step: u64,
    /// A bound on any robot's distance from its target at any time after arrival,
    /// `sqrt(2/(N-1)) sum_k |mode k|`, of the continuum plan ...
    pub residual_before: f64,
    /// ... and of the refined plan.
    pub residual_after: f64,
    /// Largest `|du|` of either leader.
    pub correction_max: f64,
    /// Largest `|du''|` of either leader.
    pub correction_accel_max: f64,
    /// Peak leader acceleration, continuum and refined plan.
    pub leader_accel_max: [f64; 2],
    /// Peak follower acceleration up to arrival, continuum and refined plan.
    pub follower_accel_max: [f64; 2],
    /// The ridge weight chosen, relative to the largest eigenvalue of the normal matrix
    /// (infinite when no candidate met the acceleration bound and the plan was kept).
    pub ridge: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn correction_vanishes_smoothly_at_both_ends() {
        let c = Correction { settle_secs: 1.5, coefficients: vec![[1.0, -2.0, 0.5]; 7] };
        for t in [-1.0, 0.0, 1.5, 2.0] {
            assert_eq!(c.eval(t), const3([0.0; 3]));
        }
        for t in [1e-4, 1.5 - 1e-4] {
            let j = c.eval(t);
            assert!(j.iter().all(|j| j.v.abs() < 1e-9 && j.d.abs() < 1e-6 && j.dd.abs() < 1e-3), "{j:?}");
        }
        let j = c.eval(0.6);
        assert!(j.iter().any(|j| j.v.abs() > 1e-3));
    }

    #[test]
    fn harmonics_match_sin_cos() {
        for x in [1e-3, 0.4, 1.0, 2.5, PI - 1e-3] {
            for (i, (s, c)) in Harmonics::new(x).take(300).enumerate() {
                let (s0, c0) = ((i + 1) as f64 * x).sin_cos();
                assert!((s - s0).abs() < 1e-13 && (c - c0).abs() < 1e-13, "x {x} m {}: {s} {c} vs {s0} {c0}", i + 1);
            }
        }
    }
}
