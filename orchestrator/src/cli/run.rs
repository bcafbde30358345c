//! `wavechain run`: one OS process per robot on this host, or the chain across hosts.

use anyhow::anyhow;

use super::print::{print_fault_summary, print_summary};
use super::replay::{start_live, start_ros2};
use super::report::cmd_report;
use super::{setup_of, RunArgs};
use crate::error::{ended_early, CliError};
use crate::execute::Executed;
use crate::hosts::across::execute_across;
use crate::hosts::assign::HostsRequest;
use crate::hosts::RunAcrossError;
use crate::runtime::RuntimeError;
use crate::setup::Setup;

pub(super) fn cmd_run(args: &RunArgs) -> Result<(), CliError> {
    if args.serve {
        return super::serve::cmd_serve(args);
    }
    let setup = setup_of(&args.scenario)?;
    crate::execute::check_runtime_support(&setup).map_err(|e| CliError::bad_input(anyhow::anyhow!(e)))?;
    if let Some(req) = args.across.request(&setup.scenario.hosts) {
        return cmd_run_hosts(&setup, args, &req);
    }
    let robot_bin = args.robot_bin()?;
    let dir = args.scenario.out_dir("run");
    let live = args.scenario.live.as_deref().map(start_live).transpose()?;
    let ros2 = start_ros2(&setup.scenario)?;
    let views = crate::execute::Views { no_mcap: args.scenario.no_mcap, live: live.as_ref(), ros2: ros2.as_ref() };
    let Executed { summary, fault_report, result } =
        crate::execute::run_multiprocess_with(&setup, &dir, robot_bin, true, views)?;
    if let Some(node) = &ros2 {
        // The run's faults and losses, in simulated time, once the run is recorded.
        for (t_ns, level, text) in crate::ros2::bag::rosout_events(&setup, fault_report.as_ref()) {
            node.log(t_ns, level, &text);
        }
    }
    if live.is_some() || ros2.is_some() {
        // Let the last frame reach the clients, then close the socket.
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    if let Some(live) = live {
        live.stop();
    }
    if let Some(node) = ros2 {
        node.stop();
    }
    if let Some(report) = &fault_report {
        print_fault_summary(&summary, report);
    }
    print_summary(&summary, &dir);
    if args.scenario.plots {
        cmd_report(&dir)?;
    }
    match result {
        Ok(()) => Ok(()),
        Err(e) => {
            let (interrupted, aborted) = (matches!(e, RuntimeError::Interrupted { .. }), e.is_robot_failure());
            Err(ended_early(interrupted, aborted, anyhow::Error::new(e), &dir))
        }
    }
}

/// `wavechain run --hosts A,B,...` (or a scenario's `[hosts]`): [`execute_across`], then
/// the summary printed as for a one-host run, and the run's end as the exit code.
pub(super) fn cmd_run_hosts(setup: &Setup, args: &RunArgs, req: &HostsRequest) -> Result<(), CliError> {
    if args.scenario.live.is_some() {
        return Err(CliError::bad_input(anyhow!(
            "--live watches the run board of a chain on this host; a chain across hosts has one board per host"
        )));
    }
    if setup.scenario.ros2.enabled {
        return Err(CliError::bad_input(anyhow!(
            "ros2.enabled (--ros2) watches the run board of a chain on this host; a chain across hosts has one board per host"
        )));
    }
    let dir = args.scenario.out_dir("run");
    let bar = crate::progress::bar(setup, "run");
    let ex = execute_across(setup, req, &dir, args.scenario.no_mcap, &mut |k| bar.set_position(k));
    bar.finish_and_clear();
    let ex = ex?;
    if let Some(report) = &ex.fault_report {
        print_fault_summary(&ex.summary, report);
    }
    print_summary(&ex.summary, &dir);
    if args.scenario.plots {
        cmd_report(&dir)?;
    }
    ex.result.map_err(|e| {
        let (interrupted, aborted) = (matches!(e, RunAcrossError::Interrupted { .. }), e.is_host_failure());
        ended_early(interrupted, aborted, anyhow!(e).context("running the chain across hosts"), &dir)
    })
}
