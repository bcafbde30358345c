//! Smooth steps `phi : [0,1] -> [0,1]` with `phi(0) = 0`, `phi(1) = 1` and flat ends,
//! evaluated on jets so the plan's derivatives stay analytic.

use crate::jet::Jet;

/// Which smooth step blends the initial-data waves to rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// `s^4 (35 - 84 s + 70 s^2 - 20 s^3)`: C^3 at both ends (accelerations continuous).
    Poly7,
    /// `(1 + tanh(2 (2s - 1) / (4 s (1 - s))^sigma)) / 2`, sigma > 1: C^inf and
    /// Gevrey-class, as in the flatness literature (pyinduct's `gevrey_tanh`).
    Gevrey { sigma: f64 },
}

impl Step {
    /// `phi(s)` with its first two derivatives carried by the jet `s`.
    pub fn eval(&self, s: Jet) -> Jet {
        if s.v <= 0.0 {
            return Jet::ZERO;
        }
        if s.v >= 1.0 {
            return Jet::constant(1.0);
        }
        match *self {
            Step::Poly7 => {
                // Horner on jets: s^4 * (35 + s(-84 + s(70 - 20 s))).
                let inner = ((s * -20.0 + 70.0) * s - 84.0) * s + 35.0;
                s.powi(4) * inner
            }
            Step::Gevrey { sigma } => {
                let q = s * (1.0 - s) * 4.0;
                let g = (s * 2.0 - 1.0) * 2.0 / q.powf(sigma);
                // tanh saturates far before the powers overflow; past |g| = 40 the step is
                // flat to machine precision, and evaluating the derivative there would
                // multiply a vanishing sech^2 by an exploding power (0 * inf = NaN).
                if g.v > 40.0 {
                    return Jet::constant(1.0);
                }
                if g.v < -40.0 {
                    return Jet::ZERO;
                }
                (g.tanh() + 1.0) * 0.5
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps() -> [Step; 3] {
        [Step::Poly7, Step::Gevrey { sigma: 1.1 }, Step::Gevrey { sigma: 2.0 }]
    }

    #[test]
    fn ends_and_midpoint() {
        for st in steps() {
            assert_eq!(st.eval(Jet::variable(0.0)).v, 0.0);
            assert_eq!(st.eval(Jet::variable(1.0)).v, 1.0);
            let m = st.eval(Jet::variable(0.5));
            assert!((m.v - 0.5).abs() < 1e-14, "{st:?} {m:?}");
            // Near the ends value and derivatives vanish (flatness), continuously.
            for s in [1e-4, 1.0 - 1e-4] {
                let j = st.eval(Jet::variable(s));
                assert!(j.d.abs() < 1e-6 && j.dd.abs() < 1e-2, "{st:?} at {s}: {j:?}");
            }
        }
    }

    #[test]
    fn monotone_and_bounded() {
        for st in steps() {
            let mut prev = 0.0;
            for i in 0..=1000 {
                let j = st.eval(Jet::variable(f64::from(i) / 1000.0));
                assert!(j.v >= prev - 1e-15 && j.v <= 1.0 && j.d >= -1e-12, "{st:?}");
                assert!(j.v.is_finite() && j.d.is_finite() && j.dd.is_finite());
                prev = j.v;
            }
        }
    }

    // The jet derivative agrees with the integral of itself: integrate phi' with
    // Simpson's rule and compare with phi (a check that is independent of the jet code).
    #[test]
    fn derivative_integrates_back() {
        for st in steps() {
            let n = 2000;
            let hs = 1.0 / f64::from(n);
            let mut acc = 0.0;
            for i in 0..n {
                let a = f64::from(i) * hs;
                let f = |s: f64| st.eval(Jet::variable(s)).d;
                acc += hs / 6.0 * (f(a) + 4.0 * f(a + hs / 2.0) + f(a + hs));
            }
            assert!((acc - 1.0).abs() < 1e-8, "{st:?}: {acc}");
        }
    }
}
