//! `wavechain simulate`: the chain in one process, the reference simulator.

use super::print::{print_fault_summary, print_summary};
use super::replay::{start_live, start_ros2, stream_dir};
use super::report::cmd_report;
use super::{setup_of, ScenarioArgs};
use crate::error::{ended_early, CliError};

pub(super) fn cmd_simulate(args: &ScenarioArgs) -> Result<(), CliError> {
    let setup = setup_of(args)?;
    crate::execute::check_simulate_support(&setup).map_err(|e| CliError::bad_input(anyhow::anyhow!(e)))?;
    let dir = args.out_dir("simulate");
    // Listen first: a port in use fails before anything runs.
    let live = args.live.as_deref().map(start_live).transpose()?;
    let ros2 = start_ros2(&setup.scenario)?;
    let bar = crate::progress::bar(&setup, "simulate");
    let views = crate::execute::Views { no_mcap: args.no_mcap, live: None, ros2: None };
    let crate::execute::Simulated { summary, fault_report, ended } =
        crate::execute::run_in_process_with(&setup, &dir, &mut |k| bar.set_position(k), views)?;
    bar.finish_and_clear();
    if let Some(report) = &fault_report {
        print_fault_summary(&summary, report);
    }
    print_summary(&summary, &dir);
    if args.plots {
        cmd_report(&dir)?;
    }
    if live.is_some() || ros2.is_some() {
        let events = crate::ros2::bag::rosout_events(&setup, fault_report.as_ref());
        stream_dir(live.as_ref(), ros2.as_ref(), &events, &dir, 60.0)?;
    }
    if let Some(live) = live {
        live.stop();
    }
    if let Some(node) = ros2 {
        node.stop();
    }
    match ended {
        crate::sim::Ended::Completed => Ok(()),
        // As `run` ends on the same crash: exit 3, what was recorded kept.
        crate::sim::Ended::Aborted { agent, step } => Err(ended_early(
            false,
            true,
            anyhow::anyhow!(
                "robot {agent} crashed after publishing step {step} (a crash fault; on_neighbor_loss = \"abort\")"
            ),
            &dir,
        )),
        crate::sim::Ended::Failed(e) => Err(ended_early(false, false, anyhow::Error::new(e), &dir)),
    }
}
