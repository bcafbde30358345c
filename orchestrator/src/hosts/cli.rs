//! The `host` subcommand and `run --hosts`: the CLI's thin layer over [`super::daemon`]
//! and [`super::assign`] (error to exit-code mapping stays in `crate::cli`).

use anyhow::anyhow;

use super::assign::{assign, HostsRequest};
use super::daemon::{Daemon, DaemonOptions};
use super::protocol::build_fingerprint;
use super::run::{run_to_end, RunAcrossError};
use super::session::SessionSpec;
use super::HostError;
use crate::cli::{CliError, HostArgs, RunArgs, EXIT_ABORTED, EXIT_FAILURE, EXIT_INTERRUPTED};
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
        work_dir: args.work_dir.clone(),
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

/// `wavechain run --hosts A,B,...`: every host reached, checked and assigned its slice
/// (nothing is written and no robot starts before every check passed), then run to the
/// end and written as one run directory, exactly as a one-host run writes it.
pub fn cmd_run_hosts(setup: &Setup, args: &RunArgs) -> Result<(), CliError> {
    let req = HostsRequest {
        endpoints: args.hosts.clone(),
        sizes: args.slices.clone(),
        weights: args.slice_weights.clone(),
        zenoh_config: args.zenoh_config.clone(),
    };
    let run = format!(
        "wchosts-{}-{}",
        std::process::id(),
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis())
    );
    let assigned = assign(setup, &req, &run).map_err(before_start)?;
    for h in &assigned.hosts {
        eprintln!("  host {} at {}: {} (plan checked, robots connected)", h.hello.name, h.endpoint, h.slice);
    }
    let dir = args.scenario.out_dir("run");
    let bar = crate::progress::bar(setup, "run");
    let ended = run_to_end(setup, &assigned, &mut |k| bar.set_position(k));
    bar.finish_and_clear();
    // Every host's robots stop and its resources go, whatever happened.
    assigned.release_all();
    let failure = ended.result.err().map(|e| {
        let code = match &e {
            RunAcrossError::Interrupted { .. } => EXIT_INTERRUPTED,
            e if e.is_host_failure() => EXIT_ABORTED,
            _ => EXIT_FAILURE,
        };
        CliError { code, error: anyhow!(e).context("running the chain across hosts") }
    });
    // What was recorded is kept, whatever ended the run (as on one host).
    let Some(collected) = ended.collected else {
        return Err(failure.unwrap_or_else(|| CliError::from(anyhow!("no recording came back from the hosts"))));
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
    write_run_dir(&dir, setup, &collected.recording, &summary).map_err(CliError::from)?;
    if let Some(report) = &fault_report {
        crate::output::write_json(&dir.join("faults.json"), report).map_err(CliError::from)?;
    }
    if let Some(states) = &collected.final_state {
        crate::output::write_final_state(&dir, steps, setup.t_of(steps), states).map_err(CliError::from)?;
    }
    if !args.scenario.no_mcap {
        crate::view::mcap::write(&dir, setup, &collected.recording, fault_report.as_ref())
            .map_err(|e| CliError::from(anyhow!(e).context("writing trajectory.mcap")))?;
    }
    if let Some(f) = failure {
        eprintln!("what was recorded up to the failure is in {}", dir.display());
        return Err(f);
    }
    crate::cli::print_summary(&summary, &dir);
    Ok(())
}
