//! The robot template: one process the orchestrator spawns per launch, which forks the
//! launch's robots `first..=last`, tells the orchestrator their pids and exits.
//!
//! Why: an `exec` of a robot costs more than the robot's own start-up (the kernel's
//! `execve`, the dynamic loader, the page faults of a fresh image), and the orchestrator's
//! `posix_spawn` loop is serial. A `fork` of this small, freshly started, single-threaded
//! process is a fraction of that a child, and every child starts with the binary loaded
//! and relocated: 1000 robots are ready in well under the time an exec each takes
//! (`docs/performance.md`, "Start-up").
//!
//! The protocol (the orchestrator's half is `runtime::children`):
//! 1. The orchestrator makes itself a child subreaper, then spawns the template with
//!    `--template LAST` before the usual robot arguments (`--index FIRST`), stdout a pipe.
//! 2. The template forks robot `j` for each `j` in `FIRST..=LAST` and writes its pid to
//!    stdout (4 bytes, little-endian), then exits.
//! 3. A robot waits, blocked on a pidfd of the template (no CPU), until the template's
//!    exit has re-parented it to the orchestrator (the subreaper); see
//!    [`wait_for_template`] for why not the pipe alone, which remains for kernels without
//!    pidfds. Only then does it run as any robot does
//!    ([`super::run`]): its parent-death signal and every parent check see the
//!    orchestrator, as with a robot it spawned itself. A robot whose orchestrator died
//!    meanwhile is re-parented elsewhere, and [`super::run`] treats it as the orphan it
//!    is (it stops and cleans up).
//!
//! The template holds no iceoryx2 resource and opens no port: it is started before the
//! run's services exist, so the children inherit no descriptors of them. Its own
//! parent-death signal is SIGKILL (an orchestrator that dies mid-launch stops the
//! forking; the robots forked so far leave as orphans).

use std::io::Write as _;
use std::os::fd::{AsFd, OwnedFd};
use std::time::{Duration, Instant};

use rustix::event::{poll, PollFd, PollFlags, Timespec};
use rustix::process::{getppid, pidfd_open, set_parent_process_death_signal, Pid, PidfdFlags, Signal};

use super::RobotArgs;

/// The flag that makes a robot binary the template (`--template LAST ...robot args`).
pub const FLAG: &str = "--template";

/// How long a forked robot waits for the template to exit (it exits once it has forked
/// every robot; the orchestrator kills one that outlives its start-up deadline).
const TEMPLATE_WITHIN: Duration = Duration::from_secs(600);

/// How long a robot waits to be re-parented to the orchestrator once the template is gone
/// (the kernel does it as the template exits); past it the robot runs anyway, and its
/// parent check finds it orphaned.
const REPARENT_WITHIN: Duration = Duration::from_secs(1);

/// The template's `main` on the arguments after [`FLAG`]: `LAST` and the robot arguments
/// of robot `FIRST`. `run_robot` runs one robot (the robot `main` of this binary) and
/// returns its exit code. Returns the template's exit code (0: every robot forked; 1: a
/// fork or the pid pipe failed; 2: bad arguments).
pub fn main(args: &[String], run_robot: impl Fn(&RobotArgs) -> i32) -> i32 {
    let Some((last, rest)) = args.split_first() else {
        eprintln!("robot template: {FLAG} needs the last robot's index");
        return 2;
    };
    let (last, first) = match (last.parse::<usize>(), RobotArgs::parse(rest)) {
        (Ok(last), Ok(a)) if a.index <= last => (last, a),
        (Ok(_), Ok(a)) => {
            eprintln!("robot template: last robot {last} before the first, {}", a.index);
            return 2;
        }
        (Err(e), _) => {
            eprintln!("robot template: {FLAG} {last}: {e}");
            return 2;
        }
        (_, Err(e)) => {
            eprintln!("robot template: {e}");
            return 2;
        }
    };
    // `fork` in a process of several threads copies only the calling one: a lock another
    // thread held stays locked for ever in the child. Checked here, not assumed, so that
    // this function is safe whoever calls it.
    if let Err(why) = single_threaded() {
        eprintln!("robot template: {why}; it must run alone in its process (the robot binary dispatches to it first)");
        return 1;
    }
    // An orchestrator that dies mid-launch ends the forking (SIGKILL: the template holds
    // nothing that needs cleaning up). Cleared in each child by fork itself.
    let _ = set_parent_process_death_signal(Some(Signal::KILL));
    // The children compare their parent with this, not with their first `getppid`: a
    // child that first runs after the template is gone would read the orchestrator's pid.
    let template = rustix::process::getpid();
    let (gate_read, gate_write) = match rustix::pipe::pipe() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("robot template: cannot make the start gate: {e}");
            return 1;
        }
    };
    let devnull = match std::fs::File::open("/dev/null") {
        Ok(f) => OwnedFd::from(f),
        Err(e) => {
            eprintln!("robot template: cannot open /dev/null: {e}");
            return 1;
        }
    };
    // Not locked across the forks: each child gets an unlocked, empty copy of stdout.
    let mut pids = std::io::stdout();
    for index in first.index..=last {
        // SAFETY: the process is single-threaded (checked by `single_threaded` above, and
        // it starts no thread since), so the child may run any code.
        let pid = unsafe { libc::fork() };
        if pid == 0 {
            // The child: robot `index`. Its command line is the template's, so `ps` and
            // `top` tell the robots apart by name (`wc-robot-<index>`, the 15 bytes a
            // process name has).
            if let Ok(name) = std::ffi::CString::new(format!("wc-robot-{index}")) {
                let _ = rustix::thread::set_name(&name);
            }
            drop(gate_write);
            // Its stdout is /dev/null, as for a spawned robot (and the orchestrator's pid
            // pipe sees EOF once the template is gone).
            let _ = rustix::stdio::dup2_stdout(devnull.as_fd());
            drop(devnull);
            wait_for_template(template, &gate_read);
            drop(gate_read);
            wait_for_reparent(template);
            let code = run_robot(&RobotArgs { index, ..first.clone() });
            // Flush what the robot wrote and leave without running the template's
            // exit-time destructors twice.
            let _ = std::io::stderr().flush();
            // SAFETY: `_exit` ends this process at once; nothing after it runs.
            unsafe { libc::_exit(code) };
        }
        if pid < 0 {
            eprintln!("robot template: fork of robot {index}: {}", std::io::Error::last_os_error());
            return 1;
        }
        if let Err(e) = pids.write_all(&(pid as u32).to_le_bytes()).and_then(|()| pids.flush()) {
            // The orchestrator is gone or gave up on the launch: stop forking.
            eprintln!("robot template: reporting robot {index}'s pid: {e}");
            return 1;
        }
    }
    // Exiting closes the gate's last write end: the robots start.
    0
}

/// `Ok` if this process has exactly one thread (`/proc/self/task` lists one entry).
fn single_threaded() -> Result<(), String> {
    match std::fs::read_dir("/proc/self/task") {
        Ok(tasks) => match tasks.count() {
            1 => Ok(()),
            k => Err(format!("the process has {k} threads")),
        },
        Err(e) => Err(format!("cannot count the process's threads (/proc/self/task: {e})")),
    }
}

/// Block until the template has exited, and with it re-parented its robots.
///
/// Through a pidfd of the template where the kernel has them: it turns readable only once
/// the template's exit has re-parented its children. Not the gate alone: its last write
/// end closes before the template's exit gets to its children (the template's files close
/// first), and 1000 robots polling their parent from then on slowed that exit to up to a
/// second at N = 1000. The gate remains for kernels without pidfds (then
/// [`wait_for_reparent`] polls for the rest, bounded).
fn wait_for_template(template: Pid, gate: &OwnedFd) {
    let pidfd = pidfd_open(template, PidfdFlags::empty());
    match pidfd {
        // Still the template's child: the pidfd is the template's (not of a process that
        // reused its pid).
        Ok(pidfd) if getppid() == Some(template) => {
            let mut fds = [PollFd::new(&pidfd, PollFlags::IN)];
            let until = Instant::now() + TEMPLATE_WITHIN;
            // Bounded: the orchestrator kills a template that outlives its start-up
            // deadline, which ends this wait too.
            while Instant::now() < until {
                let slice = Timespec { tv_sec: 1, tv_nsec: 0 };
                match poll(&mut fds, Some(&slice)) {
                    Ok(0) | Err(rustix::io::Errno::INTR) => continue,
                    _ => return,
                }
            }
        }
        // Re-parented already (the template is gone).
        Ok(_) | Err(rustix::io::Errno::SRCH) => {}
        Err(_) if getppid() != Some(template) => {}
        // No pidfds here.
        Err(_) => {
            let mut byte = [0u8; 1];
            // EOF once the template has closed the gate; no one writes to it.
            while let Err(rustix::io::Errno::INTR) = rustix::io::read(gate, &mut byte) {}
        }
    }
}

/// After [`wait_for_template`], until this robot is re-parented: at once with a pidfd,
/// within microseconds with the gate; bounded in either case. Re-parented means its
/// parent is no longer the template: the orchestrator (the subreaper), or, when the
/// orchestrator is gone too, whoever adopts orphans, in which case the robot runs on at
/// once and finds itself orphaned.
fn wait_for_reparent(template: Pid) {
    let until = Instant::now() + REPARENT_WITHIN;
    while getppid() == Some(template) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_arguments_exit_2_without_forking() {
        let run = |_: &RobotArgs| panic!("no robot may run");
        assert_eq!(main(&[], run), 2);
        assert_eq!(main(&["x".into()], run), 2);
        let robot = |i: usize| {
            RobotArgs { board: "/b".into(), index: i, domain: "d".into(), law: crate::law::LawSpec::reference() }
                .to_args()
        };
        // The last robot before the first.
        let args: Vec<String> = std::iter::once("3".to_string()).chain(robot(5)).collect();
        assert_eq!(main(&args, run), 2);
    }

    #[test]
    fn a_process_of_several_threads_is_refused_before_forking() {
        // A thread of our own, so the process has several whatever the test harness does.
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let other = std::thread::spawn(move || rx.recv());
        assert!(single_threaded().is_err(), "the process should have several threads now");
        let run = |_: &RobotArgs| panic!("no robot may run");
        let args: Vec<String> = std::iter::once("4".to_string())
            .chain(
                RobotArgs { board: "/b".into(), index: 3, domain: "d".into(), law: crate::law::LawSpec::reference() }
                    .to_args(),
            )
            .collect();
        assert_eq!(main(&args, run), 1);
        drop(tx);
        let _ = other.join();
    }
}
