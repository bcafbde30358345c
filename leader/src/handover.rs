//! Re-formation: the plan of a further leg, started from the chain's discrete state at
//! the hand-over step (math note, section 2: a general start formation `(z0, v0)`).
//!
//! The N positions and N velocities at the hand-over become natural cubic splines over
//! the agents' parameters `x_j = j/(N-1)`: the spline interpolates every agent exactly,
//! and the velocity spline's antiderivative `V0` is exact (cubic pieces integrated
//! analytically). A leg's plan runs on its own clock, `t - t_handover`.

use crate::curve::{Curve, Spline};
use crate::jet::{Jet, Jet3};
use crate::plan::{Method, Plan, PlanError, PlanSpec, VelocityProfile};
use crate::step::Step;

/// A velocity profile through sampled velocities, with its exact antiderivative.
#[derive(Debug, Clone)]
pub struct SplineVelocity(pub Spline);

impl VelocityProfile for SplineVelocity {
    fn velocity(&self, x: Jet) -> Jet3 {
        self.0.eval(x)
    }
    fn integral(&self, x: Jet) -> Jet3 {
        self.0.integral(x)
    }
}

/// The plan of a leg that starts from the chain state `(positions, velocities)` (agent
/// order, `x_j = j/(N-1)`) and must reach `target` `duration_secs` later.
pub fn leg_plan(
    wave_speed: f64,
    duration_secs: f64,
    method: Method,
    step: Step,
    target: Box<dyn Curve>,
    positions: &[[f64; 3]],
    velocities: &[[f64; 3]],
) -> Result<Plan, PlanError> {
    Plan::new(PlanSpec {
        wave_speed,
        t_arrive_secs: duration_secs,
        method,
        step,
        target,
        start_position: Box::new(Spline::new(positions, false)),
        start_velocity: Some(Box::new(SplineVelocity(Spline::new(velocities, false)))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_integral_is_exact_antiderivative() {
        let n = 37;
        let pts: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let x = i as f64 / (n - 1) as f64;
                [(3.0 * x).sin(), x * x, 1.0]
            })
            .collect();
        for closed in [false, true] {
            let s = Spline::new(&pts, closed);
            // Derivative of the integral is the spline, and Simpson's rule agrees.
            for k in 0..40 {
                let x = -0.3 + 1.6 * k as f64 / 39.0;
                let i = s.integral(Jet::variable(x));
                let v = s.eval(Jet::variable(x));
                for d in 0..3 {
                    assert!((i[d].d - v[d].v).abs() < 1e-12, "closed={closed} x={x}");
                    assert!((i[d].dd - v[d].d).abs() < 1e-9 * (1.0 + v[d].d.abs()), "closed={closed} x={x}");
                }
                let m = 2000;
                let mut q = [0.0; 3];
                for j in 0..=m {
                    let w = if j == 0 || j == m {
                        1.0
                    } else if j % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    let p = s.point(x * j as f64 / m as f64);
                    for d in 0..3 {
                        q[d] += w * p[d] * x / (3.0 * m as f64);
                    }
                }
                for d in 0..3 {
                    assert!((i[d].v - q[d]).abs() < 1e-6, "closed={closed} x={x} d={d}: {} vs {}", i[d].v, q[d]);
                }
            }
        }
    }
}
