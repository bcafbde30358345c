//! Running a scenario through the multi-process runtime and recording it: the one path
//! `run`, `experiment` and `paper` share.

use std::path::Path;

use anyhow::{Context, Result};

use crate::faults::{FaultInfo, FaultReport};
use crate::output::write_run_dir;
use crate::record::Recording;
use crate::runtime::{LaunchOptions, RobotBin, RuntimeError, ServeEnd, ServeEvent, ServeOptions, Swarm};
use crate::setup::Setup;
use crate::sim::{simulate, simulate_with_faults, Ended, Outcome, SimError};
use crate::summary::{PerfSummary, RecordSummary, Summary};

/// What the multi-process runtime does not do (yet), as a message for the user; the
/// simulator does all of it.
pub fn check_runtime_support(setup: &Setup) -> Result<(), String> {
    if setup.scenario.integrator == wavechain_config::Integrator::Rk4 {
        return Err("integrator = \"rk4\" is available in `simulate` only: each RK4 stage would need its own neighbour exchange".into());
    }
    if setup.legs.len() > wavechain_agent::board::MAX_LEGS {
        return Err(format!("the runtime takes at most {} legs (manoeuvres)", wavechain_agent::board::MAX_LEGS));
    }
    if setup.post.damping_weight > 0.0 && setup.post.damping_substeps != 1 {
        return Err(format!(
            "post_arrival.damping with {} sub-steps runs in `simulate` only: in the runtime each sub-step is a neighbour exchange; set post_arrival.damping_substeps = 1",
            setup.post.damping_substeps
        ));
    }
    Ok(())
}

/// What a run shows besides its files: `trajectory.mcap` (on unless `--no-mcap`; with
/// `ros2.enabled` also `trajectory.ros2.mcap`), the live view (`--live`) and the ROS 2
/// node (`--ros2`), both watching the run's board.
#[derive(Debug, Default, Clone, Copy)]
pub struct Views<'a> {
    pub no_mcap: bool,
    pub live: Option<&'a crate::view::live::LiveServer>,
    pub ros2: Option<&'a crate::ros2::Ros2Node>,
}

/// The recordings of a finished run: `trajectory.mcap`, and `trajectory.ros2.mcap` when
/// the scenario has `ros2.enabled`; none with `--no-mcap`.
fn write_views(
    dir: &Path,
    setup: &Setup,
    rec: &Recording,
    faults: Option<&FaultReport>,
    views: &Views<'_>,
) -> Result<()> {
    if views.no_mcap {
        return Ok(());
    }
    crate::view::mcap::write(dir, setup, rec, faults)?;
    if setup.scenario.ros2.enabled {
        crate::ros2::bag::write(dir, setup, rec, faults)?;
    }
    Ok(())
}

/// What `simulate` does not do, as a message for the user: the faults whose meaning is
/// a real process's (`kill` at a wall-clock time, `freeze` for a wall-clock duration),
/// each named. Every other fault kind is step-exact and runs in-process as in `run`.
pub fn check_simulate_support(setup: &Setup) -> Result<(), String> {
    let wall: Vec<String> = setup
        .scenario
        .fault
        .iter()
        .enumerate()
        .filter(|(_, f)| f.kind.is_wall_clock())
        .map(|(i, f)| format!("fault[{i}] (kind `{}`)", f.kind.name()))
        .collect();
    if wall.is_empty() {
        return Ok(());
    }
    Err(format!(
        "{}: `kill` and `freeze` act on a real robot process at a wall-clock time, and `simulate` runs no processes; \
         use `run` for them (every other fault kind is step-exact and runs in `simulate` as in `run`)",
        wall.join(", ")
    ))
}

/// Simulate in-process and write the run directory (`simulate`, `paper --in-process`).
pub fn run_in_process(setup: &Setup, dir: &Path, progress: &mut dyn FnMut(u64)) -> Result<Simulated> {
    run_in_process_with(setup, dir, progress, Views::default())
}

/// A simulated run: its summary, its fault report, and how it ended.
#[derive(Debug)]
pub struct Simulated {
    pub summary: Summary,
    pub fault_report: Option<FaultReport>,
    /// [`Ended::Aborted`]: a robot crashed under `abort` (the CLI's exit 3, as `run`);
    /// [`Ended::Failed`]: the run could not go on (exit 1). The directory was written
    /// all the same.
    pub ended: Ended,
}

/// `run_in_process`, with or without `trajectory.mcap`. The scenario's step-exact faults
/// run as `run` runs them (`faults.json`, the fault-free reference in the summary);
/// wall-clock faults are refused ([`check_simulate_support`]). Errors when nothing could
/// run (a law that could not be built) or the directory could not be written.
pub fn run_in_process_with(
    setup: &Setup,
    dir: &Path,
    progress: &mut dyn FnMut(u64),
    views: Views<'_>,
) -> Result<Simulated> {
    check_simulate_support(setup).map_err(anyhow::Error::msg)?;
    let outcome = simulate_with_faults(setup, &crate::faults::records(&setup.scenario), progress);
    if let Ended::Failed(e @ (SimError::Law { .. } | SimError::Rk4(_))) = &outcome.ended {
        return Err(anyhow::Error::new(e.clone()));
    }
    let steps = outcome.steps_done as f64;
    let perf = PerfSummary {
        wall_secs: outcome.wall_secs,
        steps_per_sec: steps / outcome.wall_secs.max(1e-12),
        agent_steps_per_sec: steps * setup.n_agents as f64 / outcome.wall_secs.max(1e-12),
        ..PerfSummary::default()
    };
    let mut summary = Summary::new("simulate", setup, &outcome.metrics, outcome.steps_done, perf);
    if setup.legs.len() > 1 {
        summary.legs = outcome.legs.clone();
    }
    let ended = match &outcome.ended {
        Ended::Completed => "completed",
        Ended::Aborted { .. } => "aborted",
        Ended::Failed(_) => "failed",
    };
    summary.recording = Some(RecordSummary::of(&outcome.recording, ended));
    let info = fault_info_of_simulation(&outcome);
    let fault_report = fault_report_of(setup, &outcome.metrics, &info, Some(&outcome.recording), &mut summary);
    write_run_dir(dir, setup, &outcome.recording, &summary)?;
    if let Some(report) = &fault_report {
        crate::output::write_json(&dir.join("faults.json"), report)?;
    }
    // Only a completed run has one consistent final step (as in `run`).
    if outcome.ended.is_completed() {
        crate::output::write_final_state(
            dir,
            outcome.steps_done,
            setup.t_of(outcome.steps_done),
            &outcome.final_state,
        )?;
    }
    write_views(dir, setup, &outcome.recording, fault_report.as_ref(), &views)?;
    Ok(Simulated { summary, fault_report, ended: outcome.ended })
}

/// A finished (or aborted) run: its summary, its fault report, and how it ended.
#[derive(Debug)]
pub struct Executed {
    pub summary: Summary,
    pub fault_report: Option<FaultReport>,
    /// `Err` when a robot died or hung (abort policy), or on interruption; the run
    /// directory was written all the same.
    pub result: Result<(), RuntimeError>,
}

/// Launch, run to the end, record, shut down, write `dir` (with `faults.json` and the
/// fault-free reference when the scenario has faults). Errors only when the run could
/// not be started or its directory not written.
pub fn run_multiprocess(setup: &Setup, dir: &Path, robot_bin: RobotBin, handle_interrupts: bool) -> Result<Executed> {
    run_multiprocess_with(setup, dir, robot_bin, handle_interrupts, Views::default())
}

/// `run_multiprocess`, with or without `trajectory.mcap`, watched live or not. The live
/// view is a thread reading the run board; the robots do not know it is there.
pub fn run_multiprocess_with(
    setup: &Setup,
    dir: &Path,
    robot_bin: RobotBin,
    handle_interrupts: bool,
    views: Views<'_>,
) -> Result<Executed> {
    let opts = LaunchOptions { robot_bin, board_dir: None, handle_interrupts };
    let mut swarm = Swarm::launch(setup, &opts).context("starting the robot processes")?;
    let startup = swarm.startup_secs();
    tracing::info!("{} robots connected in {startup:.3} s", setup.n_agents);
    let bar = crate::progress::bar(setup, "run");
    let stop_watch = std::sync::atomic::AtomicBool::new(false);
    let result = std::thread::scope(|scope| {
        if let Some(live) = views.live {
            let (board, stop) = (swarm.board_path().to_path_buf(), &stop_watch);
            scope.spawn(move || crate::view::live::watch_board(live, setup, &board, stop));
        }
        if let Some(node) = views.ros2 {
            let (board, stop) = (swarm.board_path().to_path_buf(), &stop_watch);
            scope.spawn(move || node.watch_board(setup, &board, stop));
        }
        let result = swarm.run_scenario(setup, &mut |k| bar.set_position(k));
        stop_watch.store(true, std::sync::atomic::Ordering::Release);
        result
    });
    bar.finish_and_clear();
    let end = match &result {
        Ok(()) => End::Completed,
        Err(_) => End::Early,
    };
    finish(setup, dir, swarm, startup, result, end, views)
}

/// How a run on this host ended, for [`finish`].
enum End {
    /// Every step of the run.
    Completed,
    /// A served run ended cleanly at this step: `consistent` when every robot completed
    /// it and waits on the budget (then it has a final state).
    Served { step: u64, consistent: bool, how: &'static str },
    /// An error ended it (`result` says which).
    Early,
}

/// After a run on this host: settle after a robot's failure, record, shut down, write
/// `dir` (the one ending of `run` and of a served run).
fn finish(
    setup: &Setup,
    dir: &Path,
    mut swarm: Swarm,
    startup: f64,
    result: Result<(), RuntimeError>,
    end: End,
    views: Views<'_>,
) -> Result<Executed> {
    let wall = swarm.running_secs();
    // A robot's death or hang: the others go on as far as they can, and only then is the
    // chain read, so that the same failure keeps the same frames and accounting whatever
    // the timing (an interruption is read where it stopped).
    let failed = match &result {
        Err(RuntimeError::RobotDied { agent, .. } | RuntimeError::RobotHung { agent, .. }) => Some(*agent),
        _ => None,
    };
    if let Some(agent) = failed {
        swarm
            .settle_after_failure(agent, std::time::Duration::from_secs_f64(setup.scenario.runtime.step_deadline_secs));
    }
    let (recording, last_step) = swarm.recording(setup);
    let metrics = swarm.metrics();
    let rss = swarm.peak_rss_bytes_per_agent();
    let fault_info = swarm.fault_info();
    // Only a completed run has one consistent final step.
    let (steps_done, final_state) = match end {
        End::Completed => (setup.steps, Some(swarm.states())),
        End::Served { step, consistent, .. } => (step, consistent.then(|| swarm.states())),
        End::Early => (last_step, None),
    };
    swarm.shutdown();
    let perf = PerfSummary {
        wall_secs: wall,
        steps_per_sec: steps_done as f64 / wall.max(1e-12),
        agent_steps_per_sec: steps_done as f64 * setup.n_agents as f64 / wall.max(1e-12),
        startup_secs: Some(startup),
        peak_rss_bytes_per_agent: rss,
        stale_samples: Some(fault_info.counters.stale),
        rejected_samples: Some(fault_info.counters.rejected),
    };
    let mut summary = Summary::new("run", setup, &metrics, steps_done, perf);
    let ended = match (&result, &end) {
        (Ok(()), End::Served { how, .. }) => *how,
        (Ok(()), _) => "completed",
        (Err(RuntimeError::Interrupted { .. }), _) => "interrupted",
        (Err(e), _) if e.is_robot_failure() => "aborted",
        (Err(_), _) => "failed",
    };
    summary.recording = Some(RecordSummary::of(&recording, ended));
    if matches!(end, End::Served { .. }) {
        // The robots' error windows are the launch's (after leg 0's arrival, against the
        // leg in charge); each leg's error against its own target is in `legs`.
        let [lo, hi] = setup.windows.bounds[0];
        (summary.error.window_start_secs, summary.error.window_end_secs) = (setup.t_of(lo), setup.t_of(hi));
        summary.legs = crate::sim::LegWindows::of_recording(setup, &recording);
    }
    let fault_report = fault_report_of(setup, &metrics, &fault_info, Some(&recording), &mut summary);
    // What was recorded is kept, whatever ended the run.
    write_run_dir(dir, setup, &recording, &summary)?;
    if matches!(end, End::Served { .. }) {
        // After `write_run_dir`, which makes `dir`.
        write_leg_points(dir, setup)?;
    }
    if let Some(report) = &fault_report {
        crate::output::write_json(&dir.join("faults.json"), report)?;
    }
    if let Some(states) = &final_state {
        crate::output::write_final_state(dir, steps_done, setup.t_of(steps_done), states)?;
    }
    write_views(dir, setup, &recording, fault_report.as_ref(), &views)?;
    Ok(Executed { summary, fault_report, result })
}

/// Serve a chain on this host (`run --serve`, [`Swarm::serve`]): launch, serve the
/// targets from `targets` at `opts`' pace until SIGINT (with `handle_interrupts`), the
/// source's close or the run's last step, then record as `run` does; every accepted
/// target is a leg of the recorded scenario (`scenario.json`'s `legs`, its points in
/// `leg_<i>.csv`), and `summary.json`'s `legs` has each one's error. `setup` must have
/// `runtime.real_time_factor = 0` (the robots step in lockstep; `opts` is the pace) and
/// a fixed `duration_secs` (the run's horizon); [`serve_setup`] makes one so.
pub fn serve_multiprocess(
    setup: &mut Setup,
    dir: &Path,
    robot_bin: RobotBin,
    handle_interrupts: bool,
    targets: &std::sync::mpsc::Receiver<Vec<[f64; 3]>>,
    opts: &ServeOptions,
    events: &mut dyn FnMut(ServeEvent),
) -> Result<Executed> {
    serve_multiprocess_with(setup, dir, robot_bin, handle_interrupts, targets, opts, events, Views::default())
}

/// `serve_multiprocess`, watched live (`--live`) and/or by the ROS 2 node (`--ros2`) as
/// `run` is, and with `trajectory.mcap` (and `trajectory.ros2.mcap`) unless `no_mcap`.
/// The watchers read the board with the launch's setup (the served legs are pushed onto
/// `setup` while they read): the frames' positions are the chain's, the target curve
/// and the error in them those of the launch's leg; the recordings written at the end
/// have every leg.
#[allow(clippy::too_many_arguments)]
pub fn serve_multiprocess_with(
    setup: &mut Setup,
    dir: &Path,
    robot_bin: RobotBin,
    handle_interrupts: bool,
    targets: &std::sync::mpsc::Receiver<Vec<[f64; 3]>>,
    opts: &ServeOptions,
    events: &mut dyn FnMut(ServeEvent),
    views: Views<'_>,
) -> Result<Executed> {
    let watched = if views.live.is_some() || views.ros2.is_some() {
        Some(Setup::new(setup.scenario.clone()).context("the watchers' copy of the setup")?)
    } else {
        None
    };
    let launch = LaunchOptions { robot_bin, board_dir: None, handle_interrupts };
    let mut swarm = Swarm::launch(setup, &launch).context("starting the robot processes")?;
    let startup = swarm.startup_secs();
    tracing::info!("{} robots connected in {startup:.3} s; serving", setup.n_agents);
    let stop_watch = std::sync::atomic::AtomicBool::new(false);
    let board = swarm.board_path().to_path_buf();
    let served = std::thread::scope(|scope| {
        if let Some(watched) = &watched {
            if let Some(live) = views.live {
                let (board, stop) = (&board, &stop_watch);
                scope.spawn(move || crate::view::live::watch_board(live, watched, board, stop));
            }
            if let Some(node) = views.ros2 {
                let (board, stop) = (&board, &stop_watch);
                scope.spawn(move || node.watch_board(watched, board, stop));
            }
        }
        let served = swarm.serve(setup, targets, opts, events);
        stop_watch.store(true, std::sync::atomic::Ordering::Release);
        served
    });
    let (result, end) = match served {
        Ok(e @ ServeEnd::Interrupted { step }) => {
            (Ok(()), End::Served { step, consistent: false, how: serve_end_name(&e) })
        }
        Ok(e) => (Ok(()), End::Served { step: e.step(), consistent: true, how: serve_end_name(&e) }),
        Err(e) => (Err(e), End::Early),
    };
    finish(setup, dir, swarm, startup, result, end, views)
}

/// `summary.json`'s `recording.ended` of a served run.
fn serve_end_name(end: &ServeEnd) -> &'static str {
    match end {
        ServeEnd::Interrupted { .. } => "interrupted",
        ServeEnd::Drained { .. } => "drained",
        ServeEnd::Horizon { .. } => "completed",
    }
}

/// A scenario made ready to serve: its horizon fixed (`duration_secs`, which later legs
/// would otherwise move) and its robots in lockstep; returns the setup and the pace
/// (`runtime.real_time_factor`, 0: real time).
/// Refused: post-arrival feedback (its switch step is fixed at launch, where a
/// `[[legs]]` run has its last leg's arrival), and what `run` does not do.
pub fn serve_setup(mut scenario: wavechain_config::Scenario) -> Result<(Setup, f64)> {
    if scenario.post_arrival.is_active() {
        anyhow::bail!(
            "a served run takes no post_arrival feedback yet: its switch step is fixed at launch, and a leg served \
             later would run under it unplanned; set post_arrival.damping = 0 and post_arrival.absorbing_leader = false"
        );
    }
    scenario.duration_secs = Some(scenario.duration_secs());
    let rtf = std::mem::take(&mut scenario.runtime.real_time_factor);
    let setup = Setup::new(scenario)?;
    check_runtime_support(&setup).map_err(anyhow::Error::msg)?;
    Ok((setup, rtf))
}

/// Each served leg's points as `leg_<i>.csv` in `dir`, the file its `[[legs]]` entry in
/// `scenario.json` names.
fn write_leg_points(dir: &Path, setup: &Setup) -> Result<()> {
    for (i, leg) in setup.scenario.legs.iter().enumerate() {
        if let wavechain_config::TargetSpec::Points { points, file, .. } = &leg.target {
            if file.as_os_str() != crate::serve::leg_file_name(i + 1).as_str() {
                continue;
            }
            let text: String = std::iter::once("x,y,z\n".to_string())
                .chain(points.iter().map(|p| format!("{:?},{:?},{:?}\n", p[0], p[1], p[2])))
                .collect();
            std::fs::write(dir.join(file), text).with_context(|| format!("writing {}", dir.join(file).display()))?;
        }
    }
    Ok(())
}

/// With faults in the scenario, or robots lost without one (a robot or a whole host
/// killed from outside under `hold`): the fault report of a run (`faults.json`), and its
/// figures against the fault-free reference (simulated in-process) in the summary. One
/// rule for a run on one host and across hosts.
pub fn fault_report(
    setup: &Setup,
    metrics: &[wavechain_agent::metrics::AgentMetrics],
    info: &FaultInfo,
    summary: &mut Summary,
) -> Option<FaultReport> {
    fault_report_of(setup, metrics, info, None, summary)
}

/// [`fault_report`], and with the run's `recording`, whether the faults changed the
/// trajectory at all (`trajectory_changed` in both files: false when every recorded
/// frame equals the fault-free run's bit for bit). Detections are listed by their last
/// published step, then robot: the order the supervisor happened to see two losses of
/// one step in is no fact of the run.
pub fn fault_report_of(
    setup: &Setup,
    metrics: &[wavechain_agent::metrics::AgentMetrics],
    info: &FaultInfo,
    recording: Option<&Recording>,
    summary: &mut Summary,
) -> Option<FaultReport> {
    if setup.scenario.fault.is_empty() && info.lost.is_empty() {
        return None;
    }
    let nominal = simulate(setup, &mut |_| {});
    let changed = recording.map(|r| !same_bits(r, &nominal.recording));
    let mut faults = crate::faults::blast(&setup.scenario, metrics, &nominal.metrics, &info.lost);
    faults.trajectory_changed = changed;
    summary.faults = Some(faults);
    let mut detections = info.detections.clone();
    detections.sort_by_key(|d| (d.last_published_step, d.agent));
    Some(FaultReport {
        on_neighbor_loss: format!("{:?}", setup.scenario.on_neighbor_loss).to_lowercase(),
        trajectory_changed: changed,
        faults: crate::faults::entries(&setup.scenario, &info.chaos),
        counters: info.counters.clone(),
        detections,
        per_robot: info.per_robot.clone(),
        signals: crate::faults::signals_sent(&info.chaos),
    })
}

/// Whether two recordings hold the same frames, bit for bit.
fn same_bits(a: &Recording, b: &Recording) -> bool {
    let bits = |r: &Recording| -> Vec<u64> { r.positions.iter().flatten().map(|x| x.to_bits()).collect() };
    a.steps == b.steps && bits(a) == bits(b)
}

/// What a simulated run knows about its faults, as [`Swarm::fault_info`] reads it off a
/// swarm: no processes, so a detection's `pid`, `detected_at_secs` and
/// `latency_secs` are 0 (the wall-clock facts of a real run); its `how` is what the
/// supervisor sees of a robot that crashed (SIGKILL by its own hand).
fn fault_info_of_simulation(outcome: &Outcome) -> FaultInfo {
    let mut lost = outcome.lost.clone();
    lost.sort_unstable();
    let detections = outcome
        .losses
        .iter()
        .map(|l| crate::faults::Detection {
            agent: l.agent,
            pid: 0,
            how: crate::faults::crash_how(l.bridged),
            last_published_step: Some(l.last_published_step),
            detected_at_secs: 0.0,
            latency_secs: 0.0,
        })
        .collect();
    let per_robot = outcome
        .counters
        .iter()
        .enumerate()
        .map(|(agent, c)| crate::faults::RobotCounters {
            agent,
            dropped: c.dropped,
            rejected: c.rejected,
            stale: c.stale,
        })
        .filter(|c| c.dropped + c.rejected + c.stale > 0)
        .collect();
    FaultInfo { lost, chaos: Vec::new(), detections, counters: crate::faults::Counters::default(), per_robot }
        .totalled()
}
