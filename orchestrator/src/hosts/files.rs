//! The files a scenario names, as values on the wire: the orchestrator reads every one
//! (the points of a `points` curve, the start state of `initial.kind = "state"`) and
//! sends what it read, the paths blanked; a host takes the values and never opens a path
//! it was sent, refusing by name a scenario that still names one.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use wavechain_config::{ChainState, InitialSpec, Scenario, TargetSpec};

/// What the host sees in place of a path: a label, never opened (it only appears in a
/// message about the points, e.g. too few of them).
const SENT: &str = "(sent by the orchestrator)";

/// Every file's values, by the key that names the file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Files {
    /// `target.file`'s points.
    pub target: Option<Vec<[f64; 3]>>,
    /// `initial.curve.file`'s points.
    pub initial_curve: Option<Vec<[f64; 3]>>,
    /// `initial.file`'s chain state.
    pub initial_state: Option<ChainState>,
    /// `legs[i].target.file`'s points, one entry per leg.
    pub legs: Vec<Option<Vec<[f64; 3]>>>,
}

/// Every curve of a scenario by the key prefix of its `file`.
fn curves_mut(s: &mut Scenario) -> Vec<(String, &mut TargetSpec)> {
    let mut out = vec![("target".to_string(), &mut s.target)];
    if let InitialSpec::Curve { curve } = &mut s.initial {
        out.push(("initial.curve".to_string(), curve));
    }
    out.extend(s.legs.iter_mut().enumerate().map(|(i, l)| (format!("legs[{i}].target"), &mut l.target)));
    out
}

/// [`curves_mut`], read only.
fn curves(s: &Scenario) -> Vec<(String, &TargetSpec)> {
    let mut out = vec![("target".to_string(), &s.target)];
    if let InitialSpec::Curve { curve } = &s.initial {
        out.push(("initial.curve".to_string(), curve));
    }
    out.extend(s.legs.iter().enumerate().map(|(i, l)| (format!("legs[{i}].target"), &l.target)));
    out
}

/// Every path a scenario names, by key (empty paths are not paths).
pub fn named_paths(s: &Scenario) -> Vec<(String, PathBuf)> {
    let mut out: Vec<(String, PathBuf)> = curves(s)
        .into_iter()
        .filter_map(|(key, c)| match c {
            TargetSpec::Points { file, .. } if !file.as_os_str().is_empty() => {
                Some((format!("{key}.file"), file.clone()))
            }
            _ => None,
        })
        .collect();
    if let InitialSpec::State { file, .. } = &s.initial {
        if !file.as_os_str().is_empty() {
            out.push(("initial.file".to_string(), file.clone()));
        }
    }
    out
}

/// The orchestrator's side: the scenario with every path blanked, and the values read
/// from the files (by `wavechain_config::load`, before this).
pub fn detach(s: &Scenario) -> (Scenario, Files) {
    let mut s = s.clone();
    let mut files = Files { legs: vec![None; s.legs.len()], ..Files::default() };
    for (key, c) in curves_mut(&mut s) {
        if let TargetSpec::Points { file, points, .. } = c {
            if file.as_os_str().is_empty() {
                continue;
            }
            *file = PathBuf::new();
            let points = Some(std::mem::take(points));
            match key.as_str() {
                "target" => files.target = points,
                "initial.curve" => files.initial_curve = points,
                _ => {
                    if let Some(slot) = key
                        .strip_prefix("legs[")
                        .and_then(|k| k.strip_suffix("].target"))
                        .and_then(|i| i.parse::<usize>().ok())
                        .and_then(|i| files.legs.get_mut(i))
                    {
                        *slot = points;
                    }
                }
            }
        }
    }
    if let InitialSpec::State { file, state } = &mut s.initial {
        if !file.as_os_str().is_empty() {
            *file = PathBuf::new();
            files.initial_state = Some(std::mem::take(state));
        }
    }
    (s, files)
}

/// The host's side: refuses a scenario that names a path (by its key), and fills in the
/// values sent for each file; a value for a file the scenario does not have, or a file
/// without its value, is refused too.
pub fn attach(s: &mut Scenario, mut files: Files) -> Result<(), String> {
    if let Some((key, path)) = named_paths(s).into_iter().next() {
        return Err(format!(
            "the scenario names a file on this host ({key} = {}): a host never opens a path it was sent; \
             the orchestrator sends the values of every file",
            Path::new(&path).display()
        ));
    }
    if files.legs.len() != s.legs.len() {
        return Err(format!("values for {} legs' files, the scenario has {} legs", files.legs.len(), s.legs.len()));
    }
    for (key, c) in curves_mut(s) {
        let sent = match key.as_str() {
            "target" => files.target.take(),
            "initial.curve" => files.initial_curve.take(),
            _ => key
                .strip_prefix("legs[")
                .and_then(|k| k.strip_suffix("].target"))
                .and_then(|i| i.parse::<usize>().ok())
                .and_then(|i| files.legs.get_mut(i))
                .and_then(Option::take),
        };
        match (c, sent) {
            (TargetSpec::Points { file, points, .. }, Some(p)) => {
                *file = PathBuf::from(format!("{key}.file {SENT}"));
                *points = p;
            }
            (TargetSpec::Points { .. }, None) => return Err(format!("{key} is a points curve without its points")),
            (_, Some(_)) => return Err(format!("points for {key}, which is not a points curve")),
            (_, None) => {}
        }
    }
    match (&mut s.initial, files.initial_state.take()) {
        (InitialSpec::State { file, state }, Some(st)) => {
            *file = PathBuf::from(format!("initial.file {SENT}"));
            *state = st;
        }
        (InitialSpec::State { .. }, None) => return Err("initial.kind = \"state\" without its state".into()),
        (_, Some(_)) => return Err("a start state for a scenario whose initial.kind is not \"state\"".into()),
        (_, None) => {}
    }
    if files.target.is_some() || files.initial_curve.is_some() || files.legs.iter().any(Option::is_some) {
        return Err("points for a curve the scenario does not have".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario() -> Scenario {
        Scenario {
            target: TargetSpec::Points {
                file: "/tmp/p.csv".into(),
                closed: false,
                points: vec![[0.1 + 0.2, 1.0, -0.0], [1.0 / 3.0, 2.0, 3.0]],
            },
            initial: InitialSpec::State {
                file: "final_state.bin".into(),
                state: ChainState {
                    step: 3,
                    t_secs: 0.1,
                    positions: vec![[1e-310; 3]; 3],
                    velocities: vec![[-2.5; 3]; 3],
                },
            },
            ..Scenario::default()
        }
    }

    #[test]
    fn values_cross_without_their_paths_and_come_back_bit_for_bit() {
        let s = scenario();
        assert_eq!(named_paths(&s).len(), 2);
        let (wire, files) = detach(&s);
        assert!(named_paths(&wire).is_empty(), "{:?}", named_paths(&wire));
        let json = serde_json::to_vec(&(serde_json::to_value(&wire).expect("json"), &files)).expect("bytes");
        let (v, f): (serde_json::Value, Files) = serde_json::from_slice(&json).expect("back");
        let mut there: Scenario = serde_json::from_value(v).expect("scenario");
        attach(&mut there, f).expect("attach");
        let (TargetSpec::Points { points: a, .. }, TargetSpec::Points { points: b, .. }) = (&s.target, &there.target)
        else {
            panic!("not points")
        };
        let bits = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(a), bits(b));
        let (InitialSpec::State { state: a, .. }, InitialSpec::State { state: b, .. }) = (&s.initial, &there.initial)
        else {
            panic!("not a state")
        };
        assert_eq!(a, b);
        assert_eq!(bits(&a.positions), bits(&b.positions));
    }

    #[test]
    fn every_curve_that_names_a_file_crosses_as_values() {
        let pts = |k: f64| vec![[k, 0.0, 0.0], [k, 1.0, 0.0], [k, 2.0, 0.5]];
        let points = |f: &str, k: f64| TargetSpec::Points { file: f.into(), closed: false, points: pts(k) };
        let leg = |target| wavechain_config::LegSpec { target, t_arrive_secs: 3.0, t_start_secs: None };
        let s = Scenario {
            target: points("a.csv", 1.0),
            initial: InitialSpec::Curve { curve: points("b.csv", 2.0) },
            legs: vec![leg(TargetSpec::default()), leg(points("c.csv", 3.0))],
            ..Scenario::default()
        };
        let keys: Vec<String> = named_paths(&s).into_iter().map(|(k, _)| k).collect();
        assert_eq!(keys, ["target.file", "initial.curve.file", "legs[1].target.file"]);
        let (mut wire, files) = detach(&s);
        assert!(named_paths(&wire).is_empty());
        assert_eq!(files.legs, vec![None, Some(pts(3.0))]);
        assert_eq!(files.initial_curve, Some(pts(2.0)));
        attach(&mut wire, files).expect("attach");
        let InitialSpec::Curve { curve: TargetSpec::Points { points, .. } } = &wire.initial else { panic!("curve") };
        assert_eq!(*points, pts(2.0));
        let TargetSpec::Points { points, .. } = &wire.legs[1].target else { panic!("leg") };
        assert_eq!(*points, pts(3.0));
        assert_eq!(wire.legs[0].target, TargetSpec::default());
    }

    #[test]
    fn a_path_or_a_missing_or_stray_value_is_refused_by_name() {
        let mut s = scenario();
        let e = attach(&mut s, Files::default()).expect_err("a path");
        assert!(e.contains("target.file = /tmp/p.csv") && e.contains("never opens"), "{e}");
        let (mut wire, mut files) = detach(&scenario());
        files.target = None;
        assert!(attach(&mut wire.clone(), files.clone()).expect_err("no points").contains("target"));
        files.legs.push(Some(vec![]));
        assert!(attach(&mut wire, files).expect_err("a stray leg").contains("legs"));
    }
}
