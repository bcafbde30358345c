//! Shared helpers of the multi-process tests: scenarios, the robot binary cargo built,
//! a watchdog, and leak checks.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use wavechain::runtime::{LaunchOptions, RobotBin};
use wavechain::Setup;
use wavechain_config::{load, Scenario, Source};

pub fn scenario(preset: &str, overrides: &[(&str, &str)]) -> Scenario {
    let source = Source {
        preset: Some(preset.into()),
        file: None,
        overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
    };
    load(&source).unwrap_or_else(|e| panic!("{e}"))
}

pub fn setup(preset: &str, overrides: &[(&str, &str)]) -> Setup {
    Setup::new(scenario(preset, overrides)).unwrap_or_else(|e| panic!("{e}"))
}

/// The `wavechain` binary cargo built for these tests.
/// `wavechain ARGS` run to its end, stdin closed.
pub fn wavechain(args: &[&str]) -> Output {
    Command::new(wavechain_exe())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("running wavechain: {e}"))
}

/// A path as an argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

/// Asserts that a command succeeded, showing its output if not.
pub fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

pub fn wavechain_exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_wavechain"))
}

/// A fresh scratch directory under the target dir (removed by the caller if wanted).
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wavechain-test-{}-{name}-{}", std::process::id(), nanos()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    SCRATCH.with(|s| s.borrow_mut().push(dir.clone()));
    dir
}

thread_local! {
    /// The scratch directories this test thread made: removed by [`watchdog`] when the
    /// test body returns, kept (for a look) when it panics.
    static SCRATCH: std::cell::RefCell<Vec<PathBuf>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Removes the scratch directories this thread made so far.
fn remove_scratch() {
    for dir in SCRATCH.with(|s| std::mem::take(&mut *s.borrow_mut())) {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

fn nanos() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0)
}

pub fn options(dir: &std::path::Path) -> LaunchOptions {
    LaunchOptions {
        robot_bin: RobotBin::Exe(wavechain_exe()),
        board_dir: Some(dir.to_path_buf()),
        handle_interrupts: false,
    }
}

/// Runs `f`; if it has not returned after `secs`, kills every process whose parent is
/// this test process (the robots) and aborts: a hung test is a failed test. When `f`
/// returns, the scratch directories it made are removed (a panic keeps them).
pub fn watchdog<T>(secs: u64, what: &str, f: impl FnOnce() -> T) -> T {
    let done = Arc::new(AtomicBool::new(false));
    let flag = done.clone();
    let what = what.to_string();
    let guard = std::thread::spawn(move || {
        let until = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < until {
            if flag.load(Ordering::SeqCst) {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        eprintln!("WATCHDOG: `{what}` exceeded {secs} s; killing its processes and aborting");
        for pid in children_of(std::process::id()) {
            // Safety: kill on a pid we just read as our child.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        }
        std::process::abort();
    });
    let out = f();
    done.store(true, Ordering::SeqCst);
    let _ = guard.join();
    remove_scratch();
    out
}

/// Processes whose command line contains `needle` (this test's own excepted):
/// a run's robots, by the domain tag on their command line.
pub fn processes_with(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else { return out };
    for e in rd.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let cmdline = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
        let text = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if pid != std::process::id() && text.contains(needle) {
            out.push(pid);
        }
    }
    out
}

/// Pids whose parent is `ppid` (from /proc).
pub fn children_of(ppid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else { return out };
    for e in rd.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else { continue };
        let Some(stat) = wavechain_agent::procstat::Stat::read(u64::from(pid)) else { continue };
        if stat.field(4) == Some(u64::from(ppid)) {
            out.push(pid);
        }
    }
    out
}

/// The anonymous run board (a memfd, `wavechain_agent::board::Board::create_anonymous`)
/// that process `pid` holds, as the path the robots open it by (`/proc/<pid>/fd/<n>`).
pub fn anonymous_board(pid: u32) -> Option<PathBuf> {
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?;
    fds.flatten().map(|e| e.path()).find(|p| {
        std::fs::read_link(p).is_ok_and(|target| {
            let t = target.to_string_lossy();
            t.starts_with("/memfd:wc_") && t.contains(".board")
        })
    })
}

pub fn alive(pid: u32) -> bool {
    wavechain_agent::procstat::alive(u64::from(pid))
}

/// Waits up to `secs` for every pid to be gone.
pub fn all_gone_within(pids: &[u32], secs: f64) -> Result<(), Vec<u32>> {
    let until = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        let left: Vec<u32> = pids.iter().copied().filter(|p| alive(*p)).collect();
        if left.is_empty() {
            return Ok(());
        }
        if Instant::now() >= until {
            return Err(left);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Files in /dev/shm (and iceoryx2's root dir) whose name contains `needle`.
pub fn shm_files_with(needle: &str) -> Vec<String> {
    let mut out = Vec::new();
    for dir in [
        "/dev/shm",
        "/dev/shm/wc-iox2",
        "/dev/shm/wc-iox2/nodes",
        "/dev/shm/wc-iox2/services",
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/nodes",
        "/tmp/iceoryx2/services",
    ] {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.contains(needle) {
                    out.push(format!("{dir}/{name}"));
                }
            }
        }
    }
    out
}

/// SIGTERM `child`, then its exit status (SIGKILL after 20 s): how a test stops a daemon.
pub fn stop_child(child: &mut std::process::Child) -> std::process::ExitStatus {
    // SAFETY: a pid of our own child, not yet reaped.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let until = std::time::Instant::now() + std::time::Duration::from_secs(20);
    loop {
        if let Some(s) = child.try_wait().expect("wait") {
            return s;
        }
        if std::time::Instant::now() > until {
            let _ = child.kill();
            return child.wait().expect("wait");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Waits (bounded: 120 s) for the first serve event `want` accepts.
pub fn wait_for(
    rx: &std::sync::mpsc::Receiver<wavechain::runtime::ServeEvent>,
    what: &str,
    want: impl Fn(&wavechain::runtime::ServeEvent) -> bool,
) -> wavechain::runtime::ServeEvent {
    loop {
        match rx.recv_timeout(std::time::Duration::from_secs(120)) {
            Ok(e) if want(&e) => return e,
            Ok(_) => {}
            Err(e) => panic!("waiting for {what}: {e}"),
        }
    }
}
