//! `trajectory.mcap`: the recorded frames as Foxglove messages (see the module above),
//! written next to `trajectory.npy` by `simulate`, `run` and every experiment row.

use std::path::Path;

use foxglove::messages::log::Level;
use foxglove::{Context, McapCompression, McapWriteOptions};

use super::scene::{step_ns, Channels, SceneSpec};
use crate::faults::FaultReport;
use crate::record::Recording;
use crate::setup::Setup;

pub const FILE: &str = "trajectory.mcap";

/// Where the file is written before it replaces `FILE` (the SDK creates only new files).
const PARTIAL: &str = "trajectory.mcap.partial";

#[derive(Debug, thiserror::Error)]
pub enum McapError {
    #[error("{path}: {source}")]
    Foxglove { path: String, source: foxglove::FoxgloveError },
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
}

/// Write `dir/trajectory.mcap`: one `/chain`, `/error` and `/plan` message per recorded
/// frame, and the fault events on `/faults`. It replaces the file of an earlier run of the
/// same directory once complete (written as `trajectory.mcap.partial`, then renamed): the
/// SDK's writer refuses an existing file, and a failed write keeps the old one.
pub fn write(dir: &Path, setup: &Setup, rec: &Recording, faults: Option<&FaultReport>) -> Result<(), McapError> {
    let (path, partial) = (dir.join(FILE), dir.join(PARTIAL));
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |source| McapError::Io { path, source }
    };
    // What an interrupted write of an earlier run left.
    match std::fs::remove_file(&partial) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&partial)(e)),
        _ => {}
    }
    write_to(&partial, setup, rec, faults)?;
    std::fs::rename(&partial, &path).map_err(io(&path))
}

fn write_to(path: &Path, setup: &Setup, rec: &Recording, faults: Option<&FaultReport>) -> Result<(), McapError> {
    let err = |source| McapError::Foxglove { path: path.display().to_string(), source };
    // A context of its own: experiments write many files from one process.
    let ctx = Context::new();
    let options = McapWriteOptions::new().compression(Some(McapCompression::Lz4)).profile("wavechain");
    let writer = ctx.mcap_writer_with_options(options).create_new_buffered_file(path).map_err(err)?;
    let channels = Channels::new(&ctx).map_err(err)?;
    let spec = SceneSpec::new(setup);
    let n = rec.n_agents;
    for (f, &step) in rec.steps.iter().enumerate() {
        channels.log_frame(&spec, setup, step, &rec.positions[f * n..(f + 1) * n], rec.leaders.get(f));
    }
    if let Some(report) = faults {
        for (t_ns, level, message) in fault_events(setup, report) {
            channels.log_event(t_ns, level, message);
        }
    }
    writer.close().map_err(err)?;
    Ok(())
}

/// Each fault when it takes effect (its step or time, else the start) and each detected
/// loss at its last published step, in simulated time.
pub fn fault_events(setup: &Setup, report: &FaultReport) -> Vec<(u64, Level, String)> {
    let mut events = Vec::new();
    for e in &report.faults {
        let v = serde_json::to_value(&e.spec).unwrap_or_default();
        let step = v.get("at_step").and_then(|s| s.as_u64());
        let secs = v.get("at_secs").and_then(|s| s.as_f64());
        let t_ns = match (step, secs) {
            (Some(k), _) => step_ns(setup, k),
            (None, Some(t)) => (t * 1e9).round() as u64,
            _ => 0,
        };
        let kind = v.get("kind").and_then(|k| k.as_str()).unwrap_or("fault").to_string();
        events.push((
            t_ns,
            Level::Warning,
            format!("fault #{} {kind} on robots {:?}: {}", e.index, e.agents, e.takes_effect),
        ));
    }
    for d in &report.detections {
        let step = d.last_published_step.map_or(0, |k| k + 1);
        events.push((
            step_ns(setup, step),
            Level::Error,
            format!("robot {} (pid {}) lost after step {:?}: {}", d.agent, d.pid, d.last_published_step, d.how),
        ));
    }
    events.sort_by_key(|e| e.0);
    events
}
