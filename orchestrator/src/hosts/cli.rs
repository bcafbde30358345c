//! The `host` subcommand and `run --hosts`: the CLI's thin layer over [`super::daemon`]
//! and [`super::assign`] (error to exit-code mapping stays in `crate::cli`).

use anyhow::anyhow;

use super::assign::{assign, HostsRequest};
use super::daemon::{Daemon, DaemonOptions};
use super::protocol::build_fingerprint;
use super::run::{run_to_end, RunAcrossError};
use super::session::SessionSpec;
use super::HostError;
use crate::cli::{CliError, HostArgs, RunArgs};
use crate::output::write_run_dir;
use crate::setup::Setup;
use crate::summary::{PerfSummary, Summary};

/// Errors before anything ran: bad input (exit 2); others are failures (exit 1).
fn before_start(e: HostError) -> CliError {
    match e {
        HostError::Zenoh { .. } => CliError::from(anyhow!(e)),
        e => CliError::bad_input(anyhow!(e)),
    }
}

/// `wavechain host --listen tcp/ADDR:PORT [--connect ...] [--zenoh-config FILE]`.
pub fn cmd_host(args: &HostArgs) -> Result<(), CliError> {
    let opts = DaemonOptions {
        session: SessionSpec {
            listen: args.listen.clone(),
            connect: args.connect.clone(),
            config_file: args.zenoh_config.clone(),
            // Hosts may start in any order: connects are retried in the background.
            connect_deadline: None,
        },
        name: args.name.clone(),
        pretend_build: args.pretend_build.clone(),
        board_dir: args.board_dir.clone(),
    };
    crate::signals::install_handlers(true);
    let mut daemon = Daemon::start(&opts).map_err(before_start)?;
    eprintln!(
        "wavechain host {}: listening on {} (connect {}); {}",
        daemon.name(),
        args.listen.join(","),
        if args.connect.is_empty() { "-".into() } else { args.connect.join(",") },
        args.pretend_build.clone().unwrap_or_else(build_fingerprint)
    );
    daemon.serve_until(|| crate::signals::interrupted().is_some()).map_err(|e| CliError::from(anyhow!(e)))?;
    daemon.close().map_err(|e| CliError::from(anyhow!(e)))?;
    Ok(())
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

/// `wavechain run --hosts A,B,...` (or a scenario's `[hosts]`): [`execute_across`], then
/// the summary printed as for a one-host run, and the run's end as the exit code.
pub fn cmd_run_hosts(setup: &Setup, args: &RunArgs, req: &HostsRequest) -> Result<(), CliError> {
    if args.scenario.live.is_some() {
        return Err(CliError::bad_input(anyhow!(
            "--live watches the run board of a chain on this host; a chain across hosts has one board per host"
        )));
    }
    let dir = args.scenario.out_dir("run");
    let bar = crate::progress::bar(setup, "run");
    let ex = execute_across(setup, req, &dir, args.scenario.no_mcap, &mut |k| bar.set_position(k));
    bar.finish_and_clear();
    let ex = ex?;
    if let Some(report) = &ex.fault_report {
        crate::cli::print_fault_summary(&ex.summary, report);
    }
    crate::cli::print_summary(&ex.summary, &dir);
    if args.scenario.plots {
        crate::cli::cmd_report(&dir)?;
    }
    ex.result.map_err(|e| {
        let (interrupted, aborted) = (matches!(e, RunAcrossError::Interrupted { .. }), e.is_host_failure());
        crate::cli::ended_early(interrupted, aborted, anyhow!(e).context("running the chain across hosts"), &dir)
    })
}
