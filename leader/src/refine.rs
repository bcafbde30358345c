//! Plans refined for the discrete chain (`refine = "discrete"`; the math is in
//! `docs/refine.md`).
//!
//! The continuum plan leaves the real chain (N robots, velocity Verlet with step dt) an
//! O(h^2) residual at arrival that then rings for ever. The chain is linear and
//! time-invariant, so its state at the arrival step is an affine function of the leaders'
//! sampled positions: this module adds to each leader's path a smooth correction
//!
//! ```text
//! du(t) = sum_m c_m sin^4(pi t/t_s) sin(m pi t/t_s)   on (0, t_s), zero elsewhere
//! ```
//!
//! (`t_s` the time from which that leader's plan is at rest: T, or T - 1/c for the
//! one-sided left leader) whose coefficients zero the followers' positions and velocities
//! at the arrival step by ridge-regularised least squares, per dimension.
//!
//! The chain model is the planner's own: [`run_chain`] is the Verlet recursion of the
//! deviations `w = z - p` (the discrete-exact forcing cancels), and the basis responses
//! are closed forms in the chain's normal modes (the Verlet recursion of one mode is a
//! rotation by `theta_k`, and a basis function is a sum of five complex exponentials, so
//! its response is a sum of geometric series). The real simulator validates the model
//! in the tests.
//!
//! The basis accelerations are tabled once and the whole ridge ladder is a few matrix
//! products on them; `leader/examples/refine_time.rs` times the refinement on the
//! issue-#12 scenarios.

use std::f64::consts::PI;
use std::ops::Range;
use std::rc::Rc;

use nalgebra::{Complex, DMatrix, Dyn, Matrix, RawStorage, SymmetricEigen};

use crate::jet::{const3, mul3, Jet, Jet3};
use crate::plan::{End, Plan};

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
fn window(g: f64, x: f64) -> Jet {
    Jet::new(x, g, 0.0).sin().powi(4)
}

/// `(sin(m x), cos(m x))` for `m = 1, 2, ...` by the rotation recurrence: one `sin_cos`
/// for all of them (the plan is evaluated, and the basis tabled, at every step with up to
/// 300 harmonics per leader). The rounding grows about linearly in m, like that of the
/// argument `m x` itself: below 1e-13 for m <= 300.
struct Harmonics {
    step: (f64, f64),
    next: (f64, f64),
}

impl Harmonics {
    fn new(x: f64) -> Harmonics {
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
fn harmonic_jet(m: f64, g: f64, s: f64, c: f64) -> Jet {
    let mg = m * g;
    Jet::new(s, mg * c, -mg * mg * s)
}

/// The discrete chain a plan is refined for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain {
    /// N, counting both leaders.
    pub n_agents: usize,
    /// The Verlet step.
    pub dt_secs: f64,
}

/// Knobs of the refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// The most basis functions per leader (fewer when the chain's highest mode or the
    /// sampling needs fewer).
    pub max_basis: usize,
    /// The regularisation is the smallest on the ladder for which the peak leader and
    /// follower accelerations grow by at most this fraction.
    pub max_accel_growth: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options { max_basis: 300, max_accel_growth: 0.02 }
    }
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

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RefineError {
    #[error("refining needs a chain of at least 3 robots, got {0}")]
    TooFewAgents(usize),
    #[error("the start state has {got} robots but the chain has {expected}")]
    StartMismatch { expected: usize, got: usize },
    #[error("the time step must be finite and positive, got {0} s")]
    BadStep(f64),
    #[error("the chain is unstable at Courant number {0}: the refinement needs c dt/h <= 1")]
    Unstable(f64),
}

/// The plan corrected for `chain`, started from the chain state `(positions,
/// velocities)` (agent order; the state the simulator starts from or hands over at).
///
/// Returns the plan unchanged (with a report) when it cannot be improved within the
/// acceleration bound.
pub fn refine(
    plan: Plan,
    chain: Chain,
    positions: &[[f64; 3]],
    velocities: &[[f64; 3]],
    opts: &Options,
) -> Result<Plan, RefineError> {
    let plan = plan.without_corrections();
    let n = chain.n_agents;
    if n < 3 {
        return Err(RefineError::TooFewAgents(n));
    }
    for got in [positions.len(), velocities.len()] {
        if got != n {
            return Err(RefineError::StartMismatch { expected: n, got });
        }
    }
    let dt = chain.dt_secs;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(RefineError::BadStep(dt));
    }
    let c = plan.wave_speed();
    let h = 1.0 / (n as f64 - 1.0);
    let gain = (c / h) * (c / h);
    let nu = dt * c / h;
    if nu > 1.0 + 1e-12 {
        return Err(RefineError::Unstable(nu));
    }
    let n_a = arrival_step(plan.t_arrive_secs(), dt);
    let targets = plan.target_points(n);
    let base = LeaderTables::new(&plan, &targets, n_a, dt);
    let w0: Vec<[f64; 3]> = positions.iter().zip(&targets).map(|(z, p)| sub(*z, *p)).collect();
    let before = run_chain(gain, dt, n_a, &w0, velocities, &|k| base.deviation(k));
    let modes = Modes::new(n - 2, nu, dt);
    let r0 = modes.state(&before);
    let residual_before = modes.bound(&r0);
    let leader_before = base.accel_max();
    let mut report = RefineReport {
        basis: [0, 0],
        arrival_step: n_a as u64,
        residual_before,
        residual_after: residual_before,
        correction_max: 0.0,
        correction_accel_max: 0.0,
        leader_accel_max: [leader_before; 2],
        follower_accel_max: [before.accel_max; 2],
        ridge: f64::INFINITY,
    };
    if residual_before == 0.0 {
        return Ok(plan.with_corrections([None, None], report));
    }

    // The basis of each leader that can move before arrival.
    let omega_max = modes.theta[modes.m - 1] / dt;
    let mut bases: Vec<Basis> = [End::Left, End::Right]
        .into_iter()
        .filter_map(|end| Basis::new(end, plan.settle_secs(end), dt, omega_max, opts.max_basis))
        .collect();
    let mut offset = 0;
    for b in &mut bases {
        b.offset = offset;
        offset += b.len;
    }
    if bases.is_empty() {
        return Ok(plan.with_corrections([None, None], report));
    }
    let a = response_matrix(&modes, &bases, n_a, gain, dt);
    // `a^T a` as a blocked product (`tr_mul` takes one dot product per entry: at N = 1000
    // that was a third of the refinement).
    let at = a.transpose();
    let gram = &at * &a;
    let eig = SymmetricEigen::new(gram);
    let lambda: Vec<f64> = eig.eigenvalues.iter().map(|l| l.max(0.0)).collect();
    let lambda_max = lambda.iter().cloned().fold(0.0, f64::max);
    if lambda_max <= 0.0 {
        return Ok(plan.with_corrections([None, None], report));
    }
    let projected = eig.eigenvectors.tr_mul(&(&at * &r0));
    // The two-sided plan's leaders share one basis: sample it once.
    let mut tables: Vec<Rc<DMatrix<f64>>> = Vec::new();
    for b in &bases {
        let same = bases.iter().zip(&tables).find(|(o, _)| o.same_samples(b)).map(|(_, t)| Rc::clone(t));
        tables.push(same.unwrap_or_else(|| Rc::new(b.accel_table(dt))));
    }

    // The ridge ladder: predicted residual and leader effort per rung (cheap), then the
    // follower effort and the model's own residual for the best rungs (one chain run each).
    // Every rung's coefficients (3 columns per rung), predicted state and correction
    // accelerations come out of one matrix product each.
    let ridges: Vec<f64> = (-16..=-1).map(|e| 10f64.powf(f64::from(e))).collect();
    let scaled = DMatrix::from_fn(lambda.len(), 3 * ridges.len(), |i, col| {
        -projected[(i, col % 3)] / (lambda[i] + ridges[col / 3] * lambda_max)
    });
    let y_all = &eig.eigenvectors * scaled;
    let predicted_all = &a * &y_all;
    let accel_all: Vec<DMatrix<f64>> =
        bases.iter().zip(&tables).map(|(b, t)| t.as_ref() * y_all.rows(b.offset, b.len)).collect();
    let mut rungs = Vec::new();
    for (i, &ridge) in ridges.iter().enumerate() {
        let cols = 3 * i..3 * i + 3;
        let leader = base.accel_max_with(&bases, &accel_all, cols.clone());
        if leader <= leader_before * (1.0 + opts.max_accel_growth) {
            let mut predicted = predicted_all.columns(cols.start, 3).into_owned();
            predicted += &r0;
            rungs.push((modes.bound(&predicted), ridge, cols, leader));
        }
    }
    rungs.sort_by(|x, y| x.0.total_cmp(&y.0));
    for (_, ridge, cols, leader) in rungs.into_iter().take(4) {
        let corrections = corrections_of(&bases, &y_all.columns(cols.start, 3));
        // The corrections as the plan will evaluate them, at the steps 0 ..= n_a.
        let evals: Vec<Vec<Jet3>> =
            corrections.iter().map(|c| (0..=n_a).map(|k| c.eval(k as f64 * dt)).collect()).collect();
        let deviation = |k: usize| {
            let (mut l, mut r) = base.deviation(k);
            for (b, e) in bases.iter().zip(&evals) {
                let dst = if b.end == End::Left { &mut l } else { &mut r };
                for d in 0..3 {
                    dst[d] += e[k][d].v;
                }
            }
            (l, r)
        };
        let after = run_chain(gain, dt, n_a, &w0, velocities, &deviation);
        let residual = modes.bound(&modes.state(&after));
        if after.accel_max > before.accel_max * (1.0 + opts.max_accel_growth) || residual >= residual_before {
            continue;
        }
        let (mut du, mut ddu) = (0.0f64, 0.0f64);
        for j in evals.iter().flatten() {
            du = du.max(norm2([j[0].v, j[1].v, j[2].v]));
            ddu = ddu.max(norm2([j[0].dd, j[1].dd, j[2].dd]));
        }
        let (du, ddu) = (du.sqrt(), ddu.sqrt());
        report.basis = [End::Left, End::Right].map(|end| bases.iter().find(|b| b.end == end).map_or(0, |b| b.len));
        report.residual_after = residual;
        report.correction_max = du;
        report.correction_accel_max = ddu;
        report.leader_accel_max[1] = leader;
        report.follower_accel_max[1] = after.accel_max;
        report.ridge = ridge;
        let mut slots = [None, None];
        for (b, corr) in bases.iter().zip(corrections) {
            slots[b.end as usize] = Some(corr);
        }
        return Ok(plan.with_corrections(slots, report));
    }
    Ok(plan.with_corrections([None, None], report))
}

/// The first step at or after `t_secs` (the same rounding as the run's windows).
fn arrival_step(t_secs: f64, dt_secs: f64) -> usize {
    wavechain_config::first_step_at(t_secs, dt_secs) as usize
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| a[i] - b[i])
}

fn norm(a: [f64; 3]) -> f64 {
    norm2(a).sqrt()
}

/// The squared norm: peaks are taken on it and rooted once (the root is monotone and
/// correctly rounded, so the peak is the same number).
fn norm2(a: [f64; 3]) -> f64 {
    a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
}

/// The continuum plan's leader deviations `u(t_k) - p_end` and accelerations at the steps
/// `0 ..= n_a`.
struct LeaderTables {
    deviation: [Vec<[f64; 3]>; 2],
    accel: [Vec<[f64; 3]>; 2],
}

impl LeaderTables {
    fn new(plan: &Plan, targets: &[[f64; 3]], n_a: usize, dt: f64) -> LeaderTables {
        let n = targets.len();
        let table = |end: End, p: [f64; 3]| {
            let s: Vec<_> = (0..=n_a).map(|k| plan.leader(end, k as f64 * dt)).collect();
            (s.iter().map(|s| sub(s.position, p)).collect(), s.iter().map(|s| s.acceleration).collect())
        };
        let (dl, al) = table(End::Left, targets[0]);
        let (dr, ar) = table(End::Right, targets[n - 1]);
        LeaderTables { deviation: [dl, dr], accel: [al, ar] }
    }

    fn deviation(&self, k: usize) -> ([f64; 3], [f64; 3]) {
        (self.deviation[0][k], self.deviation[1][k])
    }

    fn accel_max(&self) -> f64 {
        self.accel.iter().flatten().map(|a| norm(*a)).fold(0.0, f64::max)
    }

    /// Peak leader acceleration with the corrections whose accelerations at the steps
    /// `1 ..= samples` are the columns `cols` of `extra` (one matrix per basis).
    fn accel_max_with(&self, bases: &[Basis], extra: &[DMatrix<f64>], cols: Range<usize>) -> f64 {
        let mut peak = 0.0f64;
        for end in [End::Left, End::Right] {
            let base = &self.accel[end as usize];
            let extra = bases.iter().zip(extra).find(|(b, _)| b.end == end).map(|(_, e)| e.columns(cols.start, 3));
            for (k, a) in base.iter().enumerate() {
                let mut a = *a;
                if let Some(extra) = &extra {
                    if (1..=extra.nrows()).contains(&k) {
                        for d in 0..3 {
                            a[d] += extra[(k - 1, d)];
                        }
                    }
                }
                peak = peak.max(norm2(a));
            }
        }
        peak.sqrt()
    }
}

/// What [`run_chain`] leaves at its last step.
struct ChainRun {
    /// Deviations of every robot (leaders included).
    w: Vec<[f64; 3]>,
    /// Full-step velocities.
    v: Vec<[f64; 3]>,
    /// Peak follower acceleration over the steps run.
    accel_max: f64,
}

/// The chain's Verlet recursion on the deviations `w = z - p` (the discrete-exact
/// forcing cancels), in the order of `agent::integrate`: half kick and drift, the
/// leaders' step-(k+1) deviations, the law, half kick.
fn run_chain(
    gain: f64,
    dt: f64,
    steps: usize,
    w0: &[[f64; 3]],
    v0: &[[f64; 3]],
    leaders: &dyn Fn(usize) -> ([f64; 3], [f64; 3]),
) -> ChainRun {
    let n = w0.len();
    let mut w = w0.to_vec();
    let mut v = v0.to_vec();
    let mut a = vec![[0.0; 3]; n];
    let half = 0.5 * dt;
    (w[0], w[n - 1]) = leaders(0);
    let law = |w: &[[f64; 3]], j: usize| -> [f64; 3] {
        std::array::from_fn(|i| gain * ((w[j + 1][i] - w[j][i]) - (w[j][i] - w[j - 1][i])))
    };
    let mut peak = 0.0f64;
    for (j, aj) in a.iter_mut().enumerate().take(n - 1).skip(1) {
        *aj = law(&w, j);
        peak = peak.max(norm2(*aj));
    }
    let mut vh = vec![[0.0; 3]; n];
    for k in 0..steps {
        for j in 1..n - 1 {
            for i in 0..3 {
                vh[j][i] = v[j][i] + half * a[j][i];
                w[j][i] += dt * vh[j][i];
            }
        }
        (w[0], w[n - 1]) = leaders(k + 1);
        for j in 1..n - 1 {
            a[j] = law(&w, j);
            peak = peak.max(norm2(a[j]));
            for i in 0..3 {
                v[j][i] = vh[j][i] + half * a[j][i];
            }
        }
    }
    ChainRun { w, v, accel_max: peak.sqrt() }
}

/// The normal modes of the M followers with both leaders held:
/// `phi_k(j) = sqrt(2/(M+1)) sin(j k pi/(M+1))`, `lambda_k = 4 K sin^2(k pi/(2(M+1)))`; a
/// mode's Verlet recursion is a rotation by `theta_k`, `sin(theta_k/2) = nu sin(k pi/(2(M+1)))`.
///
/// A chain state is written per dimension as `2M` numbers: for each mode its position
/// `xi_k` and its velocity scaled by `dt/sin(theta_k)`. After arrival (leaders at rest)
/// mode k then oscillates with the amplitude `|(xi_k, eta_k dt/sin theta_k)|`, so this
/// is the norm the least squares minimises.
struct Modes {
    m: usize,
    /// `sin(q pi/(M+1))`, `q = 0 .. 2(M+1)`.
    sines: Vec<f64>,
    scale: f64,
    theta: Vec<f64>,
    dt: f64,
}

impl Modes {
    fn new(m: usize, nu: f64, dt: f64) -> Modes {
        let period = 2 * (m + 1);
        let sines = (0..period).map(|q| (q as f64 * PI / (m + 1) as f64).sin()).collect();
        let theta = (1..=m).map(|k| 2.0 * (nu * (k as f64 * PI / period as f64).sin()).min(1.0).asin()).collect();
        Modes { m, sines, scale: (2.0 / (m + 1) as f64).sqrt(), theta, dt }
    }

    /// `phi_k(j)`, k and j 1-based.
    fn phi(&self, k: usize, j: usize) -> f64 {
        self.scale * self.sines[(j * k) % self.sines.len()]
    }

    /// The followers' state in modal coordinates: column d is dimension d.
    fn state(&self, run: &ChainRun) -> DMatrix<f64> {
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
    fn bound(&self, r: &DMatrix<f64>) -> f64 {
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
struct Basis {
    end: End,
    settle: f64,
    len: usize,
    samples: usize,
    /// First column of this leader's block in the response matrix.
    offset: usize,
}

impl Basis {
    fn new(end: End, settle: f64, dt: f64, omega_max: f64, max_basis: usize) -> Option<Basis> {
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
    fn same_samples(&self, other: &Basis) -> bool {
        (self.settle, self.len, self.samples) == (other.settle, other.len, other.samples)
    }

    fn g(&self) -> f64 {
        PI / self.settle
    }

    /// Column weight: about the basis function's peak acceleration, so that the ridge
    /// penalises the correction's acceleration.
    fn weight(&self, m: usize) -> f64 {
        let w = (m as f64 + 4.0) * self.g();
        w * w
    }

    /// Second derivatives of the basis functions (divided by their weights) at steps
    /// `1 ..= samples`.
    fn accel_table(&self, dt: f64) -> DMatrix<f64> {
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
fn corrections_of<S: RawStorage<f64, Dyn, Dyn>>(bases: &[Basis], y: &Matrix<f64, Dyn, Dyn, S>) -> Vec<Correction> {
    bases
        .iter()
        .map(|b| Correction {
            settle_secs: b.settle,
            coefficients: (0..b.len).map(|m| std::array::from_fn(|d| y[(b.offset + m, d)] / b.weight(m + 1))).collect(),
        })
        .collect()
}

/// `sum_{j=1}^{J} e^{i alpha j}`.
fn geometric(alpha: f64, terms: usize) -> Complex<f64> {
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
fn response_matrix(modes: &Modes, bases: &[Basis], n_a: usize, gain: f64, dt: f64) -> DMatrix<f64> {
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
fn turned_sums(b: &Basis, theta: f64, turn: Complex<f64>, dt: f64) -> Vec<Complex<f64>> {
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

    /// The chain driven by the refined plan's own leaders (`Plan::leader`: the continuum
    /// plan plus `Correction::eval`) must leave the residual and the follower peak the
    /// report gives.
    #[test]
    fn refined_plan_leaves_the_reported_residual() {
        for (preset, method) in [("circle", "two-sided"), ("knot", "one-sided")] {
            let n = 60;
            let source = wavechain_config::Source {
                preset: Some(preset.to_string()),
                file: None,
                overrides: vec![("agents".into(), n.to_string()), ("method".into(), method.into())],
            };
            let s = wavechain_config::load(&source).expect("preset loads");
            let plan = crate::scenario::plan(&s).expect("preset plans");
            let (positions, velocities) = plan.start_state(n);
            let chain = Chain { n_agents: n, dt_secs: s.dt_secs() };
            let plan = refine(plan, chain, &positions, &velocities, &Options::default()).expect("refines");
            let report = plan.refinement().expect("a report").clone();
            assert!(report.residual_after < 1e-2 * report.residual_before, "{preset}: {report:?}");
            let (c, dt) = (plan.wave_speed(), chain.dt_secs);
            let h = 1.0 / (n as f64 - 1.0);
            let targets = plan.target_points(n);
            let w0: Vec<[f64; 3]> = positions.iter().zip(&targets).map(|(z, p)| sub(*z, *p)).collect();
            let leaders = |k: usize| {
                let t = k as f64 * dt;
                (
                    sub(plan.leader(End::Left, t).position, targets[0]),
                    sub(plan.leader(End::Right, t).position, targets[n - 1]),
                )
            };
            let n_a = report.arrival_step as usize;
            let run = run_chain((c / h) * (c / h), dt, n_a, &w0, &velocities, &leaders);
            let modes = Modes::new(n - 2, dt * c / h, dt);
            let residual = modes.bound(&modes.state(&run));
            let diff = (residual - report.residual_after).abs();
            assert!(diff <= 1e-6 * report.residual_after, "{preset}: {residual} vs {}", report.residual_after);
            assert!((run.accel_max - report.follower_accel_max[1]).abs() <= 1e-9 * run.accel_max);
        }
    }

    #[test]
    fn geometric_sum_matches_direct_sum() {
        for alpha in [0.0, 1e-13, 0.3, -2.0, 2.0 * PI, 3.1] {
            let direct: Complex<f64> = (1..=57).map(|j| Complex::from_polar(1.0, alpha * j as f64)).sum();
            let closed = geometric(alpha, 57);
            assert!((direct - closed).norm() < 1e-10, "alpha {alpha}: {direct} vs {closed}");
        }
    }

    /// The closed-form response matrix against the recursion, column by column.
    #[test]
    fn response_matrix_matches_the_recursion() {
        let (n, c, nu) = (12usize, 2.0, 0.5);
        let h = 1.0 / (n as f64 - 1.0);
        let (gain, dt) = ((c / h) * (c / h), nu * h / c);
        let n_a = 60;
        let modes = Modes::new(n - 2, nu, dt);
        let bases = [
            Basis { end: End::Left, settle: 40.5 * dt, len: 5, samples: 40, offset: 0 },
            Basis { end: End::Right, settle: 60.0 * dt, len: 4, samples: 59, offset: 5 },
        ];
        let a = response_matrix(&modes, &bases, n_a, gain, dt);
        for b in &bases {
            for mm in 1..=b.len {
                let corr = Correction {
                    settle_secs: b.settle,
                    coefficients: (1..=b.len)
                        .map(|q| if q == mm { [1.0 / b.weight(mm), 0.0, 0.0] } else { [0.0; 3] })
                        .collect(),
                };
                let leaders = |k: usize| {
                    let u = [corr.eval(k as f64 * dt)[0].v, 0.0, 0.0];
                    if b.end == End::Left {
                        (u, [0.0; 3])
                    } else {
                        ([0.0; 3], u)
                    }
                };
                let run = run_chain(gain, dt, n_a, &vec![[0.0; 3]; n], &vec![[0.0; 3]; n], &leaders);
                let state = modes.state(&run);
                let r = state.column(0);
                let col = a.column(b.offset + mm - 1);
                let scale = r.norm().max(1e-300);
                assert!((r - col).norm() < 1e-9 * scale, "{:?} m={mm}: {r} vs {col}", b.end);
            }
        }
    }
}
