//! Second-order jets: a value carried together with its first and second derivative
//! with respect to one parameter (forward-mode automatic differentiation).
//!
//! The planner evaluates every curve, smooth step and d'Alembert branch on jets, so the
//! leaders' velocity and acceleration come out analytically, never by finite differences.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// `v` is the value, `d` the first and `dd` the second derivative.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Jet {
    pub v: f64,
    pub d: f64,
    pub dd: f64,
}

impl Jet {
    pub const ZERO: Jet = Jet { v: 0.0, d: 0.0, dd: 0.0 };

    pub const fn new(v: f64, d: f64, dd: f64) -> Jet {
        Jet { v, d, dd }
    }
    /// A constant: derivatives zero.
    pub const fn constant(v: f64) -> Jet {
        Jet { v, d: 0.0, dd: 0.0 }
    }
    /// The independent variable itself at `v` (derivative one).
    pub const fn variable(v: f64) -> Jet {
        Jet { v, d: 1.0, dd: 0.0 }
    }
    /// Apply a scalar function given its value and first two derivatives at `self.v`
    /// (the chain rule for second-order jets).
    pub fn chain(self, f: f64, f1: f64, f2: f64) -> Jet {
        Jet { v: f, d: f1 * self.d, dd: f2 * self.d * self.d + f1 * self.dd }
    }
    pub fn sin(self) -> Jet {
        let (s, c) = self.v.sin_cos();
        self.chain(s, c, -s)
    }
    pub fn cos(self) -> Jet {
        let (s, c) = self.v.sin_cos();
        self.chain(c, -s, -c)
    }
    pub fn tanh(self) -> Jet {
        let t = self.v.tanh();
        let s = 1.0 - t * t;
        self.chain(t, s, -2.0 * t * s)
    }
    pub fn exp(self) -> Jet {
        let e = self.v.exp();
        self.chain(e, e, e)
    }
    /// `self^p` for `self.v > 0`.
    pub fn powf(self, p: f64) -> Jet {
        let x = self.v;
        let f = x.powf(p);
        self.chain(f, p * x.powf(p - 1.0), p * (p - 1.0) * x.powf(p - 2.0))
    }
    pub fn powi(self, n: i32) -> Jet {
        let x = self.v;
        let f1 = if n == 0 { 0.0 } else { f64::from(n) * x.powi(n - 1) };
        let f2 = if (0..2).contains(&n) { 0.0 } else { f64::from(n) * f64::from(n - 1) * x.powi(n - 2) };
        self.chain(x.powi(n), f1, f2)
    }
    pub fn scale(self, k: f64) -> Jet {
        Jet { v: self.v * k, d: self.d * k, dd: self.dd * k }
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(self, o: Jet) -> Jet {
        Jet { v: self.v + o.v, d: self.d + o.d, dd: self.dd + o.dd }
    }
}
impl Sub for Jet {
    type Output = Jet;
    fn sub(self, o: Jet) -> Jet {
        Jet { v: self.v - o.v, d: self.d - o.d, dd: self.dd - o.dd }
    }
}
impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        Jet { v: -self.v, d: -self.d, dd: -self.dd }
    }
}
impl Mul for Jet {
    type Output = Jet;
    fn mul(self, o: Jet) -> Jet {
        Jet { v: self.v * o.v, d: self.d * o.v + self.v * o.d, dd: self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd }
    }
}
impl Div for Jet {
    type Output = Jet;
    fn div(self, o: Jet) -> Jet {
        // self * (1/o), with 1/o expanded by the chain rule.
        let inv = 1.0 / o.v;
        let r = o.chain(inv, -inv * inv, 2.0 * inv * inv * inv);
        self * r
    }
}
impl Add<f64> for Jet {
    type Output = Jet;
    fn add(self, k: f64) -> Jet {
        Jet { v: self.v + k, ..self }
    }
}
impl Sub<f64> for Jet {
    type Output = Jet;
    fn sub(self, k: f64) -> Jet {
        Jet { v: self.v - k, ..self }
    }
}
impl Mul<f64> for Jet {
    type Output = Jet;
    fn mul(self, k: f64) -> Jet {
        self.scale(k)
    }
}
impl Div<f64> for Jet {
    type Output = Jet;
    fn div(self, k: f64) -> Jet {
        self.scale(1.0 / k)
    }
}
impl Mul<Jet> for f64 {
    type Output = Jet;
    fn mul(self, j: Jet) -> Jet {
        j.scale(self)
    }
}
impl Sub<Jet> for f64 {
    type Output = Jet;
    fn sub(self, j: Jet) -> Jet {
        -j + self
    }
}

/// A point in space with its two parameter derivatives, per component.
pub type Jet3 = [Jet; 3];

pub fn add3(a: Jet3, b: Jet3) -> Jet3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub fn sub3(a: Jet3, b: Jet3) -> Jet3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn scale3(a: Jet3, k: f64) -> Jet3 {
    [a[0] * k, a[1] * k, a[2] * k]
}
pub fn mul3(a: Jet3, k: Jet) -> Jet3 {
    [a[0] * k, a[1] * k, a[2] * k]
}
pub fn const3(p: [f64; 3]) -> Jet3 {
    [Jet::constant(p[0]), Jet::constant(p[1]), Jet::constant(p[2])]
}
pub fn value3(a: Jet3) -> [f64; 3] {
    [a[0].v, a[1].v, a[2].v]
}

#[cfg(test)]
mod tests {
    use super::*;

    // Compare against closed-form derivatives of a composite function.
    #[test]
    fn chain_rule_matches_closed_form() {
        let x = Jet::variable(0.3);
        let f = (x * x).sin() / (x + 2.0); // sin(x^2)/(x+2)
        let xv: f64 = 0.3;
        let g = (xv * xv).sin();
        let g1 = 2.0 * xv * (xv * xv).cos();
        let g2 = 2.0 * (xv * xv).cos() - 4.0 * xv * xv * (xv * xv).sin();
        let hh = xv + 2.0;
        let f0 = g / hh;
        let f1 = g1 / hh - g / (hh * hh);
        let f2 = g2 / hh - 2.0 * g1 / (hh * hh) + 2.0 * g / (hh * hh * hh);
        assert!((f.v - f0).abs() < 1e-15);
        assert!((f.d - f1).abs() < 1e-14);
        assert!((f.dd - f2).abs() < 1e-13);
    }

    #[test]
    fn tanh_powf_exp() {
        let x = Jet::variable(0.7);
        let f = x.tanh();
        let t = 0.7f64.tanh();
        assert!((f.d - (1.0 - t * t)).abs() < 1e-15);
        assert!((f.dd - (-2.0 * t * (1.0 - t * t))).abs() < 1e-15);
        let p = x.powf(1.5);
        assert!((p.dd - 0.75 * 0.7f64.powf(-0.5)).abs() < 1e-14);
        let e = (x * 2.0).exp();
        assert!((e.dd - 4.0 * 1.4f64.exp()).abs() < 1e-13);
    }
}
