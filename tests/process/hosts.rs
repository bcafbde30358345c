//! Chains across hosts, as a user runs them: `wavechain host` daemons on 127.0.0.1 (ports
//! chosen here, each daemon with its own iceoryx2 domain and its own board directory),
//! `wavechain run --hosts ...` against them. A chain cut into 2 or 3 slices records
//! exactly what `simulate` records, bit for bit; every start-up failure is a clear error
//! (exit 2) before any robot starts, with nothing written; daemons stop on SIGTERM and
//! leave no process, no shared-memory file, no board and no listening socket behind.

mod support;

use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use support::{all_gone_within, children_of, scratch, shm_files_with, watchdog, wavechain_exe};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

fn ep(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A running `wavechain host`, stopped (SIGTERM, then SIGKILL) and reaped on drop.
struct Host {
    child: Child,
    port: u16,
}

impl Host {
    fn start(port: u16, extra: &[&str]) -> Host {
        let child = Command::new(wavechain_exe())
            .args(["host", "--listen", &ep(port)])
            .env("RUST_LOG", "warn")
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn wavechain host");
        let mut h = Host { child, port };
        // Ready once its port accepts connections (bounded).
        let until = Instant::now() + Duration::from_secs(60);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            if let Ok(Some(status)) = h.child.try_wait() {
                panic!("wavechain host on {port} exited early: {status}");
            }
            assert!(Instant::now() < until, "wavechain host on {port} never listened");
            std::thread::sleep(Duration::from_millis(50));
        }
        h
    }

    /// SIGTERM, wait (bounded), and return the exit status.
    fn stop(&mut self) -> std::process::ExitStatus {
        // Safety: a pid of our own child, not yet reaped.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let until = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(s) = self.child.try_wait().expect("wait") {
                return s;
            }
            if Instant::now() > until {
                let _ = self.child.kill();
                return self.child.wait().expect("wait");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn wavechain(args: &[&str]) -> Output {
    Command::new(wavechain_exe()).args(args).stdin(Stdio::null()).output().expect("run wavechain")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `run --hosts` with these hosts; asserts exit code 2, nothing written, and returns stderr.
fn refused(hosts: &[String], extra: &[&str], out: &Path) -> String {
    let hosts = hosts.join(",");
    let mut args = vec!["run", "--preset", "line", "--agents", "20", "--hosts", &hosts, "--out"];
    let out_s = out.to_string_lossy().into_owned();
    args.push(&out_s);
    args.extend_from_slice(extra);
    let o = wavechain(&args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "expected bad input (2): {e}");
    assert!(!out.exists(), "{} was written on bad input", out.display());
    e
}

#[test]
fn bad_hosts_are_refused_before_any_robot_starts() {
    watchdog(300, "bad hosts", || {
        let dir = scratch("hosts-bad");
        let out = dir.join("run");
        let (pa, pb) = (free_port(), free_port());
        let mut a = Host::start(pa, &[]);
        let mut b = Host::start(pb, &["--connect", &ep(pa)]);

        // An unreachable host is named.
        let nobody = ep(free_port());
        let e = refused(&[ep(pa), nobody.clone()], &[], &out);
        assert!(e.contains(&nobody) && e.contains("unreachable"), "{e}");

        // Impossible slices: sizes that do not add up, more hosts than robots.
        let e = refused(&[ep(pa), ep(pb)], &["--slices", "10,5"], &out);
        assert!(e.contains("slices") && e.contains("15..=19"), "{e}");
        let e = refused(&[ep(pa), ep(pb)], &["--slices", "10,5,5"], &out);
        assert!(e.contains("3 slice sizes for 2 hosts"), "{e}");
        let e = refused(&[ep(pa), ep(pb)], &["--slices", "20,0"], &out);
        assert!(e.contains("is empty"), "{e}");
        let e = refused(&[ep(pa), ep(pa)], &[], &out);
        assert!(e.contains("named twice"), "{e}");

        // A host of another build refuses, and the error says so.
        let pc = free_port();
        let mut c = Host::start(pc, &["--connect", &ep(pb), "--pretend-build", "wavechain 0.0.0 robots 0 protocol 1"]);
        let e = refused(&[ep(pb), ep(pc)], &[], &out);
        assert!(e.contains("127.0.0.1_") && e.contains("wavechain 0.0.0") && e.contains("same build"), "{e}");

        // Hosts of neighbouring slices that are not connected to each other.
        let pd = free_port();
        let mut d = Host::start(pd, &[]);
        let e = refused(&[ep(pa), ep(pd)], &[], &out);
        assert!(e.contains("not connected") && e.contains("--connect"), "{e}");

        // What does not run across hosts yet is refused by name, before any host is asked.
        let e = refused(&[ep(pa), ep(pb)], &["--fault", "crash:agent=5,at_step=10"], &out);
        assert!(e.contains("faults") && e.contains("across hosts"), "{e}");
        let e = refused(&[ep(pa), ep(pb)], &["--runtime.real-time-factor", "1"], &out);
        assert!(e.contains("paced") && e.contains("across hosts"), "{e}");

        // A port in use: the daemon refuses to start, naming it.
        let held = TcpListener::bind("127.0.0.1:0").expect("bind");
        let busy = held.local_addr().expect("addr").port();
        let o = wavechain(&["host", "--listen", &ep(busy)]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(&ep(busy)) && stderr(&o).contains("cannot listen"), "{}", stderr(&o));
        drop(held);

        // Daemons stop cleanly on SIGTERM and leave no listening socket.
        for h in [&mut a, &mut b, &mut c, &mut d] {
            let s = h.stop();
            assert!(s.success(), "host on {} exited with {s}", h.port);
            TcpListener::bind(("127.0.0.1", h.port)).unwrap_or_else(|e| panic!("port {} still taken: {e}", h.port));
        }
        let _ = std::fs::remove_dir_all(&dir);
    });
}

/// Iceoryx2 files and boards a daemon's runs left (its domains are tagged with its pid).
fn leftovers(daemon: u32, work_dir: &Path) -> Vec<String> {
    let mut left = shm_files_with(&format!("wcrun-{daemon}-"));
    left.extend(wavechain::runtime::board_files(work_dir).into_iter().map(|p| p.display().to_string()));
    left
}

/// Waits (bounded) until the daemon has no robot left and its runs left no file.
fn assert_clean(daemon: u32, work_dir: &Path) {
    let robots = children_of(daemon);
    if let Err(left) = all_gone_within(&robots, 30.0) {
        panic!("robots {left:?} of host daemon {daemon} outlived the run");
    }
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        let left = leftovers(daemon, work_dir);
        if left.is_empty() {
            return;
        }
        assert!(Instant::now() < until, "host daemon {daemon} left {left:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `simulate` and `run --hosts` of the same scenario; the trajectories must be equal
/// byte for byte (the CSV prints every f64 in its shortest round-trip form, so equal
/// text is equal bits), and so must the plans.
fn across_hosts_is_simulate(tag: &str, n_hosts: usize, overrides: &[&str], slices: Option<&str>) {
    let dir = scratch(tag);
    let ports: Vec<u16> = (0..n_hosts).map(|_| free_port()).collect();
    let work: Vec<std::path::PathBuf> = (0..n_hosts).map(|i| dir.join(format!("host{i}"))).collect();
    let mut hosts = Vec::new();
    for i in 0..n_hosts {
        std::fs::create_dir_all(&work[i]).expect("work dir");
        let mut extra = vec!["--work-dir".to_string(), work[i].display().to_string()];
        if i > 0 {
            extra.extend(["--connect".to_string(), ep(ports[i - 1])]);
        }
        let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        hosts.push(Host::start(ports[i], &extra));
    }
    let (sim, run) = (dir.join("sim"), dir.join("run"));
    let mut common: Vec<&str> = overrides.to_vec();
    common.push("--no-mcap");
    let mut args = vec!["simulate"];
    args.extend_from_slice(&common);
    let sim_s = sim.display().to_string();
    args.extend(["--out", &sim_s]);
    let o = wavechain(&args);
    assert!(o.status.success(), "{tag}: simulate: {}", stderr(&o));

    let endpoints: Vec<String> = ports.iter().map(|p| ep(*p)).collect();
    let endpoints = endpoints.join(",");
    let run_s = run.display().to_string();
    let mut args = vec!["run"];
    args.extend_from_slice(&common);
    args.extend(["--hosts", &endpoints, "--out", &run_s]);
    if let Some(s) = slices {
        args.extend(["--slices", s]);
    }
    let o = wavechain(&args);
    let e = stderr(&o);
    assert!(o.status.success(), "{tag}: run --hosts: {e}");

    for f in ["trajectory.csv", "plan.csv"] {
        let a = std::fs::read(sim.join(f)).unwrap_or_else(|e| panic!("{tag}: {f} of simulate: {e}"));
        let b = std::fs::read(run.join(f)).unwrap_or_else(|e| panic!("{tag}: {f} across hosts: {e}"));
        assert!(a.len() > 1000, "{tag}: {f} is nearly empty");
        if a != b {
            let line = a.split(|c| *c == b'\n').zip(b.split(|c| *c == b'\n')).position(|(x, y)| x != y);
            panic!("{tag}: {f} across {n_hosts} hosts differs from simulate (first at line {line:?})");
        }
    }
    for f in ["summary.json", "trajectory.npy", "final_state.bin"] {
        assert!(run.join(f).is_file(), "{tag}: {f} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).expect("summary")).expect("json");
    let sim_summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("summary.json")).expect("summary")).expect("json");
    // The error and effort figures come from the robots' own accounting, sent back.
    assert_eq!(summary["error"], sim_summary["error"], "{tag}: error figures");
    assert_eq!(summary["effort"], sim_summary["effort"], "{tag}: effort figures");
    let hs = summary["hosts"].as_array().unwrap_or_else(|| panic!("{tag}: no hosts in summary.json"));
    assert_eq!(hs.len(), n_hosts, "{tag}");
    let n = summary["agents"].as_u64().expect("agents");
    let mut next = 0;
    for h in hs {
        assert_eq!(h["first"].as_u64(), Some(next), "{tag}: slices in chain order: {h}");
        next = h["last"].as_u64().expect("last") + 1;
        assert!(h["steps_per_sec"].as_f64().is_some_and(|v| v > 0.0), "{tag}: {h}");
        assert!(h["startup_secs"].as_f64().is_some_and(|v| v > 0.0), "{tag}: {h}");
    }
    assert_eq!(next, n, "{tag}: the slices cover the chain");

    for (h, w) in hosts.iter().zip(&work) {
        assert_clean(h.child.id(), w);
    }
    for h in &mut hosts {
        let s = h.stop();
        assert!(s.success(), "{tag}: host on {} exited with {s}", h.port);
        TcpListener::bind(("127.0.0.1", h.port)).unwrap_or_else(|e| panic!("{tag}: port {} still taken: {e}", h.port));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_hosts_record_what_simulate_records_one_sided() {
    watchdog(600, "2 hosts, one-sided", || {
        across_hosts_is_simulate("hosts2-one", 2, &["--preset", "line", "--agents", "40"], None);
    });
}

#[test]
fn two_hosts_record_what_simulate_records_two_sided() {
    watchdog(600, "2 hosts, two-sided", || {
        across_hosts_is_simulate(
            "hosts2-two",
            2,
            &["--preset", "knot", "--agents", "36", "--method", "two-sided"],
            Some("11,25"),
        );
    });
}

#[test]
fn three_hosts_record_what_simulate_records_both_methods() {
    watchdog(600, "3 hosts", || {
        // A slice of one robot in the middle: both of its neighbours are across a cut.
        across_hosts_is_simulate("hosts3-one", 3, &["--preset", "line", "--agents", "30"], Some("14,1,15"));
        across_hosts_is_simulate(
            "hosts3-two",
            3,
            &["--preset", "knot", "--agents", "45", "--method", "two-sided"],
            None,
        );
    });
}
