//! Beyond a single open-loop manoeuvre: feedback after the (last) arrival
//! (`[post_arrival]`) and re-formation through further targets (`[[legs]]`).
//!
//! Schema:
//!
//! ```toml
//! [post_arrival]            # on from the first step at or after the LAST arrival time
//! damping = 0.0             # beta >= 0: relative-velocity (Kelvin-Voigt) damping of the followers
//! # damping_substeps = 4    # relaxation sub-steps a step (each after the first costs an exchange); unset: auto
//! absorbing_leader = false  # the right leader becomes impedance-matched (absorbs outgoing waves)
//!
//! [[legs]]                  # after the first target (`target`, `t_arrive_secs`), in order
//! t_arrive_secs = 5.0       # absolute arrival time of this leg (required)
//! # t_start_secs = 2.0      # absolute hand-over time; unset: the previous arrival time
//! [legs.target]             # like [target]
//! kind = "knot"
//! ```

use serde::{Deserialize, Serialize};

use crate::formation::TargetSpec;
use crate::Problem;

/// Feedback switched on at the first step `k` with `k dt >= ` the last arrival time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PostArrivalSpec {
    /// beta (>= 0, 0 = off): followers add `(beta/h^2) ((v_{j+1} - v_j) - (v_j - v_{j-1}))`,
    /// integrated by a local split update (see `wavechain_agent::feedback`).
    pub damping: f64,
    /// Relaxation sub-steps of the damping per step, 1..=1000; each after the first needs
    /// one more velocity exchange with the neighbours. `None`: [`auto_substeps`], enough
    /// for the low modes to see 97 % of beta or more.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping_substeps: Option<u32>,
    /// The right leader moves with `-(c/h) ((z_{N-1} - z_{N-2}) - (p_{N-1} - p_{N-2}))`.
    pub absorbing_leader: bool,
}

/// Most damping sub-steps accepted.
pub const MAX_DAMPING_SUBSTEPS: u32 = 1000;

/// The default number of damping sub-steps: `ceil(64 beta dt / h^2)`, so that each
/// sub-step's `x = 4 beta (dt/s) / h^2 <= 1/16` (low modes then see `beta (1 - e^-x)/x
/// >= 0.97 beta`), at least 1, at most [`MAX_DAMPING_SUBSTEPS`]. Set
/// `damping_substeps = 1` for one exchange a step (low modes then see at most
/// `h^2 / (4 dt)`).
pub fn auto_substeps(beta: f64, h: f64, dt_secs: f64) -> u32 {
    let s = (64.0 * beta * dt_secs / (h * h)).ceil();
    if s.is_finite() {
        (s as u32).clamp(1, MAX_DAMPING_SUBSTEPS)
    } else {
        1
    }
}

impl PostArrivalSpec {
    /// The resolved number of damping sub-steps.
    pub fn substeps(&self, h: f64, dt_secs: f64) -> u32 {
        self.damping_substeps.unwrap_or_else(|| auto_substeps(self.damping, h, dt_secs))
    }

    /// Whether any feedback is on.
    pub fn is_active(&self) -> bool {
        self.damping > 0.0 || self.absorbing_leader
    }
}

/// One further manoeuvre: from the chain's state at the hand-over to `target` at
/// `t_arrive_secs` (absolute), with the scenario's method, wave speed and smooth step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegSpec {
    /// The formation to reach.
    #[serde(default)]
    pub target: TargetSpec,
    /// Absolute arrival time (s).
    pub t_arrive_secs: f64,
    /// Absolute hand-over time (s); `None`: the previous leg's arrival time. Between the
    /// previous arrival and the hand-over the chain holds the previous target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_start_secs: Option<f64>,
}

/// The step at which a time is first reached (`ceil(t/dt - 1e-9)`): hand-overs and the
/// switch-on of the post-arrival feedback happen at such steps.
pub fn first_step_at(t_secs: f64, dt_secs: f64) -> u64 {
    (t_secs / dt_secs - 1e-9).ceil().max(0.0) as u64
}

/// The post-arrival damping's split update is stable iff its factor on the highest
/// mode, `exp(-4 beta dt / h^2)` (the same for any number of sub-steps), is at least
/// `2 nu^2 - 1` (nu the Courant number): every beta is stable for `nu <= 1/sqrt(2)`.
/// The largest stable beta otherwise (0 at nu = 1); `None` if all are.
pub fn max_stable_damping(h: f64, dt_secs: f64, courant: f64) -> Option<f64> {
    let bound = 1.0 - courant * courant;
    if bound >= 0.5 {
        return None;
    }
    if bound <= 0.0 {
        return Some(0.0);
    }
    // (1 - e^{-2 mu}) / 2 <= bound  <=>  mu <= -ln(1 - 2 bound) / 2, mu = 2 beta dt / h^2.
    // exp(-4 beta dt/h^2) >= 2 nu^2 - 1 = 1 - 2 bound.
    Some(-(1.0 - 2.0 * bound).ln() * h * h / (4.0 * dt_secs))
}

/// What the checks of `post_arrival` and `legs` take from the rest of the scenario.
pub(crate) struct Context<'a> {
    pub post_arrival: &'a PostArrivalSpec,
    pub legs: &'a [LegSpec],
    /// The first target's arrival time (s).
    pub t_arrive_secs: f64,
    /// Whether the integrator is RK4 (which runs neither feedback nor legs).
    pub rk4: bool,
    /// The timing, when dt and T are sound (else durations and stability go unchecked).
    pub timing: Option<Timing>,
}

/// The resolved timing of a scenario whose dt and T are sound.
pub(crate) struct Timing {
    pub agents: usize,
    pub h: f64,
    pub dt_secs: f64,
    pub courant: f64,
    /// The method's minimum arrival time (s) and its name.
    pub t_min_secs: f64,
    pub method: &'static str,
    pub wave_speed: f64,
}

/// Problems of `post_arrival` and `legs`.
/// (The legs' target curves are checked with the others, in `validate.rs`.)
pub(crate) fn validate(cx: &Context, out: &mut Vec<Problem>) {
    let pa = cx.post_arrival;
    let beta = pa.damping;
    if !beta.is_finite() || beta < 0.0 {
        out.push(Problem::new("post_arrival.damping", format!("must be a finite number >= 0, got {beta}")));
    } else if let (true, Some(tm)) = (beta > 0.0, &cx.timing) {
        let (h, dt, nu) = (tm.h, tm.dt_secs, tm.courant);
        if let Some(max) = max_stable_damping(h, dt, nu) {
            if beta > max {
                out.push(Problem::new(
                    "post_arrival.damping",
                    format!(
                        "beta = {beta} is unstable at Courant number {nu} (N = {}, dt = {dt} s): the split damping \
                         update needs exp(-4 beta dt/h^2) >= 2 nu^2 - 1; the largest stable damping here is \
                         beta = {max:.6e}; any beta is stable with courant <= 0.7071",
                        tm.agents
                    ),
                ));
            }
        }
    }

    if cx.rk4 && (pa.is_active() || !cx.legs.is_empty()) {
        out.push(Problem::new(
            "integrator",
            "post_arrival feedback and legs need integrator = \"verlet\" (the laws are defined on its steps)"
                .to_string(),
        ));
    }

    if let Some(n) = pa.damping_substeps {
        if !(1..=MAX_DAMPING_SUBSTEPS).contains(&n) {
            out.push(Problem::new(
                "post_arrival.damping_substeps",
                format!("must be between 1 and {MAX_DAMPING_SUBSTEPS}, got {n}"),
            ));
        }
    }

    let mut prev_arrival = cx.t_arrive_secs;
    for (i, leg) in cx.legs.iter().enumerate() {
        let key = |f: &str| format!("legs[{i}].{f}");
        let t = leg.t_arrive_secs;
        if !t.is_finite() {
            out.push(Problem::new(key("t_arrive_secs"), format!("must be a finite number, got {t}")));
            continue;
        }
        let start = leg.t_start_secs.unwrap_or(prev_arrival);
        if let Some(ts) = leg.t_start_secs {
            if !ts.is_finite() || ts < prev_arrival {
                out.push(Problem::new(
                    key("t_start_secs"),
                    format!("{ts} s is before the previous arrival at {prev_arrival} s (legs run one after another)"),
                ));
                prev_arrival = t;
                continue;
            }
        }
        if let Some(tm) = &cx.timing {
            // The leg starts at its hand-over step, which may be a fraction of dt late.
            let (dt, t_min) = (tm.dt_secs, tm.t_min_secs);
            let handover = first_step_at(start, dt) as f64 * dt;
            let duration = t - handover;
            if duration <= t_min * (1.0 + 1e-9) {
                out.push(Problem::new(
                    key("t_arrive_secs"),
                    format!(
                        "{t} s leaves this leg {duration} s from its hand-over at {handover} s, at or below the \
                         minimum time T_min = {t_min} s of method {} (c = {})",
                        tm.method, tm.wave_speed
                    ),
                ));
            }
        }
        prev_arrival = t;
    }
}
