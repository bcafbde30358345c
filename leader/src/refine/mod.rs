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

mod modal;

use std::ops::Range;
use std::rc::Rc;

use nalgebra::{DMatrix, SymmetricEigen};

pub use crate::correction::{Correction, RefineReport};
use crate::jet::Jet3;
use crate::plan::{End, Plan};
use modal::{corrections_of, response_matrix, Basis, Modes};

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
    let Model { n, dt, gain, nu } = Model::new(&plan, chain, positions, velocities)?;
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
    let bases = leader_bases(&plan, &modes, dt, opts.max_basis);
    if bases.is_empty() {
        return Ok(plan.with_corrections([None, None], report));
    }
    let a = response_matrix(&modes, &bases, n_a, gain, dt);
    let Some(ladder) = Ladder::solve(&a, &r0, &bases, dt) else {
        return Ok(plan.with_corrections([None, None], report));
    };
    let fit = Fit { gain, dt, n_a, w0: &w0, v0: velocities, base: &base, modes: &modes, bases: &bases };
    let rungs = ladder.rungs(&fit, &r0, leader_before, opts);
    for (_, ridge, cols, leader) in rungs.into_iter().take(4) {
        if let Some(slots) = fit.check_rung(&ladder.y_all, cols, &before, opts, &mut report) {
            report.leader_accel_max[1] = leader;
            report.ridge = ridge;
            return Ok(plan.with_corrections(slots, report));
        }
    }
    Ok(plan.with_corrections([None, None], report))
}

/// The chain model's constants, checked.
struct Model {
    n: usize,
    dt: f64,
    /// `K = (c/h)^2`.
    gain: f64,
    /// The Courant number `c dt/h`.
    nu: f64,
}

impl Model {
    fn new(plan: &Plan, chain: Chain, positions: &[[f64; 3]], velocities: &[[f64; 3]]) -> Result<Model, RefineError> {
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
        Ok(Model { n, dt, gain, nu })
    }
}

/// The basis of each leader that can move before arrival, with their column offsets.
fn leader_bases(plan: &Plan, modes: &Modes, dt: f64, max_basis: usize) -> Vec<Basis> {
    let omega_max = modes.theta[modes.m - 1] / dt;
    let mut bases: Vec<Basis> = [End::Left, End::Right]
        .into_iter()
        .filter_map(|end| Basis::new(end, plan.settle_secs(end), dt, omega_max, max_basis))
        .collect();
    let mut offset = 0;
    for b in &mut bases {
        b.offset = offset;
        offset += b.len;
    }
    bases
}

/// The ridge ladder solved at once: every rung's coefficients (3 columns per rung),
/// predicted state and correction accelerations out of one matrix product each.
struct Ladder {
    ridges: Vec<f64>,
    y_all: DMatrix<f64>,
    predicted_all: DMatrix<f64>,
    accel_all: Vec<DMatrix<f64>>,
}

impl Ladder {
    /// `None` when the response matrix is zero (nothing to fit).
    fn solve(a: &DMatrix<f64>, r0: &DMatrix<f64>, bases: &[Basis], dt: f64) -> Option<Ladder> {
        // `a^T a` as a blocked product (`tr_mul` takes one dot product per entry: at N = 1000
        // that was a third of the refinement).
        let at = a.transpose();
        let gram = &at * a;
        let eig = SymmetricEigen::new(gram);
        let lambda: Vec<f64> = eig.eigenvalues.iter().map(|l| l.max(0.0)).collect();
        let lambda_max = lambda.iter().cloned().fold(0.0, f64::max);
        if lambda_max <= 0.0 {
            return None;
        }
        let projected = eig.eigenvectors.tr_mul(&(&at * r0));
        // The two-sided plan's leaders share one basis: sample it once.
        let mut tables: Vec<Rc<DMatrix<f64>>> = Vec::new();
        for b in bases {
            let same = bases.iter().zip(&tables).find(|(o, _)| o.same_samples(b)).map(|(_, t)| Rc::clone(t));
            tables.push(same.unwrap_or_else(|| Rc::new(b.accel_table(dt))));
        }
        let ridges: Vec<f64> = (-16..=-1).map(|e| 10f64.powf(f64::from(e))).collect();
        let scaled = DMatrix::from_fn(lambda.len(), 3 * ridges.len(), |i, col| {
            -projected[(i, col % 3)] / (lambda[i] + ridges[col / 3] * lambda_max)
        });
        let y_all = &eig.eigenvectors * scaled;
        let predicted_all = a * &y_all;
        let accel_all: Vec<DMatrix<f64>> =
            bases.iter().zip(&tables).map(|(b, t)| t.as_ref() * y_all.rows(b.offset, b.len)).collect();
        Some(Ladder { ridges, y_all, predicted_all, accel_all })
    }

    /// The rungs within the leaders' acceleration bound, best predicted residual first:
    /// `(predicted residual, ridge, columns, peak leader acceleration)`. Cheap: no chain
    /// run, which only the best rungs get ([`Fit::check_rung`]).
    fn rungs(&self, fit: &Fit, r0: &DMatrix<f64>, leader_before: f64, opts: &Options) -> Vec<Rung> {
        let mut rungs = Vec::new();
        for (i, &ridge) in self.ridges.iter().enumerate() {
            let cols = 3 * i..3 * i + 3;
            let leader = fit.base.accel_max_with(fit.bases, &self.accel_all, cols.clone());
            if leader <= leader_before * (1.0 + opts.max_accel_growth) {
                let mut predicted = self.predicted_all.columns(cols.start, 3).into_owned();
                predicted += r0;
                rungs.push((fit.modes.bound(&predicted), ridge, cols, leader));
            }
        }
        rungs.sort_by(|x, y| x.0.total_cmp(&y.0));
        rungs
    }
}

/// A rung of the ladder: `(predicted residual, ridge, columns, peak leader acceleration)`.
type Rung = (f64, f64, Range<usize>, f64);

/// What checking a rung on the chain model needs.
struct Fit<'a> {
    gain: f64,
    dt: f64,
    n_a: usize,
    w0: &'a [[f64; 3]],
    v0: &'a [[f64; 3]],
    base: &'a LeaderTables,
    modes: &'a Modes,
    bases: &'a [Basis],
}

impl Fit<'_> {
    /// The corrections of the rung at columns `cols` of `y_all`, run on the chain model:
    /// `None` if the follower acceleration grows past the bound or the residual does not
    /// shrink; else the corrections by leader, with `report`'s correction and follower
    /// figures filled in.
    fn check_rung(
        &self,
        y_all: &DMatrix<f64>,
        cols: Range<usize>,
        before: &ChainRun,
        opts: &Options,
        report: &mut RefineReport,
    ) -> Option<[Option<Correction>; 2]> {
        let (dt, n_a, bases) = (self.dt, self.n_a, self.bases);
        let corrections = corrections_of(bases, &y_all.columns(cols.start, 3));
        // The corrections as the plan will evaluate them, at the steps 0 ..= n_a.
        let evals: Vec<Vec<Jet3>> =
            corrections.iter().map(|c| (0..=n_a).map(|k| c.eval(k as f64 * dt)).collect()).collect();
        let deviation = |k: usize| {
            let (mut l, mut r) = self.base.deviation(k);
            for (b, e) in bases.iter().zip(&evals) {
                let dst = if b.end == End::Left { &mut l } else { &mut r };
                for d in 0..3 {
                    dst[d] += e[k][d].v;
                }
            }
            (l, r)
        };
        let after = run_chain(self.gain, dt, n_a, self.w0, self.v0, &deviation);
        let residual = self.modes.bound(&self.modes.state(&after));
        if after.accel_max > before.accel_max * (1.0 + opts.max_accel_growth) || residual >= report.residual_before {
            return None;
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
        report.follower_accel_max[1] = after.accel_max;
        let mut slots = [None, None];
        for (b, corr) in bases.iter().zip(corrections) {
            slots[b.end as usize] = Some(corr);
        }
        Some(slots)
    }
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

#[cfg(test)]
mod tests {
    use super::*;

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
