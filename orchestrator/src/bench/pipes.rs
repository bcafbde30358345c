//! The OS floor for a syscall-per-message chain: N processes, each step writing one byte
//! to each neighbour over a pipe and reading one from each. The benchmark runs it beside
//! the runtime, in the same invocation, as the baseline the runtime is judged against.

use std::io::{Read, Write};
use std::os::fd::{FromRawFd, RawFd};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

/// fds a node finds its links on (left read, left write, right read, right write);
/// -1 closes that side (leaders).
const FD_BASE: RawFd = 3;

/// The node process: `__pipe-node STEPS HAS_LEFT HAS_RIGHT`; waits for a byte on stdin,
/// then runs the steps. Returns the exit code.
pub fn node_main(args: &[String]) -> i32 {
    let parse = |i: usize| args.get(i).and_then(|s| s.parse::<u64>().ok());
    let (Some(steps), Some(l), Some(r)) = (parse(0), parse(1), parse(2)) else {
        eprintln!("usage: wavechain __pipe-node STEPS HAS_LEFT HAS_RIGHT");
        return 2;
    };
    // SAFETY: the parent dup2'ed these fds for us (see `run_chain`).
    let open = |fd: RawFd| unsafe { std::fs::File::from_raw_fd(fd) };
    let mut left = (l == 1).then(|| (open(FD_BASE), open(FD_BASE + 1)));
    let mut right = (r == 1).then(|| (open(FD_BASE + 2), open(FD_BASE + 3)));
    let mut go = [0u8; 1];
    if std::io::stdin().read_exact(&mut go).is_err() {
        return 1;
    }
    let mut b = [0u8; 1];
    for _ in 0..steps {
        for side in [&mut left, &mut right].into_iter().flatten() {
            if side.1.write_all(&[1]).is_err() {
                return 1;
            }
        }
        for side in [&mut left, &mut right].into_iter().flatten() {
            if side.0.read_exact(&mut b).is_err() {
                return 1;
            }
        }
    }
    0
}

fn pipe() -> std::io::Result<(RawFd, RawFd)> {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: pipe2 writes two fds into the array.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok((fds[0], fds[1]))
}

/// What a measured run of the pipe chain gave.
#[derive(Debug, Clone, Default)]
pub struct ChainRun {
    /// Steps per second from the release of all nodes to the last exit (as always).
    pub steps_per_sec: f64,
    /// Seconds from the first spawn to all nodes started and waiting for the release.
    pub startup_secs: f64,
    /// The steady-state window (see [`super::Window`]), if the run was long enough.
    pub window: Option<super::Window>,
    /// Memory of a sample of the nodes, read while they run (see [`super::Probe`]).
    pub memory: Option<super::counters::Memory>,
}

/// Run the pipe chain of `n` processes for `steps` steps; returns steps per second
/// (from the release of all nodes to the last exit).
pub fn run_chain(exe: &Path, n: usize, steps: u64) -> std::io::Result<f64> {
    run_chain_measured(exe, n, steps, false).map(|r| r.steps_per_sec)
}

/// [`run_chain`] with the benchmark's counters: the nodes are watched from outside
/// (a middle node's `read` syscalls tell the chain's progress: two per step), counters
/// are taken at 10 % and 80 % of the steps, memory after that. `pin`: contiguous slices
/// of the chain per CPU (see [`crate::affinity::pin_chain`]).
/// Kept whole: spawn, start-up, the two counter windows and memory are taken in one
/// sequence against the same children, as the runtime's bench takes them.
pub fn run_chain_measured(exe: &Path, n: usize, steps: u64, pin: bool) -> std::io::Result<ChainRun> {
    use super::counters::read_syscalls;
    use crate::affinity::pin_chain;
    let spawn_t0 = Instant::now();
    // links[i] joins node i and i+1: (read end for i, write end for i+1) both ways.
    let mut to_right = Vec::new(); // i -> i+1
    let mut to_left = Vec::new(); // i+1 -> i
    for _ in 0..n.saturating_sub(1) {
        to_right.push(pipe()?);
        to_left.push(pipe()?);
    }
    let mut children = Vec::with_capacity(n);
    for j in 0..n {
        // Node j's fds: left read/write, right read/write (-1 if none).
        let lr = if j > 0 { to_right[j - 1].0 } else { -1 };
        let lw = if j > 0 { to_left[j - 1].1 } else { -1 };
        let rr = if j + 1 < n { to_left[j].0 } else { -1 };
        let rw = if j + 1 < n { to_right[j].1 } else { -1 };
        let mut cmd = Command::new(exe);
        cmd.arg0("wavechain-pipe-node")
            .arg("__pipe-node")
            .arg(steps.to_string())
            .arg(if j > 0 { "1" } else { "0" })
            .arg(if j + 1 < n { "1" } else { "0" })
            .stdin(Stdio::piped())
            .stdout(Stdio::null());
        let fds = [lr, lw, rr, rw];
        // SAFETY: only dup2/prctl between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                // Move every fd out of the way first, so no dup2 clobbers a source.
                let mut high = [-1; 4];
                for (k, fd) in fds.iter().enumerate() {
                    if *fd >= 0 {
                        high[k] = libc::fcntl(*fd, libc::F_DUPFD_CLOEXEC, 4096);
                        if high[k] < 0 {
                            return Err(std::io::Error::last_os_error());
                        }
                    }
                }
                for (k, fd) in high.iter().enumerate() {
                    if *fd >= 0 && libc::dup2(*fd, FD_BASE + k as RawFd) < 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                Ok(())
            });
        }
        children.push(cmd.spawn()?);
    }
    for (a, b) in to_right.iter().chain(&to_left) {
        // SAFETY: closing our copies of the pipe ends.
        unsafe {
            libc::close(*a);
            libc::close(*b);
        }
    }
    let pids: Vec<u32> = children.iter().map(|c| c.id()).collect();
    if pin {
        pin_chain(&pids);
    }
    // Started: every node has exec'd and blocks on its stdin (process state S).
    let started_by = Instant::now() + std::time::Duration::from_secs(60);
    for &pid in &pids {
        while Instant::now() < started_by && !node_waiting(pid) {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }
    let startup_secs = spawn_t0.elapsed().as_secs_f64();
    let mid = pids[n / 2];
    let base = read_syscalls(mid).unwrap_or(0);
    let t0 = Instant::now();
    for c in children.iter_mut() {
        if let Some(stdin) = c.stdin.as_mut() {
            stdin.write_all(&[1])?;
        }
    }
    // A node reads once from each neighbour per step: node j's steps from its reads.
    let reads_per_step = |j: usize| (usize::from(j > 0) + usize::from(j + 1 < n)).max(1) as f64;
    let steps_of = |j: usize| Some(read_syscalls(*pids.get(j)?)? as f64 / reads_per_step(j));
    // Watch the middle node until the window closed (or it exited).
    let mut probe = super::Probe::new(pids.clone(), steps);
    let watch_until = Instant::now() + std::time::Duration::from_secs(600);
    while probe.window.is_none() && Instant::now() < watch_until {
        let Some(r) = read_syscalls(mid) else { break };
        let k = r.saturating_sub(base) as f64 / reads_per_step(n / 2);
        // A node that is done (a zombie still has its counters) ends the watch.
        if k >= steps as f64 {
            break;
        }
        probe.observe(k, &steps_of);
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let mut ok = true;
    for c in children.iter_mut() {
        ok &= c.wait()?.success();
    }
    let secs = t0.elapsed().as_secs_f64();
    if !ok {
        return Err(std::io::Error::other("a pipe node failed"));
    }
    Ok(ChainRun { steps_per_sec: steps as f64 / secs, startup_secs, window: probe.window, memory: probe.memory })
}

/// Whether a node sleeps (blocked on its stdin, before the release).
fn node_waiting(pid: u32) -> bool {
    wavechain_agent::procstat::state(u64::from(pid)) == Some('S')
}
