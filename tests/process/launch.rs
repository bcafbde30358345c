//! Killed launches: whatever moment an orchestrator dies, nothing of its run remains,
//! and nothing a killed run left can stop the next launch.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use rustix::process::{kill_process, kill_process_group, Pid, Signal};
use support::*;

/// The two tests plant and look for files of dead runs, which each other's launches
/// would sweep: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// `wavechain run` of a 60-robot circle that lasts long enough for any moment of it.
fn start_run(dir: &Path, agents: usize, own_group: bool) -> Child {
    let mut cmd = Command::new(wavechain_exe());
    cmd.args(["run", "--preset", "circle", "--agents", &agents.to_string(), "--duration-secs", "600", "--out", s(dir)])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if own_group {
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    }
    cmd.spawn().unwrap_or_else(|e| panic!("starting wavechain: {e}"))
}

/// The run's domain tags start with this (`runtime::TAG_BASE` and the creator's pid).
fn tag_of(orchestrator: u32) -> String {
    format!("{}{orchestrator}-", wavechain::runtime::TAG_BASE)
}

/// Robot processes of the run whose tag starts with `tag` (spawned or forked, the robot
/// template included: every one carries `--domain <tag>` on its command line).
fn robots_of(tag: &str) -> Vec<u32> {
    processes_with(tag).into_iter().filter(|&pid| alive(pid)).collect()
}

/// Everything of the run still on the machine: its robots, its files (iceoryx2's, the
/// wake segment, a named board).
fn leftovers(tag: &str) -> (Vec<u32>, Vec<String>) {
    (robots_of(tag), shm_files_with(tag))
}

/// Waits (bounded) until nothing of the run is left; returns how long that took.
fn gone_within(tag: &str, bound: Duration) -> Result<Duration, String> {
    let t0 = Instant::now();
    loop {
        let (procs, files) = leftovers(tag);
        if procs.is_empty() && files.is_empty() {
            return Ok(t0.elapsed());
        }
        if t0.elapsed() >= bound {
            for &p in &procs {
                // Do not leave them running for the next test.
                if let Some(pid) = Pid::from_raw(p as i32) {
                    let _ = kill_process(pid, Signal::KILL);
                }
            }
            return Err(format!(
                "{} robot processes {procs:?} and {} files ({:?} ...) of {tag} left",
                procs.len(),
                files.len(),
                files.iter().take(4).collect::<Vec<_>>()
            ));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The moments of a launch and run at which the orchestrator is killed.
#[derive(Debug, Clone, Copy)]
enum Moment {
    /// As soon as it is started (loading, parsing, planning).
    AtOnce,
    /// The first robot process exists (the template is forking).
    FirstRobot,
    /// Every robot process exists (re-parenting, opening the board).
    AllRobots,
    /// Its services exist in shared memory (the robots wait for them or are getting ready).
    Services,
    /// The chain is stepping (every robot has completed a few steps).
    Stepping,
}

/// Whether the run of `orchestrator` has reached `moment`.
fn reached(moment: Moment, orchestrator: u32, tag: &str, agents: usize) -> bool {
    match moment {
        Moment::AtOnce => true,
        Moment::FirstRobot => !robots_of(tag).is_empty(),
        Moment::AllRobots => robots_of(tag).len() >= agents,
        Moment::Services => !shm_files_with(tag).is_empty(),
        Moment::Stepping => anonymous_board(orchestrator)
            .and_then(|p| wavechain_agent::board::Board::open(&p).ok())
            .and_then(|b| (0..b.n_agents()).map(|j| b.slot(j).progress.load(Ordering::Acquire)).min())
            .is_some_and(|done| done >= 5),
    }
}

/// SIGKILL of the orchestrator at `moment`: every robot is gone, and every file of the
/// run, without any later launch. Returns how many robot processes and files the run had
/// when it was killed, and how long its remains took to go.
fn kill_at(moment: Moment) -> (usize, usize, Duration) {
    const AGENTS: usize = 60;
    let dir = scratch("killed-launch").join("out");
    let mut child = start_run(&dir, AGENTS, false);
    let tag = tag_of(child.id());
    let until = Instant::now() + Duration::from_secs(120);
    while !reached(moment, child.id(), &tag, AGENTS) {
        if Instant::now() >= until || child.try_wait().ok().flatten().is_some() {
            let _ = child.kill();
            let _ = child.wait();
            let _ = gone_within(&tag, Duration::from_secs(30));
            panic!("{moment:?}: the run never got there");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let _ = child.kill(); // SIGKILL
    let (procs, files) = leftovers(&tag);
    let _ = child.wait();
    // A bound, not a speed requirement: on a quiet machine this takes well under a
    // second; the robots notice at once (their parent-death signal) and the last one out
    // removes the run's files.
    let took =
        gone_within(&tag, Duration::from_secs(60)).unwrap_or_else(|e| panic!("after SIGKILL at {moment:?}: {e}"));
    (procs.len(), files.len(), took)
}

/// An orchestrator killed at any moment of its launch or run leaves nothing: not while
/// it spawns the robot template, nor while the template forks, nor while the robots are
/// re-parented, wait for their services or get ready, nor while the chain steps.
#[test]
fn sigkill_of_the_orchestrator_at_any_moment_of_a_launch_leaves_nothing() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    watchdog(600, "sigkill during launch", || {
        for moment in [Moment::AtOnce, Moment::FirstRobot, Moment::AllRobots, Moment::Services, Moment::Stepping] {
            let (procs, files, took) = kill_at(moment);
            eprintln!(
                "SIGKILL at {moment:?} ({procs} robot processes, {files} files): nothing left after {:.3} s",
                took.as_secs_f64()
            );
        }
    });
}

/// Makes every `.dynamic` file in `files` what an iceoryx2 creator killed mid-creation
/// leaves: write-only and empty. Returns them.
fn half_create(files: &[String]) -> Vec<PathBuf> {
    let dynamic: Vec<PathBuf> = files.iter().filter(|f| f.ends_with(".dynamic")).map(PathBuf::from).collect();
    for d in &dynamic {
        let f = std::fs::OpenOptions::new().write(true).truncate(true).open(d);
        f.unwrap_or_else(|e| panic!("{}: {e}", d.display()));
        std::fs::set_permissions(d, std::os::unix::fs::PermissionsExt::from_mode(0o200))
            .unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    }
    dynamic
}

/// What a run killed with all its robots leaves (services and nodes of dead processes,
/// dynamic configs write-only and empty as if killed mid-creation), and a named board of
/// a dead run: the next launch completes within its start-up deadline and removes all of
/// it. (Before the sweep removed such domains by name, the next launch waited for ever on
/// the half-created service.)
#[test]
fn a_launch_removes_what_runs_killed_mid_creation_left() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    watchdog(300, "launch after killed runs", || {
        let dir = scratch("planted");
        // A run killed together with its robots (its process group): no one left to clean up.
        let mut victim = start_run(&dir.join("victim"), 30, true);
        let tag = tag_of(victim.id());
        let until = Instant::now() + Duration::from_secs(120);
        while !reached(Moment::Stepping, victim.id(), &tag, 30) {
            assert!(Instant::now() < until, "the victim run never got going");
            std::thread::sleep(Duration::from_millis(10));
        }
        let group = Pid::from_raw(victim.id() as i32).unwrap_or_else(|| panic!("pid 0"));
        kill_process_group(group, Signal::KILL).unwrap_or_else(|e| panic!("killing the victim's group: {e}"));
        let _ = victim.wait();
        let until = Instant::now() + Duration::from_secs(30);
        while !robots_of(&tag).is_empty() {
            assert!(Instant::now() < until, "the victim's robots outlived SIGKILL");
            std::thread::sleep(Duration::from_millis(10));
        }
        let files = shm_files_with(&tag);
        let dynamic = half_create(&files);
        assert!(!dynamic.is_empty(), "the killed run left no service to half-create: {files:?}");
        // A board of a run whose orchestrator is gone (a reaped child's pid is free).
        let mut gone = Command::new("true").spawn().unwrap_or_else(|e| panic!("{e}"));
        let dead = gone.id();
        let _ = gone.wait();
        let board = wavechain::runtime::board_path(
            Path::new(wavechain::runtime::BOARD_DIR),
            &format!("{}{dead}-0-planted", wavechain::runtime::TAG_BASE),
        );
        std::fs::write(&board, vec![0u8; 8 << 20]).unwrap_or_else(|e| panic!("{}: {e}", board.display()));
        // Still planted (nothing swept it meanwhile): the launch below is what removes it.
        assert_eq!(shm_files_with(&tag).len(), files.len(), "the planted files changed before the launch");
        assert!(dynamic.iter().all(|d| std::fs::metadata(d).is_ok_and(|m| m.len() == 0)));

        let out = wavechain(&[
            "run",
            "--preset",
            "circle",
            "--agents",
            "12",
            "--runtime.startup-deadline-secs",
            "60",
            "--out",
            s(&dir.join("next")),
        ]);
        ok(&out);
        let left = shm_files_with(&tag);
        assert!(left.is_empty(), "the launch left the killed run's files: {:?}", &left[..left.len().min(5)]);
        assert!(!board.exists(), "the launch left the dead run's board {}", board.display());
        assert!(!dynamic.iter().any(|d| d.exists()));
    });
}
