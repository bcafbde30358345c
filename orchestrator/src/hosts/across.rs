//! A run across hosts from start to its run directory: every host reached, checked and
//! assigned its slice, the chain run to its end, and what was recorded written as a
//! one-host run writes it. `wavechain run --hosts` and `experiment` run through here.

use anyhow::anyhow;

use super::assign::{assign, HostsRequest};
use super::run::run_to_end;
use super::{HostError, RunAcrossError};
use crate::error::CliError;
use crate::output::write_run_dir;
use crate::setup::Setup;
use crate::summary::{PerfSummary, Summary};

/// Errors before anything ran: bad input (exit 2); others are failures (exit 1).
pub(crate) fn before_start(e: HostError) -> CliError {
    match e {
        HostError::Zenoh { .. } => CliError::from(anyhow!(e)),
        e => CliError::bad_input(anyhow!(e)),
    }
}

/// A run across hosts, recorded: what `execute::Executed` is for a one-host run.
pub struct ExecutedAcross {
    pub summary: Summary,
    pub fault_report: Option<crate::faults::FaultReport>,
    /// `Err` when a host failed or was lost (`abort`), or on interruption; the run
    /// directory was written all the same.
    pub result: Result<(), RunAcrossError>,
}

/// Every host reached, checked and assigned its slice (nothing is written and no robot
/// starts before every check passed: an `Err` of exit code 2), then run to the end (or
/// its failure) and written to `dir` as one run directory, exactly as a one-host run
/// writes it. `Err` otherwise only when nothing could be recorded or written.
pub fn execute_across(
    setup: &Setup,
    req: &HostsRequest,
    dir: &std::path::Path,
    no_mcap: bool,
    progress: &mut dyn FnMut(u64),
) -> Result<ExecutedAcross, CliError> {
    let run = format!(
        "wchosts-{}-{}",
        std::process::id(),
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis())
    );
    let assigned = assign(setup, req, &run).map_err(before_start)?;
    for h in &assigned.hosts {
        eprintln!("  host {} at {}: {} (plan checked, robots connected)", h.hello.name, h.endpoint, h.slice);
    }
    let ended = run_to_end(setup, &assigned, progress);
    // Every host's robots stop and its resources go, whatever happened.
    assigned.release_all();
    // What was recorded is kept, whatever ended the run (as on one host).
    let Some(collected) = ended.collected else {
        let e = ended.result.err().map_or_else(|| anyhow!("no recording came back from the hosts"), |e| anyhow!(e));
        return Err(CliError::from(e.context("running the chain across hosts")));
    };
    let steps = collected.steps_done;
    let perf = PerfSummary {
        wall_secs: collected.wall_secs,
        steps_per_sec: steps as f64 / collected.wall_secs.max(1e-12),
        agent_steps_per_sec: steps as f64 * setup.n_agents as f64 / collected.wall_secs.max(1e-12),
        startup_secs: collected.hosts.iter().map(|h| h.startup_secs).reduce(f64::max),
        stale_samples: Some(collected.faults.counters.stale),
        rejected_samples: Some(collected.faults.counters.rejected),
        ..PerfSummary::default()
    };
    let mut summary = Summary::new("run", setup, &collected.metrics, steps, perf);
    summary.hosts = collected.hosts;
    let fault_report = crate::execute::fault_report(setup, &collected.metrics, &collected.faults, &mut summary);
    write_run_dir(dir, setup, &collected.recording, &summary).map_err(CliError::from)?;
    if let Some(report) = &fault_report {
        crate::output::write_json(&dir.join("faults.json"), report).map_err(CliError::from)?;
    }
    if let Some(states) = &collected.final_state {
        crate::output::write_final_state(dir, steps, setup.t_of(steps), states).map_err(CliError::from)?;
    }
    if !no_mcap {
        crate::view::mcap::write(dir, setup, &collected.recording, fault_report.as_ref())
            .map_err(|e| CliError::from(anyhow!(e).context("writing trajectory.mcap")))?;
    }
    Ok(ExecutedAcross { summary, fault_report, result: ended.result })
}
