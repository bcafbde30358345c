//! Serving a chain (`wavechain run --serve`, `runtime::Swarm::serve`): what a new target
//! must be to start a new leg, checked before anything of the run changes.
//!
//! A target is a sampled curve (the `points` target kind) from outside the process, so it
//! is untrusted: bounded in size, every coordinate finite, within the run's dimensions,
//! and reachable: a leg to it taking over at the hand-over step and arriving
//! `t_arrive_secs` later must end within the run's horizon (`duration_secs`: the board is
//! sized for it) and have a plan. A refused target changes nothing: the chain goes on
//! holding its formation.

use std::path::PathBuf;

use wavechain_config::{first_step_at, LegSpec, TargetSpec};

use crate::setup::Setup;

/// Most points a served target may have.
pub const MAX_TARGET_POINTS: usize = 100_000;

/// Why a served target is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetError {
    #[error("a target needs at least 2 points, got {0}")]
    TooFewPoints(usize),
    #[error("a target has at most {max} points, got {got}")]
    TooManyPoints { got: usize, max: usize },
    #[error("point {index} of the target is not finite: {point:?}")]
    NotFinite { index: usize, point: [f64; 3] },
    #[error("point {index} of the target has a nonzero coordinate {axis} in a run of {dims} dimension(s): {point:?}")]
    OutsideDims { index: usize, axis: usize, dims: usize, point: [f64; 3] },
    #[error("the run takes at most {max} legs (leg 0 and {} served targets): no more targets are accepted", max - 1)]
    LegsFull { max: usize },
    #[error(
        "the chain would arrive at step {arrive_step} (t = {arrive_secs} s), past the run's last step {steps} (duration_secs)"
    )]
    PastHorizon { arrive_step: u64, arrive_secs: f64, steps: u64 },
    #[error("hand-over step {step}: its time does not name the step back on the run's clock")]
    Clock { step: u64 },
    #[error("no plan reaches this target in t_arrive_secs = {t_arrive_secs} s: {reason}")]
    Unreachable { t_arrive_secs: f64, reason: String },
}

/// The `[[legs]]` entry of a served target: the points as a `points` target (its file,
/// `leg_<i>.csv` in the run directory, is written with the run), taking over at
/// `handover_step` and arriving `t_arrive_secs` (the scenario's) after it.
pub fn leg_spec(setup: &Setup, points: Vec<[f64; 3]>, handover_step: u64) -> LegSpec {
    let closed = points.first() == points.last();
    let file = PathBuf::from(leg_file_name(setup.legs.len()));
    let t_start_secs = setup.t_of(handover_step);
    LegSpec {
        target: TargetSpec::Points { file, closed, points },
        t_arrive_secs: t_start_secs + setup.scenario.t_arrive_secs,
        t_start_secs: Some(t_start_secs),
    }
}

/// The points file of leg `i` in the run directory.
pub fn leg_file_name(i: usize) -> String {
    format!("leg_{i}.csv")
}

/// Check a target for a leg taking over at `handover_step`, from the chain state
/// `(positions, velocities)` (its latest, for the trial plan: whether a leg has a plan
/// depends on its duration, method and target, not on the state it starts from). Returns
/// the leg's `[[legs]]` entry.
pub fn validate_target(
    setup: &Setup,
    points: Vec<[f64; 3]>,
    handover_step: u64,
    positions: &[[f64; 3]],
    velocities: &[[f64; 3]],
) -> Result<LegSpec, TargetError> {
    check_points(&points, setup.dims)?;
    let max = wavechain_agent::board::MAX_LEGS;
    if setup.legs.len() >= max {
        return Err(TargetError::LegsFull { max });
    }
    let spec = leg_spec(setup, points, handover_step);
    if first_step_at(spec.t_start_secs.unwrap_or(f64::NAN), setup.dt_secs) != handover_step {
        // The hand-over time must name the step back (the simulator's replay reads it so).
        return Err(TargetError::Clock { step: handover_step });
    }
    let arrive_step = first_step_at(spec.t_arrive_secs, setup.dt_secs);
    if arrive_step > setup.steps {
        return Err(TargetError::PastHorizon { arrive_step, arrive_secs: spec.t_arrive_secs, steps: setup.steps });
    }
    setup
        .trial_plan(&spec.target, handover_step, spec.t_arrive_secs, positions, velocities)
        .map_err(|e| TargetError::Unreachable { t_arrive_secs: setup.scenario.t_arrive_secs, reason: e.to_string() })?;
    Ok(spec)
}

/// The checks of a target's points alone: count, finiteness, dimensions.
pub fn check_points(points: &[[f64; 3]], dims: usize) -> Result<(), TargetError> {
    if points.len() < 2 {
        return Err(TargetError::TooFewPoints(points.len()));
    }
    if points.len() > MAX_TARGET_POINTS {
        return Err(TargetError::TooManyPoints { got: points.len(), max: MAX_TARGET_POINTS });
    }
    for (index, &point) in points.iter().enumerate() {
        if !point.iter().all(|x| x.is_finite()) {
            return Err(TargetError::NotFinite { index, point });
        }
        if let Some(axis) = (dims..3).find(|&d| point[d] != 0.0) {
            return Err(TargetError::OutsideDims { index, axis, dims, point });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(duration_secs: &str) -> Setup {
        let source = wavechain_config::Source {
            preset: Some("line".into()),
            file: None,
            overrides: vec![("agents".into(), "12".into()), ("duration_secs".into(), duration_secs.into())],
        };
        let scenario = wavechain_config::load(&source).unwrap_or_else(|e| panic!("{e}"));
        Setup::new(scenario).unwrap_or_else(|e| panic!("{e}"))
    }

    fn at_rest(setup: &Setup) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        (setup.targets.clone(), vec![[0.0; 3]; setup.n_agents])
    }

    #[test]
    fn a_target_is_refused_past_the_horizon_and_accepted_within_it() {
        let setup = line("3");
        let (pos, vel) = at_rest(&setup);
        let pts = vec![[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]];
        // T = 2 s after the hand-over: from step 0 it ends by 3 s, from 1.5 s it does not.
        let spec = validate_target(&setup, pts.clone(), 0, &pos, &vel).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(spec.t_start_secs, Some(0.0));
        assert!(matches!(spec.target, TargetSpec::Points { ref points, closed: false, .. } if *points == pts));
        let late = first_step_at(1.5, setup.dt_secs);
        assert!(matches!(
            validate_target(&setup, pts, late, &pos, &vel),
            Err(TargetError::PastHorizon { steps, .. }) if steps == setup.steps
        ));
    }

    #[test]
    fn a_served_leg_is_what_the_scenario_entry_makes_again() {
        let mut setup = line("8");
        let (pos, vel) = at_rest(&setup);
        let pts = vec![[0.0, 1.0, 0.0], [0.5, 0.2, 0.0], [1.0, 0.0, 0.0]];
        let k = first_step_at(2.5, setup.dt_secs);
        let spec = validate_target(&setup, pts, k, &pos, &vel).unwrap_or_else(|e| panic!("{e}"));
        let served = setup.push_leg(spec, k).clone();
        let again = Setup::new(setup.scenario.clone()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again.legs.len(), 2);
        let leg = &again.legs[1];
        assert_eq!((leg.handover_step, leg.t_arrive_secs), (served.handover_step, served.t_arrive_secs));
        assert_eq!((&leg.targets, &leg.forcing), (&served.targets, &served.forcing));
        assert_eq!(again.steps, setup.steps, "the horizon does not move with the legs");
    }

    #[test]
    fn points_are_refused_for_count_finiteness_and_dimensions() {
        assert_eq!(check_points(&[[0.0; 3]], 2), Err(TargetError::TooFewPoints(1)));
        assert_eq!(check_points(&[], 2), Err(TargetError::TooFewPoints(0)));
        let nan = [[0.0; 3], [f64::NAN, 0.0, 0.0]];
        assert!(matches!(check_points(&nan, 2), Err(TargetError::NotFinite { index: 1, .. })));
        let z = [[0.0; 3], [1.0, 0.0, 0.5]];
        assert!(matches!(check_points(&z, 2), Err(TargetError::OutsideDims { index: 1, axis: 2, .. })));
        assert_eq!(check_points(&z, 3), Ok(()));
        let many = vec![[0.0; 3]; MAX_TARGET_POINTS + 1];
        assert!(matches!(check_points(&many, 3), Err(TargetError::TooManyPoints { .. })));
    }
}
