//! A run directory: `summary.json`, `trajectory.csv`, `trajectory.npy`, `plan.csv`,
//! and `scenario.json` (the resolved scenario, to rerun or inspect it).

use std::fs;
use std::path::Path;

use anyhow::{Context, Result};

use crate::record::Recording;
use crate::setup::Setup;
use crate::summary::Summary;

/// Write everything of a finished (or cut-short) run into `dir`, creating it.
pub fn write_run_dir(dir: &Path, setup: &Setup, recording: &Recording, summary: &Summary) -> Result<()> {
    fs::create_dir_all(dir).with_context(|| format!("creating output directory {}", dir.display()))?;
    write_json(&dir.join("summary.json"), summary)?;
    write_json(&dir.join("scenario.json"), &setup.scenario)?;
    let f = dir.join("trajectory.csv");
    recording.write_csv(&f).with_context(|| format!("writing {}", f.display()))?;
    let f = dir.join("trajectory.npy");
    recording.write_npy(&f).with_context(|| format!("writing {}", f.display()))?;
    let f = dir.join("plan.csv");
    recording.write_plan_csv(setup, &f).with_context(|| format!("writing {}", f.display()))?;
    Ok(())
}

pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).context("serialising JSON")?;
    fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

/// `final_state.bin`: every robot's position and velocity at the last step, readable as
/// a start formation (`[initial] kind = "state"`).
pub fn write_final_state(
    dir: &Path,
    step: u64,
    t_secs: f64,
    states: &[wavechain_agent::integrate::Kinematics],
) -> Result<()> {
    let state = wavechain_config::ChainState {
        step,
        t_secs,
        positions: states.iter().map(|s| s.position).collect(),
        velocities: states.iter().map(|s| s.velocity).collect(),
    };
    let f = dir.join("final_state.bin");
    wavechain_config::write_state(&f, &state).with_context(|| format!("writing {}", f.display()))
}
