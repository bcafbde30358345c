//! Steady-state throughput of the dataflow lockstep over the iceoryx2 transport, against
//! the OS floor for the same dataflow (a chain of processes exchanging one byte per step
//! with each neighbour over pipes), measured in the same run.
//!
//! ```text
//! cargo run --release -p wavechain-agent --example chain_bench -- [--n 100] [--steps 3000]
//!     [--warmup 300] [--mode both|iox|pipe] [--repeat 1]
//! cargo run --release -p wavechain-agent --example chain_bench -- --cleanup-stale [tag-prefix]
//! ```
//!
//! Each child re-executes this binary. Times are CLOCK_MONOTONIC, comparable across
//! processes; steps/s = (steps - warmup) / (last agent done - last agent past warm-up).

use std::io::{Read, Write};
use std::os::fd::{FromRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use wavechain_agent::message::AgentState;
use wavechain_agent::transport::{ChainServices, Domain, EventMechanism, Port, Side};

const RUN_ID: u64 = 42;

fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into ts.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

struct Opts {
    n: usize,
    steps: u64,
    warmup: u64,
    mode: String,
    repeat: usize,
}

fn parse_events(s: &str) -> EventMechanism {
    EventMechanism::parse(s).unwrap_or_else(|| panic!("unknown event mechanism {s}"))
}

fn parse_opts(args: &[String]) -> Opts {
    let mut o = Opts { n: 100, steps: 3000, warmup: 300, mode: "both".into(), repeat: 1 };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().expect("missing value").clone();
        match a.as_str() {
            "--n" => o.n = val().parse().unwrap(),
            "--steps" => o.steps = val().parse().unwrap(),
            "--warmup" => o.warmup = val().parse().unwrap(),
            "--mode" => o.mode = val(), // both | pipe | iox | socket | semaphore
            "--repeat" => o.repeat = val().parse().unwrap(),
            other => panic!("unknown argument {other}"),
        }
    }
    assert!(o.steps > o.warmup);
    o
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("--child-iox") => std::process::exit(child_iox(&args[1..])),
        Some("--child-pipe") => std::process::exit(child_pipe(&args[1..])),
        Some("--cleanup-stale") => {
            let prefix = args.get(1).map(String::as_str).unwrap_or("bench-");
            let n = wavechain_agent::transport::cleanup_stale_domains(prefix).unwrap();
            println!("cleaned {n} stale domains with tag prefix {prefix:?}");
            return;
        }
        _ => {}
    }
    let o = parse_opts(&args);
    let dir = std::env::temp_dir().join(format!("wc-chain-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for r in 0..o.repeat {
        if o.mode == "both" || o.mode == "pipe" {
            let rate = run_pipe(&o, &dir);
            println!("[{r}] pipe            N={} steps/s={:.0}  ({:.2} us per agent-step)", o.n, rate.0, rate.1);
        }
        for events in [EventMechanism::UnixDatagram, EventMechanism::Semaphore, EventMechanism::Futex] {
            let name = events.name();
            if o.mode == "both" || o.mode == "iox" || o.mode == name {
                let (rate, per, extra) = run_iox(&o, &dir, events);
                println!("[{r}] iox2/{name:<9} N={} steps/s={rate:.0}  ({per:.2} us per agent-step)  {extra}", o.n);
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Children bound themselves: every wait of an iceoryx2 child has a deadline, and a pipe
/// child's read fails with EOF when a neighbour dies.
fn reap_all(children: Vec<Child>) {
    for mut c in children {
        let pid = c.id();
        let status = c.wait().unwrap();
        assert!(status.success(), "child {pid} failed: {status:?}");
    }
}

/// Reads "t_release t_warm t_end extra..." lines; returns (steps/s, us per agent-step, extras).
fn summarize(o: &Opts, dir: &Path) -> (f64, f64, String) {
    let mut warm = 0u64;
    let mut end = 0u64;
    let mut wakes = 0u64;
    let mut empty = 0u64;
    let mut fds = 0u64;
    for j in 0..o.n {
        let s = std::fs::read_to_string(dir.join(format!("{j}.txt"))).unwrap();
        let v: Vec<u64> = s.split_whitespace().map(|x| x.parse().unwrap()).collect();
        warm = warm.max(v[1]);
        end = end.max(v[2]);
        if v.len() > 3 {
            wakes += v[3];
            empty += v[4];
            fds = fds.max(v[5]);
        }
    }
    let secs = (end - warm) as f64 / 1e9;
    let measured = (o.steps - o.warmup) as f64;
    let rate = measured / secs;
    let per = secs * 1e6 / (measured * o.n as f64);
    let extra = if wakes > 0 {
        format!(
            "wakes/agent-step={:.2} empty={} max_fds/agent={fds}",
            wakes as f64 / (o.steps as f64 * o.n as f64),
            empty
        )
    } else {
        String::new()
    };
    (rate, per, extra)
}

// ---------------------------------------------------------------------------------------
// iceoryx2
// ---------------------------------------------------------------------------------------

fn run_iox(o: &Opts, dir: &Path, events: EventMechanism) -> (f64, f64, String) {
    let tag = Domain::unique_tag("bench-");
    let domain = Domain::with_events(&tag, events).unwrap();
    let t0 = Instant::now();
    let mut services = ChainServices::create(&domain, o.n).unwrap();
    let t_create = t0.elapsed();
    let exe = std::env::current_exe().unwrap();
    let children: Vec<Child> = (0..o.n)
        .map(|j| {
            Command::new(&exe)
                .args([
                    "--child-iox".to_string(),
                    tag.clone(),
                    events.name().to_string(),
                    j.to_string(),
                    o.n.to_string(),
                    o.steps.to_string(),
                    o.warmup.to_string(),
                    dir.join(format!("{j}.txt")).display().to_string(),
                ])
                .stdin(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let t_spawn = t0.elapsed();
    services.wait_ready(Duration::from_secs(120)).unwrap();
    let t_ready = t0.elapsed();
    services.notify(0).unwrap();
    services.notify(o.n - 1).unwrap();
    reap_all(children);
    drop(services);
    assert!(domain.leftover_files().is_empty(), "leftovers");
    let (rate, per, extra) = summarize(o, dir);
    (
        rate,
        per,
        format!(
            "{extra} create={:.0}ms spawned={:.0}ms all-ready={:.0}ms",
            t_create.as_secs_f64() * 1e3,
            t_spawn.as_secs_f64() * 1e3,
            t_ready.as_secs_f64() * 1e3
        ),
    )
}

fn child_iox(a: &[String]) -> i32 {
    let tag = &a[0];
    let events = parse_events(&a[1]);
    let j: usize = a[2].parse().unwrap();
    let n: usize = a[3].parse().unwrap();
    let steps: u64 = a[4].parse().unwrap();
    let warmup: u64 = a[5].parse().unwrap();
    let out = PathBuf::from(&a[6]);
    let domain = Domain::with_events(tag, events).unwrap();
    let mut port = Port::open(&domain, j, n).unwrap();
    let fds = std::fs::read_dir("/proc/self/fd").unwrap().count();
    let wait = Duration::from_secs(30);
    assert!(port.wait(Duration::from_secs(120)).unwrap(), "never released");
    let t_release = now_ns();
    let mut t_warm = t_release;
    let mut state = AgentState::new(RUN_ID, j as u32, 0, [j as f64; 3], [0.0; 3]);
    port.publish(&state).unwrap();
    let has = [port.has_neighbour(Side::Left), port.has_neighbour(Side::Right)];
    for k in 0..steps {
        if k == warmup {
            t_warm = now_ns();
        }
        let mut got: [Option<AgentState>; 2] = [None, None];
        loop {
            for (i, side) in [Side::Left, Side::Right].into_iter().enumerate() {
                if has[i] && got[i].is_none() {
                    if let Some(s) = port.receive(side).unwrap() {
                        debug_assert_eq!(s.step, k);
                        got[i] = Some(s);
                    }
                }
            }
            if (!has[0] || got[0].is_some()) && (!has[1] || got[1].is_some()) {
                break;
            }
            assert!(port.wait(wait).unwrap(), "agent {j} timed out at step {k}");
        }
        let mut sum = 0.0;
        let mut cnt = 0.0;
        for s in got.iter().flatten() {
            sum += s.position[0];
            cnt += 1.0;
        }
        let x = sum / cnt + 1.0;
        state.step += 1;
        state.velocity = [x - state.position[0], 0.0, 0.0];
        state.position = [x, 0.0, 0.0];
        port.publish(&state).unwrap();
    }
    let t_end = now_ns();
    let st = port.stats();
    std::fs::write(out, format!("{t_release} {t_warm} {t_end} {} {} {fds}\n", st.wakes, st.empty_wakes)).unwrap();
    0
}

// ---------------------------------------------------------------------------------------
// Pipe baseline
// ---------------------------------------------------------------------------------------

fn pipe() -> (OwnedFd, OwnedFd) {
    let mut fds = [0; 2];
    // SAFETY: pipe2 fills fds.
    assert_eq!(unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) }, 0);
    // Move both ends above FD_BASE so that the children's dup2 targets never collide.
    let high = |fd: i32| {
        // SAFETY: fd is ours; F_DUPFD_CLOEXEC returns a new descriptor >= FD_BASE.
        let h = unsafe { libc::fcntl(fd, libc::F_DUPFD_CLOEXEC, FD_BASE) };
        assert!(h >= FD_BASE);
        // SAFETY: the original is no longer needed.
        unsafe { libc::close(fd) };
        // SAFETY: fresh descriptor we own.
        unsafe { OwnedFd::from_raw_fd(h) }
    };
    (high(fds[0]), high(fds[1]))
}

/// Parent-side pipe descriptors live at or above this.
const FD_BASE: i32 = 100;
/// Child fds: CHILD_FD + 0 = go (read), +1 from left, +2 to left, +3 from right, +4 to right.
const CHILD_FD: i32 = 50;

fn run_pipe(o: &Opts, dir: &Path) -> (f64, f64) {
    use std::os::fd::AsRawFd;
    let n = o.n;
    // rightward[j]: j -> j+1, leftward[j]: j+1 -> j
    let rightward: Vec<(OwnedFd, OwnedFd)> = (0..n.saturating_sub(1)).map(|_| pipe()).collect();
    let leftward: Vec<(OwnedFd, OwnedFd)> = (0..n.saturating_sub(1)).map(|_| pipe()).collect();
    let (go_r, go_w) = pipe();
    let exe = std::env::current_exe().unwrap();
    let mut children = Vec::new();
    for j in 0..n {
        let from_left = (j > 0).then(|| rightward[j - 1].0.as_raw_fd());
        let to_left = (j > 0).then(|| leftward[j - 1].1.as_raw_fd());
        let from_right = (j + 1 < n).then(|| leftward[j].0.as_raw_fd());
        let to_right = (j + 1 < n).then(|| rightward[j].1.as_raw_fd());
        let go = go_r.as_raw_fd();
        let mut cmd = Command::new(&exe);
        cmd.args([
            "--child-pipe".to_string(),
            j.to_string(),
            (j > 0).to_string(),
            (j + 1 < n).to_string(),
            o.steps.to_string(),
            o.warmup.to_string(),
            dir.join(format!("{j}.txt")).display().to_string(),
        ])
        .stdin(Stdio::null());
        // SAFETY: only async-signal-safe dup2 calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                let map = [
                    (Some(go), CHILD_FD),
                    (from_left, CHILD_FD + 1),
                    (to_left, CHILD_FD + 2),
                    (from_right, CHILD_FD + 3),
                    (to_right, CHILD_FD + 4),
                ];
                for (src, dst) in map {
                    if let Some(src) = src {
                        if libc::dup2(src, dst) < 0 {
                            return Err(std::io::Error::last_os_error());
                        }
                    }
                }
                Ok(())
            });
        }
        children.push(cmd.spawn().unwrap());
    }
    drop(rightward);
    drop(leftward);
    drop(go_r);
    std::thread::sleep(Duration::from_millis(200 + 2 * n as u64)); // let all start
    drop(go_w); // EOF on fd 3 releases every child at once
    reap_all(children);
    let (rate, per, _) = summarize(o, dir);
    (rate, per)
}

fn child_pipe(a: &[String]) -> i32 {
    let has_left: bool = a[1].parse().unwrap();
    let has_right: bool = a[2].parse().unwrap();
    let steps: u64 = a[3].parse().unwrap();
    let warmup: u64 = a[4].parse().unwrap();
    let out = PathBuf::from(&a[5]);
    // SAFETY: the parent placed these descriptors with dup2 before exec.
    let file = |fd| unsafe { std::fs::File::from_raw_fd(fd) };
    let mut go = file(CHILD_FD);
    let mut from_left = has_left.then(|| file(CHILD_FD + 1));
    let mut to_left = has_left.then(|| file(CHILD_FD + 2));
    let mut from_right = has_right.then(|| file(CHILD_FD + 3));
    let mut to_right = has_right.then(|| file(CHILD_FD + 4));
    let mut b = [0u8; 1];
    assert_eq!(go.read(&mut b).unwrap(), 0);
    let t_release = now_ns();
    let mut t_warm = t_release;
    for k in 0..steps {
        if k == warmup {
            t_warm = now_ns();
        }
        for w in [&mut to_left, &mut to_right].into_iter().flatten() {
            w.write_all(&[1]).unwrap();
        }
        for r in [&mut from_left, &mut from_right].into_iter().flatten() {
            r.read_exact(&mut b).unwrap();
        }
    }
    let t_end = now_ns();
    std::fs::write(out, format!("{t_release} {t_warm} {t_end}\n")).unwrap();
    0
}
