//! The `host` subcommand and `run --hosts`: the CLI's thin layer over [`super::daemon`]
//! and [`super::assign`] (error to exit-code mapping stays in `crate::cli`).

use anyhow::anyhow;

use super::assign::{assign, HostsRequest, CONTROL_TIMEOUT};
use super::daemon::{Daemon, DaemonOptions};
use super::protocol::{build_fingerprint, Request};
use super::session::SessionSpec;
use super::HostError;
use crate::cli::{CliError, HostArgs, RunArgs};
use crate::setup::Setup;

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
/// before any robot starts; nothing is written until then.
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
        eprintln!("  host {} at {}: {} (plan checked)", h.hello.name, h.endpoint, h.slice);
    }
    // Release step 0 on every host; this build stops here (each host says why).
    let mut refusal = None;
    for h in &assigned.hosts {
        if let Err(e) = h.client.call(&Request::Release { run: run.clone() }, CONTROL_TIMEOUT) {
            refusal.get_or_insert(e);
        }
    }
    assigned.release_all();
    match refusal {
        Some(e) => Err(CliError::from(anyhow!(e).context("running the chain across hosts"))),
        None => Err(CliError::from(anyhow!(
            "running the chain across hosts: the hosts accepted but no recording came back"
        ))),
    }
}
