//! Curves `p : R -> R^3` evaluated on jets: the target formations, and start formations.
//!
//! Every curve is defined on all of R, not only on [0, 1]: the planner continues the
//! initial-data waves past the chain's ends (math note, section 3). Analytic curves use
//! their own formula outside [0, 1]; sampled open curves continue with their degree-2
//! Taylor polynomial at the end; closed curves continue periodically.

use std::f64::consts::PI;

use wavechain_config::{Plane, TargetSpec};

use crate::jet::{const3, Jet, Jet3};

/// A parametrised curve with analytic first and second derivatives.
pub trait Curve: Send + Sync + std::fmt::Debug {
    fn eval(&self, x: Jet) -> Jet3;
    /// The position only (no derivatives needed).
    fn point(&self, x: f64) -> [f64; 3] {
        let j = self.eval(Jet::constant(x));
        [j[0].v, j[1].v, j[2].v]
    }
}

/// All agents at one point (the paper's start: the origin).
#[derive(Debug, Clone)]
pub struct Fixed(pub [f64; 3]);

impl Curve for Fixed {
    fn eval(&self, _x: Jet) -> Jet3 {
        const3(self.0)
    }
}

#[derive(Debug, Clone)]
pub struct Line {
    pub from: [f64; 3],
    pub to: [f64; 3],
}

impl Curve for Line {
    fn eval(&self, x: Jet) -> Jet3 {
        std::array::from_fn(|i| x * (self.to[i] - self.from[i]) + self.from[i])
    }
}

#[derive(Debug, Clone)]
pub struct Circle {
    pub center: [f64; 3],
    pub radius: f64,
    pub plane: Plane,
    pub start_angle_rad: f64,
}

impl Curve for Circle {
    fn eval(&self, x: Jet) -> Jet3 {
        let ang = x * (2.0 * PI) + self.start_angle_rad;
        let (u, v) = (ang.cos() * self.radius, ang.sin() * self.radius);
        let (iu, iv) = match self.plane {
            Plane::Xy => (0, 1),
            Plane::Xz => (0, 2),
            Plane::Yz => (1, 2),
        };
        let mut out = const3(self.center);
        out[iu] = out[iu] + u;
        out[iv] = out[iv] + v;
        out
    }
}

/// Lissajous knot `p_i(s) = center_i + amplitude_i cos(2 pi f_i s + phase_i)`.
#[derive(Debug, Clone)]
pub struct Knot {
    pub frequencies: [f64; 3],
    pub phases: [f64; 3],
    pub amplitude: [f64; 3],
    pub center: [f64; 3],
}

impl Curve for Knot {
    fn eval(&self, x: Jet) -> Jet3 {
        std::array::from_fn(|i| {
            (x * (2.0 * PI * self.frequencies[i]) + self.phases[i]).cos() * self.amplitude[i] + self.center[i]
        })
    }
}

/// `p_i(x) = from_i + (to_i - from_i) x + sum_n b_{i,n} sin(n pi x)` (the paper's Sect. 4.2).
#[derive(Debug, Clone)]
pub struct SineSeries {
    pub coefficients: Vec<Vec<f64>>,
    pub from: [f64; 3],
    pub to: [f64; 3],
}

impl Curve for SineSeries {
    fn eval(&self, x: Jet) -> Jet3 {
        std::array::from_fn(|i| {
            let mut acc = x * (self.to[i] - self.from[i]) + self.from[i];
            if let Some(row) = self.coefficients.get(i) {
                for (n, b) in row.iter().enumerate() {
                    if *b != 0.0 {
                        acc = acc + (x * (PI * (n as f64 + 1.0))).sin() * *b;
                    }
                }
            }
            acc
        })
    }
}

/// A cubic spline through points at uniform parameters `x_i = i / (M - 1)`:
/// natural for open curves, periodic for closed ones.
#[derive(Debug, Clone)]
pub struct Spline {
    y: Vec<[f64; 3]>,
    /// Second derivatives at the knots.
    m: Vec<[f64; 3]>,
    closed: bool,
    /// `integral_0^{x_i}` of the spline at the knots (for [`Spline::integral`]).
    cum: Vec<[f64; 3]>,
}

impl Spline {
    /// `points` needs at least 2 entries (the config asks for 4). For a closed curve the
    /// last point is taken to coincide with the first; it is appended if it does not.
    pub fn new(points: &[[f64; 3]], closed: bool) -> Spline {
        let mut y = points.to_vec();
        if closed && y.len() >= 2 {
            let (first, last) = (y[0], y[y.len() - 1]);
            let scale = first.iter().chain(&last).fold(1.0f64, |m, v| m.max(v.abs()));
            let same = first.iter().zip(&last).all(|(a, b)| (a - b).abs() <= 1e-12 * scale);
            if same {
                // Already closed (up to round-off): make it exact.
                let n = y.len();
                y[n - 1] = first;
            } else {
                y.push(first);
            }
        }
        let n = y.len().saturating_sub(1); // intervals
        let mut m = vec![[0.0; 3]; y.len()];
        if n >= 2 {
            let hs = 1.0 / n as f64;
            let rhs: Vec<[f64; 3]> = (0..=n)
                .map(|i| {
                    let (l, r) = if closed {
                        (y[if i == 0 { n - 1 } else { i - 1 }], y[if i == n { 1 } else { i + 1 }])
                    } else if i == 0 || i == n {
                        return [0.0; 3];
                    } else {
                        (y[i - 1], y[i + 1])
                    };
                    let c = y[i];
                    std::array::from_fn(|d| 6.0 * (r[d] - 2.0 * c[d] + l[d]) / (hs * hs))
                })
                .collect();
            // M_{i-1} + 4 M_i + M_{i+1} = rhs_i is strictly diagonally dominant: Jacobi
            // contracts by 1/2 a sweep, so a bounded number of sweeps reaches round-off.
            for _ in 0..120 {
                let prev = m.clone();
                for i in 0..=n {
                    let (l, r) = if closed {
                        let il = if i == 0 { n - 1 } else { i - 1 };
                        let ir = if i == n { 1 } else { i + 1 };
                        (prev[il], prev[ir])
                    } else if i == 0 || i == n {
                        continue;
                    } else {
                        (prev[i - 1], prev[i + 1])
                    };
                    m[i] = std::array::from_fn(|d| (rhs[i][d] - l[d] - r[d]) / 4.0);
                }
            }
        }
        let mut spline = Spline { y, m, closed, cum: Vec::new() };
        spline.cum = spline.knot_integrals();
        spline
    }

    /// The coefficients `(y0, b, c, d)` of piece i, `S(t) = y0 + b t + c t^2 + d t^3`.
    fn piece(&self, i: usize, d: usize) -> (f64, f64, f64, f64) {
        let hs = 1.0 / self.intervals() as f64;
        let (y0, y1, m0, m1) = (self.y[i][d], self.y[i + 1][d], self.m[i][d], self.m[i + 1][d]);
        (y0, (y1 - y0) / hs - hs * (2.0 * m0 + m1) / 6.0, m0 / 2.0, (m1 - m0) / (6.0 * hs))
    }

    fn knot_integrals(&self) -> Vec<[f64; 3]> {
        let n = self.intervals();
        let mut cum = vec![[0.0; 3]; n + 1];
        if n == 0 {
            return cum;
        }
        let hs = 1.0 / n as f64;
        for i in 0..n {
            cum[i + 1] = std::array::from_fn(|d| {
                let (y0, b, c, dd) = self.piece(i, d);
                cum[i][d] + hs * (y0 + hs * (b / 2.0 + hs * (c / 3.0 + hs * dd / 4.0)))
            });
        }
        cum
    }

    /// The exact antiderivative `integral_0^x` of the spline as [`Curve::eval`] continues
    /// it (pieces integrated analytically; past the ends of an open spline, the integral
    /// of its degree-2 Taylor continuation). Its jet derivative is the spline itself.
    /// Closed splines are integrated over their periodic continuation.
    pub fn integral(&self, x: Jet) -> Jet3 {
        let n = self.intervals();
        if n == 0 {
            let y = self.y.first().copied().unwrap_or([0.0; 3]);
            return std::array::from_fn(|d| x * y[d]);
        }
        let total = self.cum[n];
        if self.closed {
            let periods = x.v.div_euclid(1.0);
            let inner = self.integral_inside(x - periods);
            return std::array::from_fn(|d| inner[d] + periods * total[d]);
        }
        let (end, base) = if x.v < 0.0 {
            (0.0, [0.0; 3])
        } else if x.v > 1.0 {
            (1.0, total)
        } else {
            return self.integral_inside(x);
        };
        let e = self.eval_inside(Jet::variable(end));
        let dx = x - end;
        std::array::from_fn(|d| dx * (dx * (dx * (e[d].dd / 6.0) + e[d].d / 2.0) + e[d].v) + base[d])
    }

    /// The integral for x.v in [0, 1].
    fn integral_inside(&self, x: Jet) -> Jet3 {
        let n = self.intervals();
        let hs = 1.0 / n as f64;
        let i = ((x.v / hs).floor().max(0.0) as usize).min(n - 1);
        let t = x - i as f64 * hs;
        std::array::from_fn(|d| {
            let (y0, b, c, dd) = self.piece(i, d);
            t * (t * (t * (t * (dd / 4.0) + c / 3.0) + b / 2.0) + y0) + self.cum[i][d]
        })
    }

    fn intervals(&self) -> usize {
        self.y.len().saturating_sub(1)
    }

    /// Evaluate inside [0, 1] (x.v is clamped to it for the interval search only).
    fn eval_inside(&self, x: Jet) -> Jet3 {
        let n = self.intervals();
        if n == 0 {
            return const3(self.y.first().copied().unwrap_or([0.0; 3]));
        }
        let hs = 1.0 / n as f64;
        let i = ((x.v / hs).floor().max(0.0) as usize).min(n - 1);
        let t = x - i as f64 * hs;
        std::array::from_fn(|d| {
            let (y0, b, c, dd) = self.piece(i, d);
            ((t * dd + c) * t + b) * t + y0
        })
    }
}

impl Curve for Spline {
    fn eval(&self, x: Jet) -> Jet3 {
        if self.closed {
            let shift = x.v.rem_euclid(1.0) - x.v;
            return self.eval_inside(x + shift);
        }
        let end = if x.v < 0.0 {
            0.0
        } else if x.v > 1.0 {
            1.0
        } else {
            return self.eval_inside(x);
        };
        // Degree-2 Taylor continuation at the end.
        let e = self.eval_inside(Jet::variable(end));
        let dx = x - end;
        std::array::from_fn(|d| (dx * dx) * (e[d].dd / 2.0) + dx * e[d].d + e[d].v)
    }
}

/// A curve seen through the chain's sampling: `x -> inner(x * x_scale)`, with the
/// components at and above `dims` set to zero (a 3-D curve projected on fewer dims).
#[derive(Debug)]
pub struct Shaped {
    pub inner: Box<dyn Curve>,
    pub x_scale: f64,
    pub dims: usize,
}

impl Curve for Shaped {
    fn eval(&self, x: Jet) -> Jet3 {
        let mut p = self.inner.eval(x * self.x_scale);
        for c in p.iter_mut().skip(self.dims) {
            *c = Jet::ZERO;
        }
        p
    }
}

/// The curve a target specification describes, on its own parameter [0, 1].
pub fn from_spec(spec: &TargetSpec) -> Box<dyn Curve> {
    match spec {
        TargetSpec::Line { from, to } => Box::new(Line { from: *from, to: *to }),
        TargetSpec::Circle { center, radius, plane, start_angle_rad } => {
            Box::new(Circle { center: *center, radius: *radius, plane: *plane, start_angle_rad: *start_angle_rad })
        }
        TargetSpec::Knot { frequencies, phases, amplitude, center } => {
            Box::new(Knot { frequencies: *frequencies, phases: *phases, amplitude: *amplitude, center: *center })
        }
        TargetSpec::SineSeries { coefficients, from, to } => {
            Box::new(SineSeries { coefficients: coefficients.clone(), from: *from, to: *to })
        }
        TargetSpec::Points { closed, points, .. } => Box::new(Spline::new(points, *closed)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives(c: &dyn Curve, xs: &[f64]) {
        // Central differences only as an independent check of the jets (tests only).
        for &x in xs {
            let j = c.eval(Jet::variable(x));
            let e = 1e-5;
            let p = c.point(x + e);
            let m = c.point(x - e);
            let z = c.point(x);
            for d in 0..3 {
                let d1 = (p[d] - m[d]) / (2.0 * e);
                let d2 = (p[d] - 2.0 * z[d] + m[d]) / (e * e);
                assert!((j[d].d - d1).abs() < 1e-5 * (1.0 + d1.abs()), "{c:?} x={x} d={d}");
                assert!((j[d].dd - d2).abs() < 1e-2 * (1.0 + d2.abs()), "{c:?} x={x} d={d}");
            }
        }
    }

    #[test]
    fn analytic_curves_have_consistent_jets() {
        let xs = [-0.3, 0.0, 0.2, 0.77, 1.0, 1.4];
        check_derivatives(
            &Circle { center: [1.0, 2.0, 0.0], radius: 2.0, plane: Plane::Xz, start_angle_rad: 0.3 },
            &xs,
        );
        check_derivatives(
            &Knot { frequencies: [3.0, 2.0, 7.0], phases: [0.7, 0.2, 0.0], amplitude: [1.0; 3], center: [0.0; 3] },
            &xs,
        );
        check_derivatives(
            &SineSeries { coefficients: vec![vec![0.0, 1.0], vec![0.5]], from: [0.0; 3], to: [1.0, 0.0, 2.0] },
            &xs,
        );
        check_derivatives(&Line { from: [0.0; 3], to: [1.0, 1.0, 0.0] }, &xs);
    }

    #[test]
    fn spline_interpolates_and_is_smooth() {
        let n = 41;
        let pts: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let x = i as f64 / (n - 1) as f64;
                [(2.0 * PI * x).cos(), (2.0 * PI * x).sin(), 0.0]
            })
            .collect();
        let open = Spline::new(&pts, false);
        let closed = Spline::new(&pts, true);
        for (i, p) in pts.iter().enumerate() {
            let x = i as f64 / (n - 1) as f64;
            for s in [&open, &closed] {
                let q = s.point(x);
                assert!((q[0] - p[0]).abs() < 1e-11 && (q[1] - p[1]).abs() < 1e-11, "{q:?} vs {p:?}");
            }
        }
        // The periodic spline approximates the circle well everywhere, derivatives too.
        for k in 0..200 {
            let x = k as f64 / 199.0 * 1.4 - 0.2;
            let j = closed.eval(Jet::variable(x));
            let w = 2.0 * PI;
            assert!((j[0].v - (w * x).cos()).abs() < 1e-5);
            assert!((j[0].d + w * (w * x).sin()).abs() < 1e-3);
            assert!((j[0].dd + w * w * (w * x).cos()).abs() < 0.2);
        }
        check_derivatives(&open, &[-0.2, 0.1, 0.5, 1.3]);
    }
}
