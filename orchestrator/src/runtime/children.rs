//! The robot processes as the orchestrator's children: spawn one, or all of a launch
//! through a robot template; reap them by pid, signal one, wait for exits, and how an exit
//! status reads.

use std::os::unix::process::CommandExt as _;
use std::path::PathBuf;
use std::process::{ChildStdout, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use rustix::event::{poll, PollFd, PollFlags, Timespec};
use rustix::process::{kill_process, set_child_subreaper, waitpid, Pid, Signal, WaitOptions, WaitStatus};
use wavechain_agent::process::RobotArgs;

use super::{RobotBin, RuntimeError, Swarm};

/// Read `count` pids (4 bytes each, little-endian) from the template's stdout, giving
/// each to `got` as it arrives; an error if the pipe ends early or `until` passes.
fn read_pids(out: ChildStdout, count: usize, until: Instant, got: &mut dyn FnMut(u32)) -> Result<(), String> {
    let mut buf = [0u8; 4096];
    let (mut have, mut pending) = (0usize, Vec::<u8>::with_capacity(4));
    while have < count {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err("no pids within the start-up deadline".into());
        }
        if let Some(signal) = crate::signals::interrupted() {
            return Err(format!("interrupted by signal {signal}"));
        }
        let mut fds = [PollFd::new(&out, PollFlags::IN)];
        let timeout = Timespec::try_from(left.min(Duration::from_millis(500))).ok();
        match poll(&mut fds, timeout.as_ref()) {
            Ok(0) | Err(rustix::io::Errno::INTR) => continue,
            Ok(_) => {}
            Err(e) => return Err(format!("polling its pid pipe: {e}")),
        }
        let k = match rustix::io::read(&out, &mut buf) {
            Ok(0) => return Err("its pid pipe ended".into()),
            Ok(k) => k,
            Err(rustix::io::Errno::INTR | rustix::io::Errno::AGAIN) => continue,
            Err(e) => return Err(format!("reading its pid pipe: {e}")),
        };
        for &b in &buf[..k] {
            pending.push(b);
            if let Ok(bytes) = <[u8; 4]>::try_from(pending.as_slice()) {
                pending.clear();
                if have < count {
                    got(u32::from_le_bytes(bytes));
                    have += 1;
                }
            }
        }
    }
    Ok(())
}

/// Wait for `child` to exit until `until`; one still running then is killed and reaped,
/// and `Ok(None)` says so. The one bounded wait for a helper process the orchestrator
/// starts (the robot template, a robot binary asked `--protocol`).
pub(super) fn wait_within(
    child: &mut std::process::Child,
    until: Instant,
) -> std::io::Result<Option<std::process::ExitStatus>> {
    loop {
        match child.try_wait()? {
            Some(st) => return Ok(Some(st)),
            None if Instant::now() < until => std::thread::sleep(Duration::from_millis(1)),
            None => {
                let _ = child.kill();
                let _ = child.wait();
                return Ok(None);
            }
        }
    }
}

/// This process as the child subreaper (`PR_SET_CHILD_SUBREAPER`) while a robot template
/// is out, so that the robots it forks are re-parented here when it exits. Counted: swarms
/// of one process (tests) may launch at once; given up with the last holder, so that this
/// process does not adopt other orphans for longer than a launch.
struct Subreaper;

static SUBREAPER_HOLDERS: Mutex<usize> = Mutex::new(0);

impl Subreaper {
    fn acquire() -> std::io::Result<Subreaper> {
        let mut holders = SUBREAPER_HOLDERS.lock().unwrap_or_else(|p| p.into_inner());
        if *holders == 0 {
            // rustix's argument: `Some` sets the flag (any pid: the value only needs to be
            // non-zero), `None` clears it.
            set_child_subreaper(Some(Pid::INIT))?;
        }
        *holders += 1;
        Ok(Subreaper)
    }
}

impl Drop for Subreaper {
    fn drop(&mut self) {
        let mut holders = SUBREAPER_HOLDERS.lock().unwrap_or_else(|p| p.into_inner());
        *holders -= 1;
        if *holders == 0 {
            let _ = set_child_subreaper(None);
        }
    }
}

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
    /// The command that starts robot j's binary (its executable, argv[0] and, for a
    /// binary that serves as both, the hidden `__robot` subcommand), without the robot's
    /// arguments; and the executable's name for errors.
    fn robot_command(j: usize, n: usize, bin: &RobotBin) -> (Command, String) {
        let leader = j == 0 || j + 1 == n;
        let name = if leader { "wavechain-leader" } else { "wavechain-agent" };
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
        (cmd, exe.display().to_string())
    }

    fn robot_args(&self, j: usize) -> RobotArgs {
        RobotArgs {
            board: self.board_path.clone(),
            index: j,
            domain: self.domain.tag().to_string(),
            law: self.law.clone(),
        }
    }

    pub(super) fn spawn_robot(&self, j: usize, bin: &RobotBin) -> Result<u32, RuntimeError> {
        let (mut cmd, exe) = Self::robot_command(j, self.n, bin);
        cmd.args(self.robot_args(j).to_args()).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::inherit());
        // No pre_exec hook: without one, std spawns with posix_spawn (vfork-like), which
        // stays cheap however many mappings and descriptors the orchestrator holds. The
        // robot sets its own parent-death signal first thing (see agent::process).
        let child = cmd.spawn().map_err(|source| RuntimeError::Spawn { agent: j, exe, source })?;
        // We reap by pid ourselves (waitpid); the std handle is not needed.
        Ok(child.id())
    }

    /// Whether the robots of this launch can be forked from a template: all of them run
    /// this build's robot code (robots of another build start with exec each).
    pub(super) fn can_template(bin: &RobotBin) -> bool {
        !matches!(bin, RobotBin::Mixed { .. })
    }

    /// Start the robots of this launch (`self.local`) through a robot template (see
    /// `wavechain_agent::process::template`): spawn it, collect the pids it reports into
    /// `self.children` (robot order) within `deadline`, and reap it. The robots are then
    /// this process's children (it is their subreaper while the template is out), as if
    /// spawned one by one. On an error the robots collected so far are in
    /// `self.children`, so the teardown stops them.
    pub(super) fn spawn_from_template(&mut self, bin: &RobotBin, deadline: Duration) -> Result<(), RuntimeError> {
        let (first, last) = (self.local.start, self.local.end - 1);
        // The follower binary (robot 1's) serves as the template; it runs leaders too.
        let (mut cmd, exe) = Self::robot_command(1, self.n, bin);
        cmd.arg(wavechain_agent::process::template::FLAG)
            .arg(last.to_string())
            .args(self.robot_args(first).to_args())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        let failed = |agent: usize, why: String| RuntimeError::Spawn {
            agent,
            exe: exe.clone(),
            source: std::io::Error::other(format!("the robot template {why}")),
        };
        let subreaper = Subreaper::acquire().map_err(|e| failed(first, format!("needs a child subreaper: {e}")))?;
        let mut template =
            cmd.spawn().map_err(|source| RuntimeError::Spawn { agent: first, exe: exe.clone(), source })?;
        let until = Instant::now() + deadline;
        let read = match template.stdout.take() {
            Some(out) => {
                read_pids(out, self.local.len(), until, &mut |pid| self.children.push(Child { pid, exit: None }))
            }
            None => Err("gave no pid pipe".into()),
        };
        // Reaped once gone (it exits once it has forked them all), so that its robots are
        // re-parented to this process before the subreaper is given up.
        let status = match wait_within(&mut template, until) {
            Ok(Some(st)) => Ok(st),
            Ok(None) => Err("did not exit within the start-up deadline (killed)".to_string()),
            Err(e) => Err(format!("waiting for it: {e}")),
        };
        drop(subreaper);
        let got = self.children.len();
        match (read, status) {
            (Ok(()), Ok(st)) if st.success() => Ok(()),
            (Ok(()), Ok(st)) => Err(failed(first + got, format!("forked every robot but exited with {st}"))),
            (Err(why), st) => {
                let how = st.map_or_else(|e| e, |st| st.to_string());
                Err(failed(
                    first + got,
                    format!("reported {got} of {} robots ({why}; it exited: {how})", self.local.len()),
                ))
            }
            (Ok(()), Err(why)) => Err(failed(first + got, why)),
        }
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

    /// Wait until robot j is seen stopped (`T` in /proc, after a SIGSTOP), bounded by
    /// `max`: a signal takes effect only when the robot next enters the kernel (or, when
    /// it is running, when the other CPU takes the interrupt that tells it), and a robot
    /// whose neighbours are ready steps without entering the kernel. `false` if it was not
    /// seen stopped in time (or is gone).
    pub(super) fn wait_stopped(&self, j: usize, max: Duration) -> bool {
        let Some(c) = self.child(j) else { return false };
        let until = Instant::now() + max;
        loop {
            match proc_state(c.pid) {
                Some('T' | 't') => return true,
                None | Some('Z' | 'X') => return false,
                Some(_) if Instant::now() >= until => return false,
                Some(_) => std::thread::sleep(Duration::from_micros(100)),
            }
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
