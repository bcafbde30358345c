//! The robot processes as the orchestrator's children: spawn one, reap them by pid,
//! signal one, wait for exits, and how an exit status reads.

use std::os::unix::process::CommandExt as _;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rustix::process::{kill_process, waitpid, Pid, Signal, WaitOptions, WaitStatus};
use wavechain_agent::process::RobotArgs;

use super::{RobotBin, RuntimeError, Swarm};

/// One robot process.
pub(super) struct Child {
    pub(super) pid: u32,
    /// Set once reaped.
    pub(super) exit: Option<Exit>,
}

/// How a reaped child ended.
#[derive(Debug, Clone, Copy)]
pub(super) enum Exit {
    Status(WaitStatus),
    /// Somebody else reaped it (waitpid said ECHILD).
    ReapedElsewhere,
}

impl Exit {
    /// A clean exit (code 0).
    pub(super) fn is_clean(self) -> bool {
        matches!(self, Exit::Status(st) if st.exit_status() == Some(0))
    }
}

impl Swarm {
    pub(super) fn spawn_robot(&self, j: usize, bin: &RobotBin) -> Result<u32, RuntimeError> {
        let leader = j == 0 || j + 1 == self.n;
        let name = if leader { "wavechain-leader" } else { "wavechain-agent" };
        let args = RobotArgs {
            board: self.board_path.clone(),
            index: j,
            domain: self.domain.tag().to_string(),
            law: self.law.clone(),
        };
        let (exe, hidden) = match bin {
            RobotBin::SelfExe => (std::env::current_exe().unwrap_or_else(|_| PathBuf::from("wavechain")), true),
            RobotBin::Exe(p) => (p.clone(), true),
            RobotBin::Dedicated(dir) => (dir.join(name), false),
            // A directory of lean binaries, or one executable that serves as both.
            RobotBin::Mixed { dir, at } if at.contains(&j) && dir.is_dir() => (dir.join(name), false),
            RobotBin::Mixed { dir, at } if at.contains(&j) => (dir.clone(), true),
            RobotBin::Mixed { .. } => (std::env::current_exe().unwrap_or_else(|_| PathBuf::from("wavechain")), true),
        };
        let mut cmd = Command::new(&exe);
        cmd.arg0(name);
        if hidden {
            cmd.arg("__robot").arg(name);
        }
        cmd.args(args.to_args()).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::inherit());
        // No pre_exec hook: without one, std spawns with posix_spawn (vfork-like), which
        // stays cheap however many mappings and descriptors the orchestrator holds. The
        // robot sets its own parent-death signal first thing (see agent::process).
        let child =
            cmd.spawn().map_err(|source| RuntimeError::Spawn { agent: j, exe: exe.display().to_string(), source })?;
        // We reap by pid ourselves (waitpid); the std handle is not needed.
        Ok(child.id())
    }

    /// Reap every child that changed state (non-blocking, by pid: other swarms in the
    /// same process keep their own children).
    pub(super) fn reap(&mut self) {
        self.child_events.take();
        for c in self.children.iter_mut().filter(|c| c.exit.is_none()) {
            let Some(pid) = Pid::from_raw(c.pid as i32) else { continue };
            match waitpid(Some(pid), WaitOptions::NOHANG) {
                Ok(Some((_, st))) => c.exit = Some(Exit::Status(st)),
                Ok(None) => {}
                // ECHILD: somebody else reaped it; treat as gone.
                Err(_) => c.exit = Some(Exit::ReapedElsewhere),
            }
        }
    }

    /// Reap until robot j is gone or `max` passes.
    pub(super) fn wait_one(&mut self, j: usize, max: Duration) {
        let until = Instant::now() + max;
        while self.child(j).is_some_and(|c| c.exit.is_none()) && Instant::now() < until {
            self.reap();
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Reap until every child is gone or `max` passes.
    pub(super) fn wait_exit(&mut self, max: Duration) {
        let until = Instant::now() + max;
        loop {
            self.reap();
            if self.children.iter().all(|c| c.exit.is_some()) || Instant::now() >= until {
                return;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Send a signal to robot j (crash simulation in tests and fault experiments).
    pub fn signal_robot(&self, j: usize, signal: i32) -> std::io::Result<()> {
        // A launch that failed part-way has fewer children than robots.
        let Some(c) = self.child(j) else {
            return Ok(());
        };
        if c.exit.is_some() {
            return Ok(());
        }
        let bad = || std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("signal {signal} to pid {}", c.pid));
        let sig = Signal::from_named_raw(signal).ok_or_else(bad)?;
        let pid = Pid::from_raw(c.pid as i32).ok_or_else(bad)?;
        // Our own child, not yet reaped: the pid cannot have been reused.
        kill_process(pid, sig).map_err(std::io::Error::from)
    }
}

pub(super) fn describe_exit(st: Option<Exit>) -> String {
    match st {
        None => "still running".into(),
        Some(Exit::ReapedElsewhere) => "reaped elsewhere".into(),
        Some(Exit::Status(st)) => match (st.terminating_signal(), st.exit_status()) {
            (Some(sig), _) => format!("killed by signal {sig}"),
            (None, Some(code)) => format!("exit code {code}"),
            _ => format!("wait status {}", st.as_raw()),
        },
    }
}

/// The process state letter from /proc (R, S, T, Z, ...), None if it is gone.
pub(super) fn proc_state(pid: u32) -> Option<char> {
    wavechain_agent::procstat::state(u64::from(pid))
}
