//! `wavechain replay` and `--live` after a simulation: a run directory streamed to the
//! Foxglove app.

use std::path::Path;

use super::ReplayArgs;
use crate::error::CliError;
use crate::setup::Setup;

pub(super) fn start_live(addr: &str) -> Result<crate::view::live::LiveServer, CliError> {
    crate::view::live::LiveServer::start(addr).map_err(CliError::bad_input)
}

/// Stream a run directory to the live view's clients.
pub(super) fn stream_dir(live: &crate::view::live::LiveServer, dir: &Path, wait_secs: f64) -> Result<(), CliError> {
    let run = crate::report::load_run(dir).map_err(CliError::bad_input)?;
    let setup = Setup::new(run.scenario.clone()).map_err(CliError::bad_input)?;
    let rec = crate::record::Recording {
        n_agents: run.n,
        dt_secs: setup.dt_secs,
        steps: run.steps.clone(),
        positions: run.positions.clone(),
        leaders: Vec::new(),
    };
    eprintln!("live view: streaming {} ({} frames) once a client is connected", dir.display(), rec.frames());
    live.stream(&setup, &rec, std::time::Duration::from_secs_f64(wait_secs.max(0.0)));
    Ok(())
}

pub(super) fn cmd_replay(args: &ReplayArgs) -> Result<(), CliError> {
    // Check the directory before listening.
    crate::report::load_run(&args.dir).map_err(CliError::bad_input)?;
    let addr = args.live.as_deref().unwrap_or(crate::view::live::DEFAULT_ADDR);
    let live = start_live(addr)?;
    stream_dir(&live, &args.dir, args.live_wait_secs)?;
    live.stop();
    Ok(())
}
