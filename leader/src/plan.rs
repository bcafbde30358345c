//! Flatness-based leader plans on the wave-equation limit (math note, sections 2-4).
//!
//! With `w = z - p` the deviation from the target, `w(x, t) = F(x + c t) + G(x - c t)`.
//! On `[0, 1]` the branches come from the start formation; beyond the ends they are the
//! waves the leaders send in, and choosing them so that `w(., T) = 0 = w_t(., T)` is the
//! whole design. Everything here is evaluated on jets, so each leader's velocity and
//! acceleration are exact derivatives of its position.

use crate::correction::{Correction, RefineReport};
use crate::curve::Curve;
use crate::jet::{add3, const3, mul3, scale3, sub3, value3, Jet, Jet3};
use crate::step::Step;

/// Which leaders steer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The paper's: the right leader steers, the left one follows a prescribed,
    /// corner-compatible path to its target. Minimum time `2/c`.
    OneSided,
    /// Both leaders steer. Minimum time `1/c`.
    TwoSided,
}

impl Method {
    /// The arrival time at or below which no smooth plan exists.
    pub fn t_min_secs(self, c: f64) -> f64 {
        match self {
            Method::OneSided => 2.0 / c,
            Method::TwoSided => 1.0 / c,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Method::OneSided => "one-sided",
            Method::TwoSided => "two-sided",
        }
    }
}

/// The two ends of the chain: agent 0 (`x = 0`) and agent N-1 (`x = 1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    Left = 0,
    Right = 1,
}

/// A velocity profile of the start formation, with its antiderivative.
pub trait VelocityProfile: Send + Sync + std::fmt::Debug {
    /// `v0(x)` on jets.
    fn velocity(&self, x: Jet) -> Jet3;
    /// `V0(x) = integral_0^x v0` on jets (its derivative is `v0`).
    fn integral(&self, x: Jet) -> Jet3;
}

/// What a plan is computed from.
#[derive(Debug)]
pub struct PlanSpec {
    pub wave_speed: f64,
    pub t_arrive_secs: f64,
    pub method: Method,
    pub step: Step,
    pub target: Box<dyn Curve>,
    pub start_position: Box<dyn Curve>,
    /// `None`: the chain starts at rest.
    pub start_velocity: Option<Box<dyn VelocityProfile>>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("arrival time T = {t_arrive_secs} s is at or below the minimum time T_min = {t_min_secs} s of the {method} plan (c = {wave_speed})")]
    TooShort { t_arrive_secs: f64, t_min_secs: f64, method: &'static str, wave_speed: f64 },
    #[error("wave speed must be finite and positive, got {0}")]
    BadWaveSpeed(f64),
    #[error("the plan is not finite at t = {t_secs} s (a curve or start formation gave NaN or infinity)")]
    NotFinite { t_secs: f64 },
}

/// A leader's planned state at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderSample {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub acceleration: [f64; 3],
}

/// A computed plan: evaluate it at any time, for either leader, or in the continuum.
#[derive(Debug)]
pub struct Plan {
    spec: PlanSpec,
    /// Target end points `a = p(0)`, `b = p(1)`.
    a: [f64; 3],
    b: [f64; 3],
    /// The discrete-chain corrections of the left and right leader (`crate::refine`).
    corrections: [Option<Correction>; 2],
    /// How the corrections were made, if they were.
    refinement: Option<RefineReport>,
}

impl Plan {
    pub fn new(spec: PlanSpec) -> Result<Plan, PlanError> {
        let c = spec.wave_speed;
        if !(c.is_finite() && c > 0.0) {
            return Err(PlanError::BadWaveSpeed(c));
        }
        let t_min = spec.method.t_min_secs(c);
        // Strictly above the minimum, with the blend interval not degenerate.
        if !(spec.t_arrive_secs.is_finite() && spec.t_arrive_secs > t_min * (1.0 + 1e-9)) {
            return Err(PlanError::TooShort {
                t_arrive_secs: spec.t_arrive_secs,
                t_min_secs: t_min,
                method: spec.method.name(),
                wave_speed: c,
            });
        }
        let a = spec.target.point(0.0);
        let b = spec.target.point(1.0);
        let plan = Plan { spec, a, b, corrections: [None, None], refinement: None };
        for t in [0.0, plan.spec.t_arrive_secs * 0.5, plan.spec.t_arrive_secs] {
            for end in [End::Left, End::Right] {
                let s = plan.leader(end, t);
                let all = s.position.iter().chain(&s.velocity).chain(&s.acceleration);
                if !all.into_iter().all(|v| v.is_finite()) {
                    return Err(PlanError::NotFinite { t_secs: t });
                }
            }
        }
        Ok(plan)
    }

    pub fn spec(&self) -> &PlanSpec {
        &self.spec
    }
    pub fn target(&self) -> &dyn Curve {
        self.spec.target.as_ref()
    }
    pub fn wave_speed(&self) -> f64 {
        self.spec.wave_speed
    }
    pub fn t_arrive_secs(&self) -> f64 {
        self.spec.t_arrive_secs
    }
    /// The time from which a leader's plan is at rest on its target end: T for a
    /// steering leader, `T - 1/c` for the one-sided plan's left leader.
    pub fn settle_secs(&self, end: End) -> f64 {
        match (end, self.spec.method) {
            (End::Left, Method::OneSided) => self.spec.t_arrive_secs - 1.0 / self.spec.wave_speed,
            _ => self.spec.t_arrive_secs,
        }
    }
    /// The report of the discrete-chain refinement, if the plan was refined.
    pub fn refinement(&self) -> Option<&RefineReport> {
        self.refinement.as_ref()
    }
    /// A leader's correction, if the plan was refined.
    pub fn correction(&self, end: End) -> Option<&Correction> {
        self.corrections[end as usize].as_ref()
    }
    /// This plan with the leaders' paths corrected (the continuum solution is unchanged).
    pub(crate) fn with_corrections(mut self, corrections: [Option<Correction>; 2], report: RefineReport) -> Plan {
        self.corrections = corrections;
        self.refinement = Some(report);
        self
    }
    /// The plan without its corrections (the continuum plan).
    pub(crate) fn without_corrections(mut self) -> Plan {
        self.corrections = [None, None];
        self.refinement = None;
        self
    }

    // --- the d'Alembert branches ---------------------------------------------------

    fn w0(&self, s: Jet) -> Jet3 {
        sub3(self.spec.start_position.eval(s), self.spec.target.eval(s))
    }
    fn v_integral(&self, s: Jet) -> Jet3 {
        match &self.spec.start_velocity {
            Some(v) => v.integral(s),
            None => const3([0.0; 3]),
        }
    }
    /// `(w0 + V0/c)/2`, continued past the ends.
    fn f_ext(&self, s: Jet) -> Jet3 {
        scale3(add3(self.w0(s), scale3(self.v_integral(s), 1.0 / self.spec.wave_speed)), 0.5)
    }
    /// `(w0 - V0/c)/2`, continued past the ends.
    fn g_ext(&self, s: Jet) -> Jet3 {
        scale3(sub3(self.w0(s), scale3(self.v_integral(s), 1.0 / self.spec.wave_speed)), 0.5)
    }
    fn blend_out(&self, u: Jet) -> Jet {
        1.0 - self.spec.step.eval(u)
    }

    /// The left-moving branch `F(s)`.
    fn f(&self, s: Jet) -> Jet3 {
        let ct = self.spec.wave_speed * self.spec.t_arrive_secs;
        if s.v <= 1.0 {
            return self.f_ext(s);
        }
        let end = match self.spec.method {
            Method::TwoSided => ct,
            Method::OneSided => ct - 1.0,
        };
        if s.v >= end {
            return const3([0.0; 3]);
        }
        mul3(self.f_ext(s), self.blend_out((s - 1.0) / (end - 1.0)))
    }

    /// The one-sided plan's left-leader path `q(t) = u_0(t) - a`: the left end's natural
    /// motion blended to rest, which is compatible with the PDE at the corner (0, 0).
    fn q(&self, t: Jet) -> Jet3 {
        let c = self.spec.wave_speed;
        let t_end = self.spec.t_arrive_secs - 1.0 / c;
        if t.v >= t_end {
            return const3([0.0; 3]);
        }
        let natural = add3(self.f(t * c), self.g_ext(t * -c));
        mul3(natural, self.blend_out(t / t_end))
    }

    /// The right-moving branch `G(s)`.
    fn g(&self, s: Jet) -> Jet3 {
        if s.v >= 0.0 {
            return self.g_ext(s);
        }
        let c = self.spec.wave_speed;
        match self.spec.method {
            Method::TwoSided => {
                let lo = 1.0 - c * self.spec.t_arrive_secs;
                if s.v <= lo {
                    return const3([0.0; 3]);
                }
                mul3(self.g_ext(s), self.blend_out(-s / (-lo)))
            }
            // The left boundary reflects: w(0, t) = q(t).
            Method::OneSided => sub3(self.q(-s / c), self.f(-s)),
        }
    }

    /// `u(t) - target end` for one leader, on a jet in t.
    fn boundary(&self, end: End, t: Jet) -> Jet3 {
        let c = self.spec.wave_speed;
        match (end, self.spec.method) {
            // F(ct) + G(-ct) = F(ct) + q(t) - F(ct): evaluate q directly, no cancellation.
            (End::Left, Method::OneSided) => self.q(t),
            (End::Left, Method::TwoSided) => add3(self.f(t * c), self.g(t * -c)),
            (End::Right, _) => add3(self.f(t * c + 1.0), self.g(1.0 - t * c)),
        }
    }

    /// The planned state of one leader at time `t_secs` (holds the target end for t >= T):
    /// the continuum plan plus the leader's discrete-chain correction, if any.
    pub fn leader(&self, end: End, t_secs: f64) -> LeaderSample {
        let mut dev = self.boundary(end, Jet::variable(t_secs));
        if let Some(c) = &self.corrections[end as usize] {
            dev = add3(dev, c.eval(t_secs));
        }
        let base = match end {
            End::Left => self.a,
            End::Right => self.b,
        };
        LeaderSample {
            position: std::array::from_fn(|i| base[i] + dev[i].v),
            velocity: std::array::from_fn(|i| dev[i].d),
            acceleration: std::array::from_fn(|i| dev[i].dd),
        }
    }

    /// The continuum solution's deviation from the target at `(x, t)`: `(w, w_t)` (of
    /// the continuum plan: the discrete-chain corrections are not part of it).
    pub fn continuum(&self, x: f64, t_secs: f64) -> ([f64; 3], [f64; 3]) {
        let c = self.spec.wave_speed;
        let t = Jet::variable(t_secs);
        let w = add3(self.f(t * c + x), self.g(x - t * c));
        (value3(w), std::array::from_fn(|i| w[i].d))
    }

    /// Target points `p_j = p(j h)`, `h = 1/(N-1)`.
    pub fn target_points(&self, n_agents: usize) -> Vec<[f64; 3]> {
        sample(self.spec.target.as_ref(), n_agents)
    }

    /// The start formation sampled at the agents: positions and velocities.
    pub fn start_state(&self, n_agents: usize) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        let pos = sample(self.spec.start_position.as_ref(), n_agents);
        let vel = match &self.spec.start_velocity {
            Some(v) => (0..n_agents).map(|j| value3(v.velocity(Jet::constant(x_of(j, n_agents))))).collect(),
            None => vec![[0.0; 3]; n_agents],
        };
        (pos, vel)
    }
}

/// The curve parameter of agent j: `x_j = j / (N-1)`, leaders exactly at 0 and 1.
pub fn x_of(j: usize, n_agents: usize) -> f64 {
    if j + 1 == n_agents {
        1.0
    } else {
        j as f64 / (n_agents - 1) as f64
    }
}

fn sample(curve: &dyn Curve, n_agents: usize) -> Vec<[f64; 3]> {
    (0..n_agents).map(|j| curve.point(x_of(j, n_agents))).collect()
}
