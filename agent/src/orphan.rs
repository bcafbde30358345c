//! A robot whose orchestrator died (SIGKILL, a crash) ends the run and cleans up after
//! it, so that nothing of the run outlives the chain and no later launch is needed:
//!
//! 1. [`arm`], first thing in a robot: the parent-death signal is SIGCONT, not SIGKILL. A
//!    robot is not killed mid-step (it must leave through the cleanup below), and one that
//!    a `freeze` fault left stopped is resumed (no one else would ever send it SIGCONT).
//! 2. [`watched`]: while the robot runs, a small thread blocks on a pidfd of the
//!    orchestrator (no polling, no CPU until it ends). When the orchestrator is gone it
//!    raises the board's stop word on its behalf, so every robot of the chain stops within
//!    one wait slice (their waits are bounded), whatever it was doing. Robots also check
//!    [`orphaned`] at each wait slice, which covers kernels without pidfds.
//! 3. [`leave_if_orphaned`], once the robot has dropped its ports: the robot that finds
//!    every other robot out on the board (a final status, or its process gone), and then
//!    no live node left in the run's domain (the last one out), cleans up the dead nodes
//!    (the orchestrator's, crashed robots'), removes the domain's last files through the
//!    transport and removes the run board. Each robot checks after its own ports are gone,
//!    so at least one of two robots leaving together sees the other gone; the transport
//!    retries briefly (bounded) while a departing node's files are still being removed.

use std::os::fd::OwnedFd;
use std::path::Path;
use std::sync::atomic::{fence, Ordering};
use std::time::Duration;

use rustix::event::{eventfd, poll, EventfdFlags, PollFd, PollFlags};
use rustix::process::{getppid, pidfd_open, set_parent_process_death_signal, Pid, PidfdFlags, Signal};

use crate::board::{status, Board};
use crate::transport::{remove_domain_if_last, Domain};

/// How long the last robot out keeps trying to remove the domain's files.
const LEAVE_WITHIN: Duration = Duration::from_secs(3);

/// Set the parent-death signal to SIGCONT (see the module docs). Best effort: the parent
/// check at each wait slice remains.
pub fn arm() {
    let _ = set_parent_process_death_signal(Some(Signal::CONT));
}

/// Whether the process that started this robot (`parent`, from the board) is gone: the
/// robot was re-parented.
pub fn orphaned(parent: u64) -> bool {
    getppid().map_or(0, |p| u64::from(p.as_raw_nonzero().get().unsigned_abs())) != parent
}

/// Run `f` (the robot's run) while a thread watches the orchestrator `parent` and raises
/// the board's stop word when it ends. Without pidfd support `f` runs unwatched.
pub fn watched<T>(board: &Board, parent: u64, f: impl FnOnce() -> T) -> T {
    let pidfd =
        i32::try_from(parent).ok().and_then(Pid::from_raw).and_then(|pid| pidfd_open(pid, PidfdFlags::empty()).ok());
    let (Some(pidfd), Ok(quit)) = (pidfd, eventfd(0, EventfdFlags::CLOEXEC)) else {
        return f();
    };
    // The pid could have been reused if the orchestrator died before the pidfd was opened;
    // it is still our parent now, so the pidfd is the orchestrator's.
    if orphaned(parent) {
        board.request_stop();
        return f();
    }
    std::thread::scope(|s| {
        let watcher = std::thread::Builder::new()
            .name("orphan-watch".into())
            .stack_size(64 * 1024)
            .spawn_scoped(s, || watch(board, &pidfd, &quit));
        let out = f();
        if watcher.is_ok() {
            // Wake the watcher: the scope joins it before returning.
            let _ = rustix::io::write(&quit, &1u64.to_ne_bytes());
        }
        out
    })
}

/// Block until the orchestrator ends (then raise the stop word) or the robot's run ends.
/// The wait is unbounded on purpose: the robot's own exit always ends it.
fn watch(board: &Board, pidfd: &OwnedFd, quit: &OwnedFd) {
    let mut fds = [PollFd::new(pidfd, PollFlags::IN), PollFd::new(quit, PollFlags::IN)];
    loop {
        match poll(&mut fds, None) {
            Ok(_) => break,
            Err(rustix::io::Errno::INTR) => continue,
            // No watch then; the parent check at each wait slice remains.
            Err(_) => return,
        }
    }
    if !fds[0].revents().is_empty() {
        board.request_stop();
    }
}

/// After the robot's ports are dropped: if the orchestrator is gone and this robot is the
/// last one out, remove what is left of the run (the domain's files, the board file).
pub fn leave_if_orphaned(board: &Board, me: usize, parent: u64, domain_tag: &str, board_path: &Path) {
    if !orphaned(parent) {
        return;
    }
    // The transport's check (is any node of the domain alive?) goes through iceoryx2's
    // node listing, which parses every node's details file before it answers: O(N) a
    // robot and O(N^2) for a chain leaving together (62 s for 600 robots). The board says
    // much more cheaply that another robot is still in; only a robot that finds none asks
    // the transport.
    if another_robot_is_in(board, me) {
        return;
    }
    let Ok(domain) = Domain::new(domain_tag) else { return };
    match remove_domain_if_last(&domain, LEAVE_WITHIN) {
        Ok(true) => {
            let _ = std::fs::remove_file(board_path);
        }
        Ok(false) => {}
        Err(e) => eprintln!("orphaned robot: cleaning up domain {domain_tag}: {e}"),
    }
}

/// Whether another robot of the board may still hold a node of the domain: its slot's
/// status is not final yet (a robot stores DONE, STOPPED or FAILED only after its ports
/// and node are gone) and its process is alive (not gone, not a zombie). A robot that has
/// not written its pid yet never opened a port, and checks for itself when it leaves.
fn another_robot_is_in(board: &Board, me: usize) -> bool {
    // Pairs with the same fence of every other leaving robot, each after its own final
    // status: of two robots leaving together at least one sees the other's status, so
    // the last one out always asks the transport.
    fence(Ordering::SeqCst);
    (0..board.n_agents()).filter(|&j| j != me).any(|j| {
        let slot = board.slot(j);
        let final_status =
            matches!(slot.status.load(Ordering::Acquire), status::DONE | status::STOPPED | status::FAILED);
        let pid = slot.pid.load(Ordering::Acquire);
        // A pid reused by another process reads as alive: the domain is then left to the
        // next launch's stale-domain cleanup.
        !final_status && pid != 0 && crate::procstat::alive(pid)
    })
}
