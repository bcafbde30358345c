//! A robot whose orchestrator died (SIGKILL, a crash) ends the run and cleans up after
//! it, so that nothing of the run outlives the chain and no later launch is needed:
//!
//! 1. [`arm`], first thing in a robot: the parent-death signal is SIGCONT, not SIGKILL. A
//!    robot is not killed mid-step (it must leave through the cleanup below), and one that
//!    a `freeze` fault left stopped is resumed (no one else would ever send it SIGCONT).
//! 2. [`watched`]: while the robot runs, the SIGCONT handler [`arm`] installed raises the
//!    board's stop word when the signal is the parent-death signal (`getppid` is no
//!    longer the orchestrator's pid; a `freeze` fault's SIGCONT leaves it alone). Every
//!    robot of the chain gets its own parent-death signal, and the handler is installed
//!    without `SA_RESTART`, so a robot asleep in a wait wakes with EINTR and finds the
//!    stop word at once instead of at the end of its wait slice. A handler, not a thread
//!    blocked on a pidfd of the orchestrator: a robot stays one thread, since starting and
//!    ending a thread costs a large share of a robot's start-up CPU
//!    (`docs/performance.md`, "Start-up"). Robots also check [`orphaned`] when a wait
//!    slice runs out, a backstop only: a chain that steps freely never runs a slice out,
//!    and with nothing raising the stop word it runs on to the end of its run
//!    (`sigkill_of_the_orchestrator_leaves_no_process_no_shared_memory_and_no_board`
//!    fails so, with 200 robots still alive after 180 s, when the handler is not
//!    installed).
//! 3. [`leave_if_orphaned`], once the robot has dropped its ports: the robot that finds
//!    every other robot out on the board (a final status, or its process gone), and then
//!    no live node left in the run's domain (the last one out), cleans up the dead nodes
//!    (the orchestrator's, crashed robots'), removes the domain's last files through the
//!    transport and removes the run board. Each robot checks after its own ports are gone,
//!    so at least one of two robots leaving together sees the other gone; the transport
//!    retries briefly (bounded) while a departing node's files are still being removed.

use std::path::Path;
use std::sync::atomic::{fence, AtomicPtr, AtomicU64, Ordering};
use std::time::Duration;

use rustix::process::{getppid, set_parent_process_death_signal, Signal};

use crate::board::{status, Board};
use crate::transport::{remove_domain_if_last, Domain};

/// How long the last robot out keeps trying to remove the domain's files.
const LEAVE_WITHIN: Duration = Duration::from_secs(3);

/// The stop word [`on_cont`] raises: the watched board's, null outside [`watched`].
static STOP_WORD: AtomicPtr<AtomicU64> = AtomicPtr::new(std::ptr::null_mut());
/// The orchestrator's pid [`on_cont`] compares the parent with (0: not watched yet).
static PARENT: AtomicU64 = AtomicU64::new(0);

/// Install the SIGCONT handler ([`on_cont`]) and make SIGCONT the parent-death signal
/// (see the module docs). Best effort: the parent check of a wait slice that runs out
/// remains.
pub fn arm() {
    // SAFETY: `sigaction` with a zeroed struct, an empty mask and a handler that is
    // async-signal-safe (`on_cont`: atomics and one system call). No SA_RESTART: a wait
    // the signal interrupts returns EINTR (the transport's `Interrupted`), which the
    // robot's waits read as "look at the stop word and the parent now".
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_cont as extern "C" fn(libc::c_int) as libc::sighandler_t;
        action.sa_flags = 0;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(libc::SIGCONT, &action, std::ptr::null_mut());
    }
    let _ = set_parent_process_death_signal(Some(Signal::CONT));
}

/// SIGCONT: the parent-death signal (the orchestrator is gone: raise the stop word) or
/// the end of a `freeze` fault (the parent is still the orchestrator: nothing to do).
/// Async-signal-safe: two atomic loads, `getppid` (a system call that cannot fail, so
/// `errno` is untouched) and an atomic store.
extern "C" fn on_cont(_signal: libc::c_int) {
    let parent = PARENT.load(Ordering::Acquire);
    if parent == 0 || !orphaned(parent) {
        return;
    }
    // SAFETY: non-null only while `watched` holds the board the word lives in.
    if let Some(stop) = unsafe { STOP_WORD.load(Ordering::Acquire).as_ref() } {
        crate::board::raise_stop(stop);
    }
}

/// Whether the process that started this robot (`parent`, from the board) is gone: the
/// robot was re-parented.
pub fn orphaned(parent: u64) -> bool {
    getppid().map_or(0, |p| u64::from(p.as_raw_nonzero().get().unsigned_abs())) != parent
}

/// Run `f` (the robot's run) with the board's stop word in the SIGCONT handler's reach:
/// if the orchestrator `parent` ends meanwhile, the handler raises it (see the module
/// docs).
pub fn watched<T>(board: &Board, parent: u64, f: impl FnOnce() -> T) -> T {
    /// Takes the word out of the handler's reach when `watched` returns or unwinds,
    /// before the board can be unmapped.
    struct Unwatch;
    impl Drop for Unwatch {
        fn drop(&mut self) {
            STOP_WORD.store(std::ptr::null_mut(), Ordering::Release);
        }
    }
    PARENT.store(parent, Ordering::Release);
    STOP_WORD.store(std::ptr::from_ref(board.stop_word()).cast_mut(), Ordering::Release);
    let _unwatch = Unwatch;
    // The orchestrator may have died before the handler knew whom to watch (its signal
    // then came and went with nothing to do).
    if orphaned(parent) {
        board.request_stop();
    }
    f()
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The handler raises the stop word only when the parent is no longer the watched
    /// one (a `freeze` fault's SIGCONT leaves it alone), and [`arm`] installs it: a
    /// SIGCONT raised in this thread runs it.
    #[test]
    fn the_sigcont_handler_raises_the_stop_word_only_once_the_parent_is_gone() {
        let word = AtomicU64::new(0);
        let ppid = getppid().map_or(0, |p| u64::from(p.as_raw_nonzero().get().unsigned_abs()));
        STOP_WORD.store(std::ptr::from_ref(&word).cast_mut(), Ordering::Release);
        PARENT.store(ppid, Ordering::Release);
        on_cont(libc::SIGCONT);
        assert_eq!(word.load(Ordering::Acquire), 0, "the parent is still there: a freeze's end");
        // A pid that is not our parent's: this "orchestrator" is gone.
        PARENT.store(ppid + 1, Ordering::Release);
        on_cont(libc::SIGCONT);
        assert_eq!(word.load(Ordering::Acquire), 1, "the parent is gone: stop");
        word.store(0, Ordering::Release);
        arm();
        // SAFETY: raise delivers SIGCONT to this thread, whose handler is `on_cont`.
        assert_eq!(unsafe { libc::raise(libc::SIGCONT) }, 0);
        assert_eq!(word.load(Ordering::Acquire), 1, "arm installed the handler");
        STOP_WORD.store(std::ptr::null_mut(), Ordering::Release);
        PARENT.store(0, Ordering::Release);
    }
}
