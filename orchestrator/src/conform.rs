//! `wavechain conform`: does a robot binary (of another build, another crate, another
//! language) keep the robot protocol (`docs/robot-protocol.md`)?
//!
//! It runs short chains with the given robots placed at the ends, in the middle, next
//! to a crashing robot and at every index, the rest being this binary's own robots, and
//! checks each run: start-up (every robot reports ready), lockstep (every step done,
//! and the trajectory, final state and metrics bit-identical with the in-process
//! simulator of this binary's law: the reference law's unless the scenario names
//! another), validation (a corrupt sample is rejected and counted by the robot next to
//! it), stop (a chain stopped mid-run exits at once, every robot `STOPPED`), faults (a
//! crash is detected at its step and its neighbours hold), no leftovers (every robot
//! process gone, no iceoryx2 file of the run, no board). It prints one row per check.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use wavechain_agent::board::status;
use wavechain_config::{AgentSel, At, CorruptValue, Fault, FaultKind, NeighborLoss, Scenario};

use crate::runtime::{LaunchOptions, RobotBin, Swarm};
use crate::setup::Setup;
use crate::sim::simulate_with_faults;

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub case: String,
    pub check: &'static str,
    /// `None`: passed; else what went wrong.
    pub failure: Option<String>,
}

impl Check {
    fn new(case: &str, check: &'static str, failure: Option<String>) -> Check {
        Check { case: case.into(), check, failure }
    }
}

/// How the robots under test are started: a directory holding `wavechain-agent` and
/// `wavechain-leader`, or one executable serving as both (through `__robot`).
fn mixed(robots: &Path, at: Vec<usize>) -> RobotBin {
    RobotBin::Mixed { dir: robots.to_path_buf(), at }
}

/// Run every case with `robots` on chains of `base`'s scenario (its N, target, law; its
/// faults are replaced by each case's). Returns every check, passed or not.
pub fn conform(base: &Scenario, robots: &Path, work: &Path) -> Vec<Check> {
    let mut out = Vec::new();
    let protocol = crate::runtime::robots_speak(robots);
    out.push(Check::new("-", "protocol", protocol.clone().err()));
    if protocol.is_err() {
        return out;
    }
    let n = base.agents;
    let m = n / 2;
    let cases: Vec<(&str, Vec<usize>, Vec<Fault>)> = vec![
        ("ends", vec![0, n - 1], vec![]),
        ("middle", vec![m - 1, m, m + 1], vec![]),
        ("all", (0..n).collect(), vec![]),
        (
            "next to a fault",
            vec![m - 1, m + 1, m + 2],
            vec![
                Fault { agent: AgentSel::One(m), kind: FaultKind::Crash { at: At::Step(base_steps(base) / 3) } },
                Fault {
                    agent: AgentSel::One(m + 3),
                    kind: FaultKind::Corrupt { at: At::Step(base_steps(base) / 4), value: CorruptValue::Nan },
                },
            ],
        ),
    ];
    for (name, at, faults) in cases {
        let mut s = base.clone();
        s.fault = faults;
        if !s.fault.is_empty() {
            s.on_neighbor_loss = NeighborLoss::Hold;
        }
        out.extend(run_case(name, &s, mixed(robots, at.clone()), &at, &work.join(name.replace(' ', "-"))));
    }
    let at: Vec<usize> = (0..n).collect();
    out.extend(stop_case(base, mixed(robots, at), &work.join("stop")));
    out
}

fn base_steps(s: &Scenario) -> u64 {
    s.steps()
}

fn options(bin: RobotBin, dir: &Path) -> LaunchOptions {
    LaunchOptions { robot_bin: bin, board_dir: Some(dir.to_path_buf()), handle_interrupts: false }
}

/// No robot process, iceoryx2 file or board of the swarm is left.
fn leftovers(swarm: &Swarm, pids: &[u32], board_dir: &Path) -> Option<String> {
    let alive: Vec<u32> = pids.iter().copied().filter(|&p| crate::runtime::pid_alive(p)).collect();
    let files = swarm.domain().leftover_files();
    let boards = crate::runtime::board_files(board_dir, "");
    if alive.is_empty() && files.is_empty() && boards.is_empty() {
        None
    } else {
        Some(format!("robots alive {alive:?}, files {files:?}, boards {boards:?}"))
    }
}

fn run_case(name: &str, s: &Scenario, bin: RobotBin, at: &[usize], dir: &Path) -> Vec<Check> {
    let mut out = Vec::new();
    let setup = match Setup::new(s.clone()) {
        Ok(x) => x,
        Err(e) => return vec![Check::new(name, "start-up", Some(format!("scenario: {e}")))],
    };
    let mut swarm = match Swarm::launch(&setup, &options(bin, dir)) {
        Ok(x) => x,
        Err(e) => {
            out.push(Check::new(name, "start-up", Some(e.to_string())));
            let _ = std::fs::remove_dir_all(dir);
            return out;
        }
    };
    out.push(Check::new(name, "start-up", None));
    let pids = swarm.pids();
    let result = swarm.run_scenario(&setup, &mut |_| {});
    let (recording, _) = swarm.recording(&setup);
    let (states, metrics, lost) = (swarm.states(), swarm.metrics(), swarm.lost_robots());
    let rejected: Vec<u64> =
        (0..setup.n_agents).map(|j| swarm.board().slot(j).rejected.load(Ordering::Relaxed)).collect();
    let ended: Vec<u64> = (0..setup.n_agents).map(|j| swarm.board().slot(j).status.load(Ordering::Acquire)).collect();
    swarm.shutdown();
    let records = crate::faults::records(s);
    let reference = simulate_with_faults(&setup, &records, &mut |_| {});
    let same = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()))
    };
    let lockstep = match &result {
        Err(e) => Some(format!("the run ended early: {e}")),
        Ok(()) if !same(&recording.positions, &reference.recording.positions) => {
            Some(format!("the trajectory differs from the simulator's (law `{}`)", setup.law.to_text()))
        }
        Ok(()) => {
            let pos = |k: &[wavechain_agent::integrate::Kinematics]| k.iter().map(|x| x.position).collect::<Vec<_>>();
            let vel = |k: &[wavechain_agent::integrate::Kinematics]| k.iter().map(|x| x.velocity).collect::<Vec<_>>();
            let live = |v: Vec<[f64; 3]>| v.into_iter().enumerate().filter(|(j, _)| !lost.contains(j)).map(|x| x.1);
            let a: Vec<[f64; 3]> = live(pos(&states)).chain(live(vel(&states))).collect();
            let b: Vec<[f64; 3]> = live(pos(&reference.final_state)).chain(live(vel(&reference.final_state))).collect();
            if !same(&a, &b) {
                Some("the final state differs from the simulator's".into())
            } else if metrics
                .iter()
                .zip(&reference.metrics)
                .enumerate()
                .any(|(j, (x, y))| !lost.contains(&j) && x.accel_max.to_bits() != y.accel_max.to_bits())
            {
                Some("the robots' effort accounting differs from the simulator's".into())
            } else {
                None
            }
        }
    };
    out.push(Check::new(name, "lockstep, bit-identical", lockstep));
    let done = ended
        .iter()
        .enumerate()
        .filter(|(j, st)| !lost.contains(j) && **st != status::DONE)
        .map(|(j, st)| format!("robot {j} ended with status {st}"))
        .collect::<Vec<_>>();
    out.push(Check::new(name, "every robot done", (!done.is_empty()).then(|| done.join("; "))));
    if !s.fault.is_empty() {
        let crashed = s.fault.iter().find_map(|f| match (f.agent, f.kind) {
            (AgentSel::One(j), FaultKind::Crash { .. }) => Some(j),
            _ => None,
        });
        let corrupt_next = s.fault.iter().find_map(|f| match (f.agent, f.kind) {
            (AgentSel::One(j), FaultKind::Corrupt { .. }) => Some(j - 1),
            _ => None,
        });
        out.push(Check::new(
            name,
            "fault: crash detected, neighbours hold",
            (crashed.is_some_and(|c| lost != vec![c])).then(|| format!("lost robots {lost:?}, expected {crashed:?}")),
        ));
        out.push(Check::new(
            name,
            "validation: corrupt sample rejected",
            corrupt_next.and_then(|j| {
                (rejected.get(j).copied().unwrap_or(0) == 0)
                    .then(|| format!("robot {j} (under test: {}) counted no rejected sample", at.contains(&j)))
            }),
        ));
    }
    out.push(Check::new(name, "no leftovers", leftovers(&swarm, &pids, dir)));
    let _ = std::fs::remove_dir_all(dir);
    out
}

/// A chain stopped at a third of its steps: every robot exits promptly and `STOPPED`.
fn stop_case(base: &Scenario, bin: RobotBin, dir: &Path) -> Vec<Check> {
    let name = "stop";
    let setup = match Setup::new(Scenario { fault: vec![], ..base.clone() }) {
        Ok(x) => x,
        Err(e) => return vec![Check::new(name, "start-up", Some(format!("scenario: {e}")))],
    };
    let mut swarm = match Swarm::launch(&setup, &options(bin, dir)) {
        Ok(x) => x,
        Err(e) => {
            let _ = std::fs::remove_dir_all(dir);
            return vec![Check::new(name, "start-up", Some(e.to_string()))];
        }
    };
    let pids = swarm.pids();
    let mut out = vec![Check::new(name, "start-up", None)];
    let paused = swarm.step_to(setup.steps / 3);
    out.push(Check::new(name, "paused at a budget", paused.err().map(|e| e.to_string())));
    swarm.shutdown();
    let ended: Vec<String> = (0..setup.n_agents)
        .filter_map(|j| {
            let st = swarm.board().slot(j).status.load(Ordering::Acquire);
            (st != status::STOPPED).then(|| format!("robot {j} ended with status {st}"))
        })
        .collect();
    out.push(Check::new(name, "stop word obeyed", (!ended.is_empty()).then(|| ended.join("; "))));
    out.push(Check::new(name, "no leftovers", leftovers(&swarm, &pids, dir)));
    let _ = std::fs::remove_dir_all(dir);
    out
}

/// The table, one row per check; returns whether all passed.
pub fn print_table(checks: &[Check]) -> bool {
    let w = checks.iter().map(|c| c.case.len()).max().unwrap_or(4).max(4);
    let wc = checks.iter().map(|c| c.check.len()).max().unwrap_or(5).max(5);
    outln!("{:<w$}  {:<wc$}  result", "case", "check");
    for c in checks {
        match &c.failure {
            None => outln!("{:<w$}  {:<wc$}  pass", c.case, c.check),
            Some(f) => outln!("{:<w$}  {:<wc$}  FAIL: {f}", c.case, c.check),
        }
    }
    let failed = checks.iter().filter(|c| c.failure.is_some()).count();
    outln!("{} checks, {} passed, {failed} failed", checks.len(), checks.len() - failed);
    failed == 0
}

/// Where the robots under test are by default: the lean binaries next to this one if
/// there, else this binary itself.
pub fn default_robots() -> PathBuf {
    let me = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("wavechain"));
    match me.parent() {
        Some(d) if d.join("wavechain-agent").is_file() && d.join("wavechain-leader").is_file() => d.to_path_buf(),
        _ => me,
    }
}
