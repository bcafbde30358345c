//! `wavechain replay` and `--live` after a simulation: a run directory streamed to the
//! Foxglove app.

use std::path::Path;

use super::ReplayArgs;
use crate::error::CliError;
use crate::setup::Setup;

/// Start the ROS 2 node of a scenario with `ros2.enabled` (none without): a bad
/// `ROS_DOMAIN_ID` or namespace is bad input, a DDS failure a failure.
pub(super) fn start_ros2(s: &wavechain_config::Scenario) -> Result<Option<crate::ros2::Ros2Node>, CliError> {
    if !s.ros2.enabled {
        return Ok(None);
    }
    crate::ros2::Ros2Node::start(&s.ros2).map(Some).map_err(|e| match e {
        crate::ros2::Ros2Error::Dds { .. } => CliError::from(anyhow::Error::new(e)),
        _ => CliError::bad_input(e),
    })
}

pub(super) fn start_live(addr: &str) -> Result<crate::view::live::LiveServer, CliError> {
    crate::view::live::LiveServer::start(addr).map_err(CliError::bad_input)
}

/// Stream a run directory to the live view's clients and/or the ROS 2 node's
/// subscribers (both at once, each at its own pace), each after waiting up to
/// `wait_secs` for a first client; `events` go to `/rosout` as the stream passes them.
pub(super) fn stream_dir(
    live: Option<&crate::view::live::LiveServer>,
    ros2: Option<&crate::ros2::Ros2Node>,
    events: &[(u64, ros2_client::log::LogLevel, String)],
    dir: &Path,
    wait_secs: f64,
) -> Result<(), CliError> {
    let run = crate::report::load_run(dir).map_err(CliError::bad_input)?;
    let setup = Setup::new(run.scenario.clone()).map_err(CliError::bad_input)?;
    let rec = crate::record::Recording {
        n_agents: run.n,
        dt_secs: setup.dt_secs,
        steps: run.steps.clone(),
        positions: run.positions.clone(),
        leaders: Vec::new(),
    };
    let wait = std::time::Duration::from_secs_f64(wait_secs.max(0.0));
    std::thread::scope(|scope| {
        if let Some(live) = live {
            eprintln!("live view: streaming {} ({} frames) once a client is connected", dir.display(), rec.frames());
            scope.spawn(|| live.stream(&setup, &rec, wait));
        }
        if let Some(node) = ros2 {
            eprintln!("ros2: streaming {} ({} frames) once a subscriber is discovered", dir.display(), rec.frames());
            scope.spawn(|| node.stream(&setup, &rec, events, wait));
        }
    });
    Ok(())
}

pub(super) fn cmd_replay(args: &ReplayArgs) -> Result<(), CliError> {
    // Check the directory before listening.
    let run = crate::report::load_run(&args.dir).map_err(CliError::bad_input)?;
    // `--ros2` alone publishes on ROS 2 only; the live view otherwise (and with `--live`).
    let live = match (&args.live, args.ros2) {
        (None, true) => None,
        (addr, _) => Some(start_live(addr.as_deref().unwrap_or(crate::view::live::DEFAULT_ADDR))?),
    };
    let ros2 = if args.ros2 {
        let mut s = run.scenario.clone();
        s.ros2.enabled = true;
        start_ros2(&s)?
    } else {
        None
    };
    // A run directory keeps its faults as text (faults.json): the stream is the frames.
    stream_dir(live.as_ref(), ros2.as_ref(), &[], &args.dir, args.live_wait_secs)?;
    if let Some(live) = live {
        live.stop();
    }
    if let Some(node) = ros2 {
        node.stop();
    }
    Ok(())
}
