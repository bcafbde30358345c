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
    // Safety: the parent dup2'ed these fds for us (see `run_chain`).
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
    // Safety: pipe2 writes two fds into the array.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok((fds[0], fds[1]))
}

/// Run the pipe chain of `n` processes for `steps` steps; returns steps per second
/// (from the release of all nodes to the last exit).
pub fn run_chain(exe: &Path, n: usize, steps: u64) -> std::io::Result<f64> {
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
        // Safety: only dup2/prctl between fork and exec.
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
        // Safety: closing our copies of the pipe ends.
        unsafe {
            libc::close(*a);
            libc::close(*b);
        }
    }
    let t0 = Instant::now();
    for c in children.iter_mut() {
        if let Some(stdin) = c.stdin.as_mut() {
            stdin.write_all(&[1])?;
        }
    }
    let mut ok = true;
    for c in children.iter_mut() {
        ok &= c.wait()?.success();
    }
    let secs = t0.elapsed().as_secs_f64();
    if !ok {
        return Err(std::io::Error::other("a pipe node failed"));
    }
    Ok(steps as f64 / secs)
}
