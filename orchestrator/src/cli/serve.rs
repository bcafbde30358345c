//! `wavechain run --ros2 --serve`: the chain kept alive at real time (the serve engine,
//! docs/serve.md), fed by the ROS 2 node's `<ns>/target` subscription (docs/ros2.md).
//! Every refused target (the Path's own checks or the engine's) is an ERROR on
//! `/rosout`, every accepted leg and every arrival an INFO; SIGINT ends it with all
//! outputs.

use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::anyhow;
use ros2_client::log::LogLevel;

use super::print::{print_fault_summary, print_summary};
use super::replay::{start_live, start_ros2};
use super::report::cmd_report;
use super::RunArgs;
use crate::error::{ended_early, CliError};
use crate::execute::{serve_multiprocess_with, serve_setup, Executed, Views};
use crate::runtime::{RuntimeError, ServeEvent, ServeOptions};

pub(super) fn cmd_serve(args: &RunArgs) -> Result<(), CliError> {
    let scenario = args.scenario.load()?;
    if !scenario.ros2.enabled {
        return Err(CliError::bad_input(anyhow!(
            "--serve takes its targets from ROS 2 (a nav_msgs/msg/Path on <ros2.namespace>/target): add --ros2; \
             nothing was run (see docs/serve.md)"
        )));
    }
    if args.across.request(&scenario.hosts).is_some() {
        return Err(CliError::bad_input(anyhow!(
            "--serve keeps a chain on this host alive; a chain across hosts (--hosts or [hosts]) cannot be served; \
             nothing was run"
        )));
    }
    let (mut setup, rtf) = serve_setup(scenario).map_err(CliError::bad_input)?;
    let robot_bin = args.robot_bin()?;
    let dir = args.scenario.out_dir("run");
    let live = args.scenario.live.as_deref().map(start_live).transpose()?;
    let Some(mut node) = start_ros2(&setup.scenario)? else {
        return Err(CliError::bad_input(anyhow!("--serve needs --ros2")));
    };
    let sub = node.subscribe_target().map_err(|e| CliError::from(anyhow::Error::new(e)))?;
    let opts = ServeOptions::paced(&setup, rtf);
    let dt_secs = setup.dt_secs;
    let (tx, rx) = std::sync::mpsc::channel::<Vec<[f64; 3]>>();
    let stop = AtomicBool::new(false);
    let node = &node;
    let views = Views { no_mcap: args.scenario.no_mcap, live: live.as_ref(), ros2: Some(node) };
    eprintln!(
        "serving: targets on {}/target (nav_msgs/msg/Path), SIGINT ends the run",
        if node.namespace() == "/" { "" } else { node.namespace() }
    );
    let executed = std::thread::scope(|scope| {
        let (sub, stop, tx) = (&sub, &stop, tx);
        scope.spawn(move || sub.forward(node, &tx, stop, &|| node.sim_time_ns()));
        let mut events = |e: ServeEvent| log_event(node, dt_secs, &e);
        let executed = serve_multiprocess_with(&mut setup, &dir, robot_bin, true, &rx, &opts, &mut events, views);
        stop.store(true, Ordering::Release);
        executed
    });
    let Executed { summary, fault_report, result } = executed?;
    // The run's faults and losses, in simulated time, once the run is recorded (as `run --ros2`).
    for (t_ns, level, text) in crate::ros2::bag::rosout_events(&setup, fault_report.as_ref()) {
        node.log(t_ns, level, &text);
    }
    // Let the last frame and log records reach the subscribers, then leave the domain.
    std::thread::sleep(std::time::Duration::from_millis(500));
    if let Some(live) = live {
        live.stop();
    }
    if let Some(report) = &fault_report {
        print_fault_summary(&summary, report);
    }
    print_summary(&summary, &dir);
    if args.scenario.plots {
        cmd_report(&dir)?;
    }
    result.map_err(|e| {
        let (interrupted, aborted) = (matches!(e, RuntimeError::Interrupted { .. }), e.is_robot_failure());
        ended_early(interrupted, aborted, anyhow::Error::new(e), &dir)
    })
}

/// A serve event on `/rosout` (and stderr), stamped with the chain's simulated time.
fn log_event(node: &crate::ros2::Ros2Node, dt_secs: f64, e: &ServeEvent) {
    let ns = |step: u64| (step as f64 * dt_secs * 1e9).round() as u64;
    let (t_ns, level, text) = match e {
        ServeEvent::Refused(why) => (node.sim_time_ns(), LogLevel::Error, format!("target refused: {why}")),
        ServeEvent::Accepted { leg, handover_step, arrive_step } => (
            ns(*handover_step),
            LogLevel::Info,
            format!(
                "target accepted: leg {leg}, hand-over at step {handover_step} (t = {:.3} s), arrival at step \
                 {arrive_step} (t = {:.3} s)",
                *handover_step as f64 * dt_secs,
                *arrive_step as f64 * dt_secs
            ),
        ),
        ServeEvent::Arrived { leg, step } => {
            (ns(*step), LogLevel::Info, format!("leg {leg} arrived: step {step} (t = {:.3} s)", *step as f64 * dt_secs))
        }
    };
    eprintln!("serve: {text}");
    node.log(t_ns, level, &text);
}
