//! The chain's normal modes and the correction bases: the closed-form responses the
//! least squares of [`super::refine`] is made of (`docs/refine.md`).

use std::f64::consts::PI;

use nalgebra::{Complex, DMatrix, Dyn, Matrix, RawStorage};

use super::ChainRun;
use crate::correction::{harmonic_jet, window, Correction, Harmonics};
use crate::plan::End;

/// The normal modes of the M followers with both leaders held:
/// `phi_k(j) = sqrt(2/(M+1)) sin(j k pi/(M+1))`, `lambda_k = 4 K sin^2(k pi/(2(M+1)))`; a
/// mode's Verlet recursion is a rotation by `theta_k`, `sin(theta_k/2) = nu sin(k pi/(2(M+1)))`.
///
/// A chain state is written per dimension as `2M` numbers: for each mode its position
/// `xi_k` and its velocity scaled by `dt/sin(theta_k)`. After arrival (leaders at rest)
/// mode k then oscillates with the amplitude `|(xi_k, eta_k dt/sin theta_k)|`, so this
/// is the norm the least squares minimises.
pub(super) struct Modes {
    pub(super) m: usize,
    /// `sin(q pi/(M+1))`, `q = 0 .. 2(M+1)`.
    pub(super) sines: Vec<f64>,
    pub(super) scale: f64,
    pub(super) theta: Vec<f64>,
    pub(super) dt: f64,
}

impl Modes {
    pub(super) fn new(m: usize, nu: f64, dt: f64) -> Modes {
        let period = 2 * (m + 1);
        let sines = (0..period).map(|q| (q as f64 * PI / (m + 1) as f64).sin()).collect();
        let theta = (1..=m).map(|k| 2.0 * (nu * (k as f64 * PI / period as f64).sin()).min(1.0).asin()).collect();
        Modes { m, sines, scale: (2.0 / (m + 1) as f64).sqrt(), theta, dt }
    }

    /// `phi_k(j)`, k and j 1-based.
    pub(super) fn phi(&self, k: usize, j: usize) -> f64 {
        self.scale * self.sines[(j * k) % self.sines.len()]
    }

    /// The followers' state in modal coordinates: column d is dimension d.
    pub(super) fn state(&self, run: &ChainRun) -> DMatrix<f64> {
        let m = self.m;
        let dt_over_sin = |k: usize| self.dt / self.theta[k - 1].sin();
        let mut r = DMatrix::zeros(2 * m, 3);
        for d in 0..3 {
            for k in 1..=m {
                let (mut xi, mut eta) = (0.0, 0.0);
                for j in 1..=m {
                    let p = self.phi(k, j);
                    xi += p * run.w[j][d];
                    eta += p * run.v[j][d];
                }
                r[(2 * (k - 1), d)] = xi;
                r[(2 * (k - 1) + 1, d)] = eta * dt_over_sin(k);
            }
        }
        r
    }

    /// `sqrt(2/(M+1)) sum_k |mode k|` over the three dimensions (the columns of a
    /// [`Modes::state`]): no follower strays further from its target after arrival.
    pub(super) fn bound(&self, r: &DMatrix<f64>) -> f64 {
        (0..self.m)
            .map(|k| {
                let s: f64 = r.column_iter().map(|r| r[2 * k] * r[2 * k] + r[2 * k + 1] * r[2 * k + 1]).sum();
                s.sqrt()
            })
            .sum::<f64>()
            * self.scale
    }
}

/// One leader's basis: `len` functions on `(0, settle)`, sampled at steps `1 ..= samples`.
pub(super) struct Basis {
    pub(super) end: End,
    pub(super) settle: f64,
    pub(super) len: usize,
    pub(super) samples: usize,
    /// First column of this leader's block in the response matrix.
    pub(super) offset: usize,
}

impl Basis {
    pub(super) fn new(end: End, settle: f64, dt: f64, omega_max: f64, max_basis: usize) -> Option<Basis> {
        // NaN too: a settle time that is not a positive number has no basis.
        if settle.is_nan() || settle <= 0.0 {
            return None;
        }
        // Steps strictly inside (0, settle): the basis is zero at and after it.
        let samples = ((settle / dt - 1e-9).ceil() as usize).saturating_sub(1);
        // Frequencies up to the chain's highest mode, well below the sampling's Nyquist.
        let len = ((omega_max * settle / PI).ceil() as usize).min(samples / 4).min(max_basis);
        (len > 0).then_some(Basis { end, settle, len, samples, offset: 0 })
    }

    /// Whether `other` is the same functions at the same steps.
    pub(super) fn same_samples(&self, other: &Basis) -> bool {
        (self.settle, self.len, self.samples) == (other.settle, other.len, other.samples)
    }

    pub(super) fn g(&self) -> f64 {
        PI / self.settle
    }

    /// Column weight: about the basis function's peak acceleration, so that the ridge
    /// penalises the correction's acceleration.
    pub(super) fn weight(&self, m: usize) -> f64 {
        let w = (m as f64 + 4.0) * self.g();
        w * w
    }

    /// Second derivatives of the basis functions (divided by their weights) at steps
    /// `1 ..= samples`.
    pub(super) fn accel_table(&self, dt: f64) -> DMatrix<f64> {
        let g = self.g();
        let weights: Vec<f64> = (1..=self.len).map(|m| self.weight(m)).collect();
        let mut accel = DMatrix::zeros(self.samples, self.len);
        // The harmonics come a step at a time (a row) but the tables are stored by column:
        // a block of rows at a time keeps the writes in cache.
        const BLOCK: usize = 32;
        let mut block = vec![0.0; BLOCK * self.len];
        for k0 in (0..self.samples).step_by(BLOCK) {
            let rows = BLOCK.min(self.samples - k0);
            for r in 0..rows {
                let x = g * ((k0 + r + 1) as f64 * dt);
                let win = window(g, x);
                for (i, (s, c)) in Harmonics::new(x).take(self.len).enumerate() {
                    let f = win * harmonic_jet((i + 1) as f64, g, s, c);
                    block[i * BLOCK + r] = f.dd / weights[i];
                }
            }
            for i in 0..self.len {
                for (r, &a) in block[i * BLOCK..i * BLOCK + rows].iter().enumerate() {
                    accel[(k0 + r, i)] = a;
                }
            }
        }
        accel
    }
}

/// The corrections whose scaled coefficients are the columns of `y` (one per dimension).
pub(super) fn corrections_of<S: RawStorage<f64, Dyn, Dyn>>(
    bases: &[Basis],
    y: &Matrix<f64, Dyn, Dyn, S>,
) -> Vec<Correction> {
    bases
        .iter()
        .map(|b| Correction {
            settle_secs: b.settle,
            coefficients: (0..b.len).map(|m| std::array::from_fn(|d| y[(b.offset + m, d)] / b.weight(m + 1))).collect(),
        })
        .collect()
}

/// `sum_{j=1}^{J} e^{i alpha j}`.
pub(super) fn geometric(alpha: f64, terms: usize) -> Complex<f64> {
    let half = 0.5 * alpha;
    let jn = terms as f64;
    let s = half.sin();
    let ratio = if s.abs() < 1e-12 { jn * (jn * half).cos() / half.cos() } else { (jn * half).sin() / s };
    Complex::from_polar(ratio, half * (jn + 1.0))
}

/// The response matrix: column `offset + m - 1` is the followers' modal state at the
/// arrival step when leader `end` moves by basis function m (divided by its weight)
/// and everything else is zero.
///
/// Mode k, driven by `beta_k u` (`beta_k = K phi_k(1)` or `K phi_k(M)`), from rest:
/// `xi_n = dt^2 beta_k / sin(theta_k) Im S_n` and `v_n dt/sin(theta_k) = dt^2 beta_k /
/// sin(theta_k) Re S_n`, with `S_n = sum_j u_j e^{i (n-j) theta_k}`.
pub(super) fn response_matrix(modes: &Modes, bases: &[Basis], n_a: usize, gain: f64, dt: f64) -> DMatrix<f64> {
    let m = modes.m;
    let cols = bases.iter().map(|b| b.offset + b.len).max().unwrap_or(0);
    let mut a = DMatrix::zeros(2 * m, cols);
    for k in 1..=m {
        let theta = modes.theta[k - 1];
        let turn = Complex::from_polar(1.0, n_a as f64 * theta);
        // `turn * sum` per basis function: the same for bases with the same samples (the
        // two-sided plan's leaders), which differ only in `coef`.
        let mut turned: Vec<Vec<Complex<f64>>> = Vec::with_capacity(bases.len());
        for (i, b) in bases.iter().enumerate() {
            let shared = bases[..i].iter().position(|o| o.same_samples(b)).map(|j| turned[j].clone());
            turned.push(shared.unwrap_or_else(|| turned_sums(b, theta, turn, dt)));
        }
        for (b, turned) in bases.iter().zip(&turned) {
            let j_in = if b.end == End::Left { 1 } else { m };
            let coef = dt * dt * gain * modes.phi(k, j_in) / theta.sin();
            for (mm, ts) in (1..=b.len).zip(turned) {
                let s = ts * (coef / b.weight(mm));
                a[(2 * (k - 1), b.offset + mm - 1)] = s.im;
                a[(2 * (k - 1) + 1, b.offset + mm - 1)] = s.re;
            }
        }
    }
    a
}

/// `e^{i n_a theta} sum_j u_j e^{-i j theta}` for each function u of the basis `b` (from
/// rest: the mode's response up to `coef`), `turn = e^{i n_a theta}`.
pub(super) fn turned_sums(b: &Basis, theta: f64, turn: Complex<f64>, dt: f64) -> Vec<Complex<f64>> {
    let gamma = b.g() * dt;
    // T(p) = sum_j sin(p gamma j) e^{-i j theta}, p = 0 ..= len + 4; T(-p) = -T(p).
    let t: Vec<Complex<f64>> = (0..=b.len + 4)
        .map(|p| {
            let pg = p as f64 * gamma;
            // z / (2i) = (Im z - i Re z) / 2, exactly.
            let z = geometric(pg - theta, b.samples) - geometric(-pg - theta, b.samples);
            Complex::new(0.5 * z.im, -0.5 * z.re)
        })
        .collect();
    let tp = |p: i64| if p >= 0 { t[p as usize] } else { -t[(-p) as usize] };
    (1..=b.len as i64)
        .map(|q| {
            // sin^4 x sin(m x) = 3/8 sin(m x) - 1/4 (sin((m+2)x) + sin((m-2)x))
            //                    + 1/16 (sin((m+4)x) + sin((m-4)x)).
            let sum = tp(q) * 0.375 - (tp(q + 2) + tp(q - 2)) * 0.25 + (tp(q + 4) + tp(q - 4)) * 0.0625;
            turn * sum
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometric_sum_matches_direct_sum() {
        for alpha in [0.0, 1e-13, 0.3, -2.0, 2.0 * PI, 3.1] {
            let direct: Complex<f64> = (1..=57).map(|j| Complex::from_polar(1.0, alpha * j as f64)).sum();
            let closed = geometric(alpha, 57);
            assert!((direct - closed).norm() < 1e-10, "alpha {alpha}: {direct} vs {closed}");
        }
    }
}
