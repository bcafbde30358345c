//! Per-agent error and effort accounting, done by whoever steps the agent (a follower
//! process, a leader process, or the simulator) with the same code, and combined in agent
//! order so every mode reports the same numbers.
//!
//! The tracking error of agent j is `|z_j - p_j|` (Euclidean over the dims). It is read
//! over windows, not at one instant: with `cT = 2` an error injected at `t = 0` can be
//! invisible exactly at `t = T`.

/// Error windows, in steps: `[T, T + 2/c]` ("window", the headline), then
/// `[T + 2/c, T + 4/c]` and `[T + 4/c, T + 6/c]` for the post-arrival studies.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Windows {
    pub arrive_step: u64,
    pub bounds: [[u64; 2]; 3],
}

pub const WINDOW_NAMES: [&str; 3] = ["window", "late_window", "later_window"];

impl Windows {
    pub fn new(t_arrive_secs: f64, wave_speed: f64, dt_secs: f64) -> Windows {
        let tol = 1e-9;
        let first = |t: f64| (t / dt_secs - tol).ceil().max(0.0) as u64;
        let last = |t: f64| (t / dt_secs + tol).floor().max(0.0) as u64;
        let cross = 2.0 / wave_speed;
        let bounds = std::array::from_fn(|i| {
            let lo = t_arrive_secs + cross * i as f64;
            [first(lo), last(lo + cross)]
        });
        Windows { arrive_step: (t_arrive_secs / dt_secs).round() as u64, bounds }
    }

    /// Whether the error at `step` is accounted: the arrival step, or a step inside a
    /// window (the same at every agent: a chain stepped in one loop asks once a step).
    #[inline]
    pub fn wants(&self, step: u64) -> bool {
        step == self.arrive_step || self.active(step).iter().any(|&a| a)
    }

    /// Which windows hold `step`.
    #[inline]
    pub fn active(&self, step: u64) -> [bool; 3] {
        self.bounds.map(|b| step >= b[0] && step <= b[1])
    }
}

/// Max and sum of squares over the samples of one window, kept as squares: a sample is
/// the squared error `q = |z - p|^2`, so no square root is taken per agent and step (a
/// root per agent and step is a visible share of the simulator's stepping inside the
/// windows). The window's max is `sqrt(max q)` ([`ErrorAcc::max`]): the same bits as the
/// max over the norms, since the root is monotone and correctly rounded (as for
/// [`PeakSq`]). The sum of squares is the sum of the `q` themselves, one rounding fewer
/// than squaring the rounded norm (`sum sqrt(q)^2` differs in the last bits).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct ErrorAcc {
    /// The largest squared error (`max q`).
    pub max_sq: f64,
    /// `sum q`.
    pub sum_sq: f64,
    pub count: u64,
}

impl ErrorAcc {
    /// Account one squared error.
    #[inline(always)]
    fn add(&mut self, q: f64) {
        self.max_sq = running_max(self.max_sq, q);
        self.sum_sq += q;
        self.count += 1;
    }
    /// Combine another accumulator into this one.
    pub fn merge(&mut self, o: &ErrorAcc) {
        self.max_sq = self.max_sq.max(o.max_sq);
        self.sum_sq += o.sum_sq;
        self.count += o.count;
    }
    /// The window's largest error, `max |z - p|` (0 before any sample).
    pub fn max(&self) -> f64 {
        self.max_sq.sqrt()
    }
    pub fn rms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        }
    }
}

/// One agent's accounting over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct AgentMetrics {
    /// `|z_j - p_j|` at the step nearest T (negative until observed).
    pub at_arrival: f64,
    pub windows: [ErrorAcc; 3],
    /// Peak `|a_j|` over the run.
    pub accel_max: f64,
    /// Last step observed.
    pub last_step: u64,
}

impl AgentMetrics {
    pub fn new() -> AgentMetrics {
        AgentMetrics { at_arrival: -1.0, ..AgentMetrics::default() }
    }

    /// Account for the agent's state at `step`.
    #[inline]
    pub fn observe(&mut self, w: &Windows, step: u64, position: [f64; 3], target: [f64; 3], accel: [f64; 3]) {
        self.observe_error(w, step, position, target);
        self.accel_max = self.accel_max.max(norm(accel));
        self.last_step = step;
    }

    /// The error part of [`AgentMetrics::observe`]: at the arrival step and in the
    /// windows (nothing at any other step, see [`Windows::wants`]).
    #[inline]
    pub fn observe_error(&mut self, w: &Windows, step: u64, position: [f64; 3], target: [f64; 3]) {
        if w.wants(step) {
            self.account_error(step == w.arrive_step, w.active(step), position, target);
        }
    }

    /// [`AgentMetrics::observe_error`] for a whole chain at `step` (agent order, each
    /// agent's accounting on its own: the same numbers), the windows looked up once.
    /// Returns the largest of the errors it accounted, `max_j |z_j - p_j|` (as
    /// `sqrt(max_j q_j)`, the max folded from 0 with [`running_max`]: the bits of
    /// `sim::max_error`), or `None` if `step` is not accounted: a caller that needs the
    /// chain's largest error at this step against the same targets (the simulator's leg
    /// windows) takes it from here instead of computing every error again. Always
    /// inlined: the simulator's AVX2 build of its step (`sim::wide`) compiles it with the
    /// step only then (left to itself, the compiler called the baseline build).
    #[inline(always)]
    pub fn observe_errors(
        metrics: &mut [AgentMetrics],
        w: &Windows,
        step: u64,
        positions: impl Iterator<Item = [f64; 3]>,
        targets: &[[f64; 3]],
    ) -> Option<f64> {
        if !w.wants(step) {
            return None;
        }
        let (arrival, active) = (step == w.arrive_step, w.active(step));
        let mut largest_sq = 0.0f64;
        let pairs = metrics.iter_mut().zip(positions).zip(targets);
        // A step inside one window only (all but the windows' first and last steps and the
        // arrival) runs a loop without the per-agent tests of which windows are on: the
        // same additions as `account_error` makes.
        let only = match (arrival, active) {
            (false, [true, false, false]) => Some(0),
            (false, [false, true, false]) => Some(1),
            (false, [false, false, true]) => Some(2),
            _ => None,
        };
        if let Some(i) = only {
            for ((m, x), p) in pairs {
                let q = error_sq(x, *p);
                m.windows[i].add(q);
                largest_sq = running_max(largest_sq, q);
            }
        } else {
            for ((m, x), p) in pairs {
                largest_sq = running_max(largest_sq, m.account_error(arrival, active, x, *p));
            }
        }
        Some(largest_sq.sqrt())
    }

    /// Account one error; returns its square `q`.
    #[inline(always)]
    fn account_error(&mut self, arrival: bool, active: [bool; 3], position: [f64; 3], target: [f64; 3]) -> f64 {
        let q = error_sq(position, target);
        if arrival {
            self.at_arrival = q.sqrt();
        }
        for (acc, on) in self.windows.iter_mut().zip(active) {
            if on {
                acc.add(q);
            }
        }
        q
    }

    /// The effort part of [`AgentMetrics::observe`] over a stretch of steps at once,
    /// `peak` being the [`PeakSq`] of their accelerations, and `last_step` the stretch's
    /// last step: the same numbers as observing each step.
    #[inline]
    pub fn observe_effort(&mut self, peak: PeakSq, last_step: u64) {
        self.accel_max = self.accel_max.max(peak.peak());
        self.last_step = last_step;
    }
}

/// The peak `|a|` over a stretch of steps, kept as the peak of `|a|^2`: one square root
/// at the end instead of one a step, and the same bits as `max` over the norms, since the
/// square root is monotone and correctly rounded (`sqrt(max(p, q)) = max(sqrt p, sqrt q)`,
/// NaNs ignored by `max` alike).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PeakSq(f64);

impl PeakSq {
    #[inline(always)]
    pub fn add(&mut self, v: [f64; 3]) {
        self.0 = running_max(self.0, norm_sq(v));
    }

    /// `max |a|` so far (0 before any sample).
    #[inline]
    pub fn peak(self) -> f64 {
        self.0.sqrt()
    }
}

/// `acc.max(x)` for a running maximum `acc` that is never NaN (it starts at a number and
/// only ever takes a larger `x`): the same bits as `f64::max`, which skips a NaN `x` as
/// this does, and on x86 one compare-and-select instead of `f64::max`'s NaN-aware
/// sequence, whose latency sits on the loop-carried chain of a chain-wide maximum. The
/// two differ only for a NaN `acc`, or for `acc` and `x` zeros of opposite signs: the
/// errors and squared norms folded here are never -0 and the folds start at +0.
#[inline(always)]
pub fn running_max(acc: f64, x: f64) -> f64 {
    if x > acc {
        x
    } else {
        acc
    }
}

#[inline]
pub fn norm(v: [f64; 3]) -> f64 {
    norm_sq(v).sqrt()
}

/// The squared tracking error `|z - p|^2`, what the windows accumulate.
#[inline(always)]
pub fn error_sq(position: [f64; 3], target: [f64; 3]) -> f64 {
    norm_sq(std::array::from_fn(|i| position[i] - target[i]))
}

/// `|v|^2`, the square [`norm`] takes the root of.
#[inline(always)]
pub fn norm_sq(v: [f64; 3]) -> f64 {
    v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
}

/// The chain's figures, combined from per-agent accounting in agent order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChainMetrics {
    pub at_arrival_max: f64,
    pub at_arrival_rms: f64,
    pub windows: [ErrorAcc; 3],
    pub follower_accel_max: f64,
    pub leader_accel_max: f64,
}

impl ChainMetrics {
    pub fn combine(agents: &[AgentMetrics]) -> ChainMetrics {
        let n = agents.len();
        let mut m = ChainMetrics::default();
        let mut sq = 0.0;
        let mut seen = 0usize;
        for (j, a) in agents.iter().enumerate() {
            if a.at_arrival >= 0.0 {
                m.at_arrival_max = m.at_arrival_max.max(a.at_arrival);
                sq += a.at_arrival * a.at_arrival;
                seen += 1;
            }
            for (acc, w) in m.windows.iter_mut().zip(&a.windows) {
                acc.merge(w);
            }
            if j == 0 || j + 1 == n {
                m.leader_accel_max = m.leader_accel_max.max(a.accel_max);
            } else {
                m.follower_accel_max = m.follower_accel_max.max(a.accel_max);
            }
        }
        if seen > 0 {
            m.at_arrival_rms = (sq / seen as f64).sqrt();
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::{error_sq, norm, norm_sq, running_max, AgentMetrics, ErrorAcc, Windows};

    /// `running_max` folds give `f64::max`'s bits over what the accounting folds (errors,
    /// squared norms: numbers >= +0, the infinities, NaNs), from the folds' +0 start.
    #[test]
    fn running_max_is_f64_max_on_the_accounted_values() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let special = [0.0, f64::INFINITY, f64::NAN, f64::MIN_POSITIVE, 1e-320, f64::MAX];
        for _ in 0..2000 {
            let len = rng.random_range(0..40);
            let xs: Vec<f64> = (0..len)
                .map(|_| match rng.random_range(0..4) {
                    0 => special[rng.random_range(0..special.len())],
                    // As the accounting makes them: a norm and a squared norm.
                    1 => norm([rng.random_range(-1e3..1e3), rng.random_range(-1.0..1.0), -0.0]),
                    2 => norm_sq([f64::NAN, 1.0, 2.0]),
                    _ => norm_sq([rng.random_range(-1e200..1e200), 0.0, rng.random_range(-1.0..1.0)]),
                })
                .collect();
            let ours = xs.iter().fold(0.0, |a, &x| running_max(a, x));
            let std = xs.iter().fold(0.0, |a: f64, &x| a.max(x));
            assert_eq!(ours.to_bits(), std.to_bits(), "{xs:?}");
            assert!(!ours.is_nan());
        }
    }

    /// A window's max kept as `sqrt(max q)` has the bits of the max over the norms, from
    /// the same samples (the max over the norms), and its sum of
    /// squares is the sum of the `q` in order.
    #[test]
    fn max_of_squares_is_the_max_of_the_norms() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for _ in 0..500 {
            let mut acc = ErrorAcc::default();
            let (mut max_e, mut sum) = (0.0f64, 0.0f64);
            for _ in 0..rng.random_range(1..60) {
                let scale = 10f64.powi(rng.random_range(-12..4));
                let z: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0) * scale);
                let p: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0) * scale);
                let q = error_sq(z, p);
                acc.add(q);
                max_e = max_e.max(norm(std::array::from_fn(|i| z[i] - p[i])));
                sum += q;
            }
            assert_eq!(acc.max().to_bits(), max_e.to_bits());
            assert_eq!(acc.sum_sq.to_bits(), sum.to_bits());
        }
    }

    /// `observe_errors` over a whole chain (its loop for a step inside one window, and the
    /// general one at the arrival and where two windows meet) gives every agent the
    /// numbers `observe_error` gives it alone, and returns the chain's largest error.
    #[test]
    fn chain_accounting_is_each_agents_own() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        // Windows whose bounds meet at a shared step (20) and hold the arrival (10).
        let w = Windows { arrive_step: 10, bounds: [[10, 20], [20, 30], [31, 40]] };
        let n = 17;
        let targets: Vec<[f64; 3]> = (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
        let (mut chain, mut alone) = (vec![AgentMetrics::new(); n], vec![AgentMetrics::new(); n]);
        let mut single_window_steps = 0;
        for step in 0..45u64 {
            let xs: Vec<[f64; 3]> = (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
            let largest = AgentMetrics::observe_errors(&mut chain, &w, step, xs.iter().copied(), &targets);
            for ((m, x), p) in alone.iter_mut().zip(&xs).zip(&targets) {
                m.observe_error(&w, step, *x, *p);
            }
            let expect = w.wants(step).then(|| {
                xs.iter().zip(&targets).map(|(x, p)| norm(std::array::from_fn(|i| x[i] - p[i]))).fold(0.0, f64::max)
            });
            assert_eq!(largest.map(f64::to_bits), expect.map(f64::to_bits), "step {step}");
            single_window_steps +=
                usize::from(step != w.arrive_step && w.active(step).iter().filter(|&&a| a).count() == 1);
        }
        assert!(single_window_steps > 20, "the case must run the one-window loop");
        assert_eq!(chain, alone);
        assert!(chain.iter().all(|m| m.at_arrival >= 0.0 && m.windows.iter().all(|a| a.count > 0)));
    }
}
