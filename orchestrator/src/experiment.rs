//! `wavechain experiment SWEEP.toml`: a sweep over scenario and fault parameters, one
//! multi-process run per combination (and seed), one row per run in `experiment.csv`.
//!
//! ```toml
//! preset = "circle"                 # or: scenario = "my.toml" (relative to this file)
//! set = { agents = 100, on_neighbor_loss = "hold" }   # overrides for every run
//! fault = "crash:at_secs=1"         # a base fault; `fault.KEY` sweeps complete it
//! seeds = [0, 1]                    # default: the scenario's seed
//! [vary]                            # the cartesian product of these lists
//! "fault.agent" = [10, 30, 50, 70, 90]
//! method = ["one-sided", "two-sided"]
//! ```
//!
//! Runs go one after another (each multi-process run has the cores to itself), reusing the
//! built binaries; each run's directory is kept
//! under `OUT/runs/NNN` (so `wavechain report` can plot any of them), and every run
//! releases all of its processes and shared memory before the next starts.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use wavechain_config::Source;

use crate::execute::run_multiprocess;
use crate::runtime::{RobotBin, RuntimeError};
use crate::setup::Setup;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    preset: Option<String>,
    scenario: Option<PathBuf>,
    #[serde(default)]
    set: toml::Table,
    fault: Option<String>,
    #[serde(default)]
    seeds: Vec<u64>,
    #[serde(default)]
    vary: BTreeMap<String, Vec<toml::Value>>,
}

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{file}: {message}")]
    Bad { file: String, message: String },
    #[error("{file}: run {index} ({label}): {message}")]
    BadRun { file: String, index: usize, label: String, message: String },
}

/// One planned run: its label values and its scenario source.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    pub values: Vec<(String, String)>,
    pub seed: Option<u64>,
    pub source: Source,
}

/// Read the sweep file and expand it into runs (validated before any starts).
pub fn plan(path: &Path) -> Result<(Vec<String>, Vec<PlannedRun>), SweepError> {
    let file = path.display().to_string();
    let bad = |message: String| SweepError::Bad { file: file.clone(), message };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let sweep: SweepFile = toml::from_str(&text).map_err(|e| {
        let at = e.span().map(|sp| {
            let line = text[..sp.start.min(text.len())].matches('\n').count() + 1;
            format!("line {line}: ")
        });
        bad(format!("{}{}", at.unwrap_or_default(), e.message()))
    })?;
    if sweep.preset.is_some() && sweep.scenario.is_some() {
        return Err(bad("give `preset` or `scenario`, not both".into()));
    }
    let scenario_file = sweep.scenario.as_ref().map(|p| {
        if p.is_relative() {
            path.parent().unwrap_or(Path::new(".")).join(p)
        } else {
            p.clone()
        }
    });
    let keys: Vec<String> = sweep.vary.keys().cloned().collect();
    for (k, v) in &sweep.vary {
        if v.is_empty() {
            return Err(bad(format!("vary.\"{k}\" has no values")));
        }
        if k.starts_with("fault.") && sweep.fault.is_none() {
            return Err(bad(format!("vary.\"{k}\" needs a base `fault = \"KIND:...\"`")));
        }
    }
    // Cartesian product, last key fastest.
    let mut combos: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
    for (k, values) in &sweep.vary {
        combos = combos
            .into_iter()
            .flat_map(|c| values.iter().map(move |v| [c.clone(), vec![(k.clone(), v.clone())]].concat()))
            .collect();
    }
    let seeds: Vec<Option<u64>> =
        if sweep.seeds.is_empty() { vec![None] } else { sweep.seeds.iter().map(|s| Some(*s)).collect() };
    const MAX_RUNS: usize = 10_000;
    if combos.len() * seeds.len() > MAX_RUNS {
        return Err(bad(format!("{} runs; at most {MAX_RUNS} per experiment", combos.len() * seeds.len())));
    }
    let mut runs = Vec::new();
    for combo in &combos {
        for seed in &seeds {
            let mut overrides: Vec<(String, String)> =
                sweep.set.iter().map(|(k, v)| (k.clone(), v.to_string())).collect();
            let mut fault = sweep.fault.clone();
            for (k, v) in combo {
                let text = match v {
                    toml::Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                if let Some(fk) = k.strip_prefix("fault.") {
                    if let Some(f) = fault.as_mut() {
                        let sep = if f.contains(':') { "," } else { ":" };
                        let _ = write!(f, "{sep}{fk}={text}");
                    }
                } else {
                    overrides.push((k.clone(), text));
                }
            }
            if let Some(f) = &fault {
                let table = wavechain_config::fault_flag_to_toml(f).map_err(|e| bad(format!("fault `{f}`: {e}")))?;
                overrides.push(("fault[]".into(), table));
            }
            if let Some(sd) = seed {
                overrides.push(("seed".into(), sd.to_string()));
            }
            runs.push(PlannedRun {
                values: combo.iter().map(|(k, v)| (k.clone(), v.to_string().trim_matches('"').to_string())).collect(),
                seed: *seed,
                source: Source { preset: sweep.preset.clone(), file: scenario_file.clone(), overrides },
            });
        }
    }
    // Validate every run before the first starts.
    for (i, r) in runs.iter().enumerate() {
        let label = || r.values.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(", ");
        let checked = wavechain_config::load(&r.source)
            .map_err(|e| e.to_string())
            .and_then(|s| Setup::new(s).map_err(|e| e.to_string()))
            .and_then(|setup| {
                if setup.scenario.ros2.enabled {
                    return Err(
                        "ros2.enabled: `experiment` does not publish on ROS 2 (`run` and `simulate --ros2` do)".into(),
                    );
                }
                crate::execute::check_runtime_support(&setup)
            });
        if let Err(message) = checked {
            return Err(SweepError::BadRun { file: file.clone(), index: i, label: label(), message });
        }
    }
    Ok((keys, runs))
}

/// How one run of a sweep ended.
enum Ending {
    Ok,
    Aborted,
    Failed(String),
    Interrupted,
}

/// Run the experiment; write `OUT/experiment.csv` and `OUT/runs/NNN/`. With hosts (the
/// flags, or the scenario's `[hosts]`), every run goes across them.
pub fn run(
    path: &Path,
    out: &Path,
    robot_bin: &RobotBin,
    across: &crate::hosts::assign::HostsArgs,
) -> anyhow::Result<usize> {
    let (keys, runs) = plan(path)?;
    std::fs::create_dir_all(out)?;
    let mut csv = String::new();
    let _ = write!(csv, "run");
    for k in &keys {
        let _ = write!(csv, ",{}", csv_field(k));
    }
    csv.push_str(
        ",seed,status,window_max,nominal_window_max,blast_radius,blast_extent,lost,dropped,rejected,stale,wall_secs\n",
    );
    let bar = crate::progress::runs_bar("experiment", runs.len() as u64);
    let csv_path = out.join("experiment.csv");
    for (i, r) in runs.iter().enumerate() {
        let label = r.values.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ");
        bar.set_message(label);
        let scenario = wavechain_config::load(&r.source)?;
        let seed = scenario.seed;
        let setup = Setup::new(scenario)?;
        let dir = out.join("runs").join(format!("{i:03}"));
        // One ending per run, whichever way it ran: ok, aborted (a robot or a host was
        // lost under `abort`), failed, or interrupted (which ends the sweep).
        let (summary, fault_report, ending) = match across.request(&setup.scenario.hosts) {
            None => {
                let ex = run_multiprocess(&setup, &dir, robot_bin.clone(), true)?;
                let ending = match &ex.result {
                    Ok(()) => Ending::Ok,
                    Err(RuntimeError::Interrupted { .. }) => Ending::Interrupted,
                    Err(e) if e.is_robot_failure() => Ending::Aborted,
                    Err(e) => Ending::Failed(e.to_string()),
                };
                (ex.summary, ex.fault_report, ending)
            }
            Some(req) => {
                let ex = crate::hosts::across::execute_across(&setup, &req, &dir, true, &mut |_| {})
                    .map_err(|e| e.error.context(format!("run {i} across hosts")))?;
                let ending = match &ex.result {
                    Ok(()) => Ending::Ok,
                    Err(crate::hosts::RunAcrossError::Interrupted { .. }) => Ending::Interrupted,
                    Err(e) if e.is_host_failure() => Ending::Aborted,
                    Err(e) => Ending::Failed(e.to_string()),
                };
                (ex.summary, ex.fault_report, ending)
            }
        };
        let status = match ending {
            Ending::Ok => "ok".to_string(),
            Ending::Interrupted => {
                bar.abandon();
                std::fs::write(&csv_path, &csv)?;
                anyhow::bail!("interrupted after {i} runs; rows so far in {}", csv_path.display());
            }
            Ending::Aborted => "aborted".to_string(),
            Ending::Failed(e) => format!("failed: {e}"),
        };
        let s = &summary;
        let _ = write!(csv, "{i}");
        for (_, v) in &r.values {
            let _ = write!(csv, ",{}", csv_field(v));
        }
        let (nominal, radius, extent, lost) = match &s.faults {
            Some(f) => (
                f.nominal_window_max.to_string(),
                f.blast_radius.robots.to_string(),
                f.blast_radius.extent.to_string(),
                f.lost.iter().map(|j| j.to_string()).collect::<Vec<_>>().join(";"),
            ),
            None => (s.error.window_max.to_string(), "0".into(), "0".into(), String::new()),
        };
        let (d, rj, st) =
            fault_report.as_ref().map_or((0, 0, 0), |f| (f.counters.dropped, f.counters.rejected, f.counters.stale));
        let _ = writeln!(
            csv,
            ",{seed},{},{},{nominal},{radius},{extent},{lost},{d},{rj},{st},{}",
            csv_field(&status),
            s.error.window_max,
            s.perf.wall_secs
        );
        // Rows so far are on disk after every run.
        std::fs::write(&csv_path, &csv)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    outln!("{}", csv.trim_end());
    outln!("wrote {} ({} runs)", csv_path.display(), runs.len());
    Ok(runs.len())
}

/// A CSV field as RFC 4180 writes it: in double quotes (inner ones doubled) when it holds
/// a comma, a quote or a line break, as is otherwise (a failed run's message may).
fn csv_field(v: &str) -> std::borrow::Cow<'_, str> {
    if v.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", v.replace('"', "\"\"")).into()
    } else {
        v.into()
    }
}
