//! From a validated scenario to a plan: the curves as the chain samples them.

use wavechain_config::{ClosedCurve, InitialSpec, Scenario, SmoothStep, TargetSpec};

use crate::curve::{from_spec, Curve, Fixed, Shaped, Spline};
use crate::handover::SplineVelocity;
use crate::plan::VelocityProfile;
use crate::plan::{Method, Plan, PlanError, PlanSpec};
use crate::step::Step;

/// The target curve as agent `j` sees it at parameter `x_j = j / (N-1)`: projected on
/// the scenario's dims and, for a closed curve with `closed_curve = "spaced"`, sampled on
/// `[0, (N-1)/N]` so that the two leaders end one spacing apart instead of coinciding.
pub fn shaped(spec: &TargetSpec, scenario: &Scenario) -> Box<dyn Curve> {
    let n = scenario.agents as f64;
    let x_scale = if spec.is_closed() && scenario.closed_curve == ClosedCurve::Spaced { (n - 1.0) / n } else { 1.0 };
    Box::new(Shaped { inner: from_spec(spec), x_scale, dims: scenario.dims() })
}

pub fn method(scenario: &Scenario) -> Method {
    match scenario.method {
        wavechain_config::Method::OneSided => Method::OneSided,
        wavechain_config::Method::TwoSided => Method::TwoSided,
    }
}

pub fn step(scenario: &Scenario) -> Step {
    match scenario.smooth_step {
        SmoothStep::Poly7 => Step::Poly7,
        SmoothStep::Gevrey => Step::Gevrey { sigma: scenario.gevrey_sigma },
    }
}

/// The start formation of a scenario (always at rest).
pub fn start_position(scenario: &Scenario) -> Box<dyn Curve> {
    let dims = scenario.dims();
    let project = |mut p: [f64; 3]| {
        for c in p.iter_mut().skip(dims) {
            *c = 0.0;
        }
        p
    };
    match &scenario.initial {
        InitialSpec::Origin => Box::new(Fixed([0.0; 3])),
        InitialSpec::Point { at } => Box::new(Fixed(project(*at))),
        InitialSpec::Curve { curve } => shaped(curve, scenario),
        InitialSpec::State { state, .. } => {
            Box::new(Shaped { inner: Box::new(Spline::new(&state.positions, false)), x_scale: 1.0, dims })
        }
    }
}

/// The start velocities: none (at rest) unless the chain starts from a saved state.
pub fn start_velocity(scenario: &Scenario) -> Option<Box<dyn VelocityProfile>> {
    match &scenario.initial {
        InitialSpec::State { state, .. } => {
            let dims = scenario.dims();
            let v: Vec<[f64; 3]> =
                state.velocities.iter().map(|v| std::array::from_fn(|i| if i < dims { v[i] } else { 0.0 })).collect();
            Some(Box::new(SplineVelocity(Spline::new(&v, false))))
        }
        _ => None,
    }
}

/// The scenario's plan: target, start at rest, method, smooth step.
pub fn plan(scenario: &Scenario) -> Result<Plan, PlanError> {
    Plan::new(PlanSpec {
        wave_speed: scenario.wave_speed,
        t_arrive_secs: scenario.t_arrive_secs,
        method: method(scenario),
        step: step(scenario),
        target: shaped(&scenario.target, scenario),
        start_position: start_position(scenario),
        start_velocity: start_velocity(scenario),
    })
}
