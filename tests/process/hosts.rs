//! Chains across hosts, as a user runs them: `wavechain host` daemons on 127.0.0.1 (ports
//! chosen here, each daemon with its own iceoryx2 domain and its own board directory),
//! `wavechain run --hosts ...` against them. A chain cut into 2 or 3 slices records
//! exactly what `simulate` records, bit for bit; every start-up failure is a clear error
//! (exit 2) before any robot starts, with nothing written; daemons stop on SIGTERM and
//! leave no process, no shared-memory file, no board and no listening socket behind.
//! The same across two daemons in network and mount namespaces of their own (a private
//! /dev/shm each, veth pairs only: nothing can pass through shared memory or a shared
//! file). Every host reports, per cut, its cut robot's per-step wait in `summary.json`.
//! Re-formations (`[[legs]]`) across hosts equal `simulate` too; paced runs across hosts
//! behave as paced runs on one host. `bench --hosts 2` starts its own daemons and leaves
//! none. Faults: a robot at a cut crashing under `hold` and `bridge` records what the
//! in-process simulator records with the same faults. Losses: a host SIGKILLed mid-run
//! aborts the run under `abort` (exit 3, naming it, what was recorded kept) and is held
//! as a block under `hold`; an orchestrator SIGKILLed mid-run makes every host stop its
//! robots and serve the next run. Post-arrival feedback, a scenario's `[hosts]` table
//! and `experiment` across hosts.

mod support;

use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use support::{
    all_gone_within, children_of, processes_with, scratch, shm_files_with, watchdog, wavechain, wavechain_exe,
};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

fn ep(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// The mutual-TLS endpoint of a local port.
fn tls_ep(port: u16) -> String {
    format!("tls/127.0.0.1:{port}")
}

/// A deployment's keys, made by `wavechain keys init DIR --hosts h0,h1,...` itself.
struct Keys {
    dir: std::path::PathBuf,
}

impl Keys {
    fn init(dir: &Path, n_hosts: usize) -> Keys {
        let names: Vec<String> = (0..n_hosts).map(|i| format!("h{i}")).collect();
        let (dir_s, names_s) = (dir.display().to_string(), names.join(","));
        let o = wavechain(&["keys", "init", &dir_s, "--hosts", &names_s]);
        assert!(o.status.success(), "keys init: {}", stderr(&o));
        Keys { dir: dir.to_path_buf() }
    }

    /// Host `i`'s bundle (its name is `h<i>`).
    fn host(&self, i: usize) -> String {
        self.dir.join(format!("host-h{i}")).display().to_string()
    }

    fn orchestrator(&self) -> String {
        self.dir.join("orchestrator").display().to_string()
    }
}

/// The orchestrator's bundle of the keys a test made in `dir/keys`.
fn orchestrator_keys(dir: &Path) -> String {
    dir.join("keys").join("orchestrator").display().to_string()
}

/// A running `wavechain host`, stopped (SIGTERM, then SIGKILL) and reaped on drop.
struct Host {
    child: Child,
    port: u16,
}

impl Host {
    fn start(port: u16, extra: &[&str]) -> Host {
        Host::start_with(port, &["--listen", &ep(port)], extra)
    }

    /// Listening on `tls/127.0.0.1:PORT` with the bundle `keys`.
    fn start_tls(port: u16, keys: &str, extra: &[&str]) -> Host {
        Host::start_with(port, &["--listen", &tls_ep(port), "--keys", keys], extra)
    }

    fn start_with(port: u16, listen: &[&str], extra: &[&str]) -> Host {
        let child = Command::new(wavechain_exe())
            .arg("host")
            .args(listen)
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
        support::stop_child(&mut self.child)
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

        // A host that runs at most 5 robots refuses a slice of 10 before it parses or
        // plans anything, naming its limit, and starts none; a slice it can take runs.
        let pe = free_port();
        let mut e_host = Host::start(pe, &["--connect", &ep(pa), "--max-robots", "5"]);
        let e = refused(&[ep(pa), ep(pe)], &[], &out);
        assert!(e.contains("for 10 robots") && e.contains("at most 5 (--max-robots)"), "{e}");
        assert!(children_of(e_host.child.id()).is_empty(), "robots started on a refusing host");
        let out_s = out.to_string_lossy().into_owned();
        let hosts_ae = format!("{},{}", ep(pa), ep(pe));
        let o = wavechain(&[
            "run",
            "--preset",
            "line",
            "--agents",
            "20",
            "--slices",
            "15,5",
            "--no-mcap",
            "--hosts",
            &hosts_ae,
            "--out",
            &out_s,
        ]);
        assert!(o.status.success(), "a slice within the limit runs: {}", stderr(&o));
        let _ = std::fs::remove_dir_all(&out);

        // A port in use: the daemon refuses to start, naming it.
        let held = TcpListener::bind("127.0.0.1:0").expect("bind");
        let busy = held.local_addr().expect("addr").port();
        let o = wavechain(&["host", "--listen", &ep(busy)]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(&ep(busy)) && stderr(&o).contains("cannot listen"), "{}", stderr(&o));
        drop(held);

        // Daemons stop cleanly on SIGTERM and leave no listening socket.
        for h in [&mut a, &mut b, &mut c, &mut d, &mut e_host] {
            let s = h.stop();
            assert!(s.success(), "host on {} exited with {s}", h.port);
            TcpListener::bind(("127.0.0.1", h.port)).unwrap_or_else(|e| panic!("port {} still taken: {e}", h.port));
        }
        let _ = std::fs::remove_dir_all(&dir);
    });
}

/// Without keys, plain TCP is for loopback only: a host listening on a wider address, or
/// a run to a host there, is refused (exit 2) naming `--keys` and the opt-out; a private
/// key that group or others may read is refused naming the file and its mode; and a
/// `tls/` endpoint needs keys.
#[test]
fn plain_tcp_beyond_loopback_and_readable_keys_are_refused() {
    watchdog(120, "refusals", || {
        let dir = scratch("hosts-refusals");
        let port = free_port();
        let wide = format!("tcp/0.0.0.0:{port}");
        let o = wavechain(&["host", "--listen", &wide]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(e.contains(&wide) && e.contains("--keys") && e.contains("--insecure-plain-tcp"), "{e}");
        let out = dir.join("run");
        let e = refused(std::slice::from_ref(&wide), &[], &out);
        assert!(e.contains(&wide) && e.contains("--keys") && e.contains("--insecure-plain-tcp"), "{e}");
        let e = refused(&[tls_ep(port)], &[], &out);
        assert!(e.contains("needs --keys"), "{e}");

        let keys = Keys::init(&dir.join("keys"), 1);
        // `keys init` made every private key 0600.
        for key in [
            dir.join("keys/ca.key"),
            dir.join("keys/orchestrator/orchestrator.key"),
            dir.join("keys/host-h0/host-h0.key"),
        ] {
            let mode =
                std::fs::metadata(&key).map(|m| std::os::unix::fs::PermissionsExt::mode(&m.permissions()) & 0o777);
            assert_eq!(mode.ok(), Some(0o600), "{}", key.display());
        }
        let key = dir.join("keys/host-h0/host-h0.key");
        std::fs::set_permissions(&key, std::os::unix::fs::PermissionsExt::from_mode(0o644)).expect("chmod");
        let o = wavechain(&["host", "--keys", &keys.host(0), "--listen", &tls_ep(port)]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(e.contains(&key.display().to_string()) && e.contains("0644"), "{e}");
        assert!(TcpListener::bind(("127.0.0.1", port)).is_ok(), "the refused host listened");
        // The orchestrator's key likewise.
        let okey = dir.join("keys/orchestrator/orchestrator.key");
        std::fs::set_permissions(&okey, std::os::unix::fs::PermissionsExt::from_mode(0o640)).expect("chmod");
        let e = refused(&[tls_ep(port)], &["--keys", &keys.orchestrator()], &out);
        assert!(e.contains(&okey.display().to_string()) && e.contains("0640"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    });
}

/// The independent zenoh peer (`tests/process/zenoh_outsider.py`, zenoh's own Python
/// binding) knocking on `endpoint` as `tls` says, for `secs` seconds, in the background.
fn outsider(endpoint: &str, host: &str, secs: f64, tls: &[String], spam: bool) -> Child {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/process/zenoh_outsider.py");
    let mut c = Command::new("python3");
    c.arg(&script).args([endpoint, host, &secs.to_string()]).args(tls);
    if spam {
        c.arg("--spam");
    }
    c.env("RUST_LOG", "error").stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    c.spawn().unwrap_or_else(|e| {
        panic!("python3 {}: {e} (the TLS tests need python3 and eclipse-zenoh; .ci/run installs it)", script.display())
    })
}

/// What the outsider saw (`replies`, `ok_replies`, `alive`); it must end within 60 s
/// of its own deadline (else it is killed and the test fails).
fn outsider_saw(mut child: Child, secs: f64) -> serde_json::Value {
    let until = Instant::now() + Duration::from_secs_f64(secs + 60.0);
    while child.try_wait().expect("wait").is_none() {
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the zenoh outsider did not end within {secs} s + 60 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = child.wait_with_output().expect("outsider output");
    assert!(o.status.success(), "the zenoh outsider failed ({}): {}", o.status, stderr(&o));
    let line = String::from_utf8_lossy(&o.stdout).lines().last().unwrap_or_default().to_string();
    serde_json::from_str(&line).unwrap_or_else(|e| panic!("outsider said {line:?}: {e}; {}", stderr(&o)))
}

/// Hosts over mutual TLS, and a zenoh peer that is not of the deployment: with plain TCP,
/// with TLS but no certificate, and with a certificate of another CA (`keys init` in
/// another directory), it gets no reply from a host's control key and starts no robot,
/// and while it publishes garbage on the run's keys the run beside it records
/// `simulate`'s bytes. The same client with the orchestrator's certificate does get
/// replies (the check is not vacuous); with a host's certificate (signed by the CA, not
/// the orchestrator's identity) it connects (it sees the hosts' liveliness tokens) but
/// the host's access control answers none of its queries.
#[test]
fn outsiders_get_no_reply_and_change_nothing_and_only_the_orchestrator_may_command() {
    watchdog(600, "outsiders", || {
        let chain = HostChain::start("hosts-outsider", 2);
        let dir = chain.dir.clone();
        let ep0 = chain.endpoints()[0].clone();
        let bundle = |d: &Path, id: &str| -> Vec<String> {
            let b = d.join(id);
            vec![
                "--ca".into(),
                dir.join("keys/ca.crt").display().to_string(),
                "--cert".into(),
                b.join(format!("{id}.crt")).display().to_string(),
                "--key".into(),
                b.join(format!("{id}.key")).display().to_string(),
            ]
        };
        let other = dir.join("other-keys");
        Keys::init(&other, 1);
        let ca_only = vec!["--ca".to_string(), dir.join("keys/ca.crt").display().to_string()];
        let knock = |secs: f64| {
            vec![
                ("plain TCP", outsider(&ep0.replace("tls/", "tcp/"), "h0", secs, &[], true)),
                ("TLS without a certificate", outsider(&ep0, "h0", secs, &ca_only, true)),
                ("another CA's certificate", outsider(&ep0, "h0", secs, &bundle(&other, "orchestrator"), true)),
            ]
        };
        // Alone with the hosts: nothing answers, nothing starts.
        for (who, child) in knock(3.0) {
            let saw = outsider_saw(child, 3.0);
            assert_eq!(saw["replies"], 0, "{who}: {saw}");
            assert_eq!(saw["alive"], 0, "{who}: it connected: {saw}");
        }
        for h in &chain.hosts {
            assert!(children_of(h.child.id()).is_empty(), "an outsider started robots on host {}", h.port);
        }
        // Beside a run, publishing garbage on its keys all along: the run is simulate's.
        let spam = knock(20.0);
        run_is_simulate("beside outsiders", &dir, &chain.endpoints(), &["--preset", "line", "--agents", "20"], None);
        for (who, child) in spam {
            let saw = outsider_saw(child, 20.0);
            assert_eq!(saw["replies"], 0, "{who}: {saw}");
        }
        // Not vacuous: the deployment's orchestrator certificate gets the host's replies.
        let saw = outsider_saw(outsider(&ep0, "h0", 0.0, &bundle(&dir.join("keys"), "orchestrator"), false), 0.0);
        assert!(saw["replies"].as_u64().is_some_and(|n| n >= 1), "the orchestrator's certificate: {saw}");
        assert!(saw["alive"].as_u64().is_some_and(|n| n >= 1), "{saw}");
        // A host's certificate: connected, but only the orchestrator may query a host.
        let saw = outsider_saw(outsider(&ep0, "h0", 2.0, &bundle(&dir.join("keys"), "host-h1"), false), 2.0);
        assert!(saw["alive"].as_u64().is_some_and(|n| n >= 1), "a host's certificate connects: {saw}");
        assert_eq!(saw["replies"], 0, "a host's certificate may not query a host: {saw}");
        for h in &chain.hosts {
            assert!(children_of(h.child.id()).is_empty(), "robots left on host {}", h.port);
        }
        chain.finish("outsiders");
    });
}

/// Iceoryx2 files and boards a daemon's runs left (its domains are tagged with its pid).
fn leftovers(daemon: u32, work_dir: &Path) -> Vec<String> {
    let mut left = shm_files_with(&format!("wcrun-{daemon}-"));
    left.extend(wavechain::runtime::board_files(work_dir, "").into_iter().map(|p| p.display().to_string()));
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
    let chain = HostChain::start(tag, n_hosts);
    run_is_simulate(tag, &chain.dir, &chain.endpoints(), overrides, slices);
    chain.finish(tag);
}

/// `n` host daemons on free ports of 127.0.0.1 for one test, each connected to the
/// previous one, each with its own board directory in the test's scratch directory.
struct HostChain {
    dir: std::path::PathBuf,
    work: Vec<std::path::PathBuf>,
    hosts: Vec<Host>,
}

impl HostChain {
    fn start(tag: &str, n: usize) -> HostChain {
        let dir = scratch(tag);
        let ports: Vec<u16> = (0..n).map(|_| free_port()).collect();
        let work: Vec<std::path::PathBuf> = (0..n).map(|i| dir.join(format!("host{i}"))).collect();
        let hosts = start_chain_of_hosts(&dir, &ports, &work);
        HostChain { dir, work, hosts }
    }

    fn endpoints(&self) -> Vec<String> {
        self.hosts.iter().map(|h| tls_ep(h.port)).collect()
    }

    /// No host has a robot, a shared-memory file or a board of a run left.
    fn assert_clean(&self) {
        for (h, w) in self.hosts.iter().zip(&self.work) {
            assert_clean(h.child.id(), w);
        }
    }

    /// Every host is clean, then stopped: it exits 0 and frees its port; the scratch
    /// directory goes.
    fn finish(mut self, tag: &str) {
        self.assert_clean();
        for h in &mut self.hosts {
            let s = h.stop();
            assert!(s.success(), "{tag}: host on {} exited with {s}", h.port);
            TcpListener::bind(("127.0.0.1", h.port))
                .unwrap_or_else(|e| panic!("{tag}: port {} still taken: {e}", h.port));
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Host daemons `h0`, `h1`, ... on these ports of 127.0.0.1, over mutual TLS with keys
/// made in `dir/keys`, each connected to the previous one, each with its own board
/// directory.
fn start_chain_of_hosts(dir: &Path, ports: &[u16], work: &[std::path::PathBuf]) -> Vec<Host> {
    let keys = Keys::init(&dir.join("keys"), ports.len());
    let mut hosts = Vec::new();
    for i in 0..ports.len() {
        std::fs::create_dir_all(&work[i]).expect("work dir");
        let mut extra = vec!["--board-dir".to_string(), work[i].display().to_string()];
        if i > 0 {
            extra.extend(["--connect".to_string(), tls_ep(ports[i - 1])]);
        }
        let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        hosts.push(Host::start_tls(ports[i], &keys.host(i), &extra));
    }
    hosts
}

/// `simulate` (into `dir/sim`) and `run --hosts endpoints --keys dir/keys/orchestrator`
/// (into `dir/run`) of the same scenario; asserts that the run across hosts records what
/// `simulate` records.
fn run_is_simulate(tag: &str, dir: &Path, endpoints: &[String], overrides: &[&str], slices: Option<&str>) {
    let n_hosts = endpoints.len();
    let (sim, run) = (dir.join("sim"), dir.join("run"));
    let mut common: Vec<&str> = overrides.to_vec();
    common.push("--no-mcap");
    let mut args = vec!["simulate"];
    args.extend_from_slice(&common);
    let sim_s = sim.display().to_string();
    args.extend(["--out", &sim_s]);
    let o = wavechain(&args);
    assert!(o.status.success(), "{tag}: simulate: {}", stderr(&o));

    let endpoints = endpoints.join(",");
    let (run_s, keys) = (run.display().to_string(), orchestrator_keys(dir));
    let mut args = vec!["run"];
    args.extend_from_slice(&common);
    args.extend(["--hosts", &endpoints, "--keys", &keys, "--out", &run_s]);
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
        // Every cut of the slice reports its robot's per-step wait, measured every step.
        let (first, last) = (h["first"].as_u64().expect("first"), h["last"].as_u64().expect("last"));
        let cuts = usize::from(first > 0) + usize::from(last + 1 < n);
        let links = h["links"].as_array().unwrap_or_else(|| panic!("{tag}: no links: {h}"));
        assert_eq!(links.len(), cuts, "{tag}: one link per cut: {h}");
        for l in links {
            let f = |k: &str| l[k].as_f64().unwrap_or_else(|| panic!("{tag}: link without {k}: {l}"));
            let (median, p99, max) = (f("median_us"), f("p99_us"), f("max_us"));
            assert!(median.is_finite() && p99.is_finite() && max.is_finite(), "{tag}: {l}");
            assert!(0.0 <= median && median <= p99 && p99 <= max, "{tag}: median <= p99 <= max: {l}");
            assert!(l["samples"].as_u64().is_some_and(|s| s > 0), "{tag}: no samples: {l}");
            let to = l["to"].as_u64().expect("to");
            assert!(to == first || to == last, "{tag}: the link's robot is a cut robot of the slice: {l}");
        }
    }
    assert_eq!(next, n, "{tag}: the slices cover the chain");
}

#[test]
fn two_hosts_record_what_simulate_records_one_sided() {
    watchdog(600, "2 hosts, one-sided", || {
        across_hosts_is_simulate("hosts2-one", 2, &["--preset", "line", "--agents", "40"], None);
        // Post-arrival feedback: damping and the absorbing leader across the cut.
        across_hosts_is_simulate(
            "hosts2-feedback",
            2,
            &[
                "--preset",
                "circle",
                "--agents",
                "30",
                "--post-arrival.damping",
                "0.02",
                "--post-arrival.damping-substeps",
                "1",
                "--post-arrival.absorbing-leader",
                "true",
            ],
            None,
        );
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

/// The scenario of `overrides` with `--fault` specs, as the CLI would load it.
fn setup_of(overrides: &[(&str, &str)], faults: &[&str]) -> wavechain::Setup {
    let mut o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    for f in faults {
        let table = wavechain_config::fault_flag_to_toml(f).unwrap_or_else(|e| panic!("{f}: {e}"));
        o.push(("fault[]".into(), table));
    }
    let source = wavechain_config::Source { preset: Some("circle".into()), file: None, overrides: o };
    wavechain::Setup::new(wavechain_config::load(&source).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// `run --hosts` of a 30-robot circle (slices 0..=14 and 15..=29) with `policy` and the
/// crash `fault`; asserts that it records what the in-process simulator records with the
/// same step-exact faults, bit for bit, that the lost robot is reported as on one host,
/// and returns faults.json.
fn crash_at_cut_is_simulate(tag: &str, dir: &Path, endpoints: &str, policy: &str, fault: &str) -> serde_json::Value {
    let out = dir.join(tag);
    let out_s = out.display().to_string();
    let args =
        ["run", "--preset", "circle", "--agents", "30", "--on-neighbor-loss", policy, "--fault", fault, "--no-mcap"];
    let keys = orchestrator_keys(dir);
    let o = wavechain(&[&args[..], &["--hosts", endpoints, "--keys", &keys, "--out", &out_s]].concat());
    assert!(o.status.success(), "{tag}: run --hosts: {}", stderr(&o));
    let setup = setup_of(&[("agents", "30"), ("on_neighbor_loss", policy)], &[fault]);
    let sim = wavechain::sim::simulate_with_faults(&setup, &wavechain::faults::records(&setup.scenario), &mut |_| {});
    assert_eq!(sim.steps_done, setup.steps, "{tag}: the simulation did not complete");
    let (_, run) =
        wavechain::record::Recording::read_npy(&out.join("trajectory.npy")).unwrap_or_else(|e| panic!("{tag}: {e}"));
    let expected: Vec<f64> = sim.recording.positions.iter().flatten().copied().collect();
    assert_eq!(run.len(), expected.len(), "{tag}: frames");
    if let Some(i) = run.iter().zip(&expected).position(|(x, y)| x.to_bits() != y.to_bits()) {
        let (f, j) = (i / 3 / setup.n_agents, i / 3 % setup.n_agents);
        panic!("{tag}: frame {f} robot {j}: run {} simulate {}", run[i], expected[i]);
    }
    let read = |f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(f)).unwrap_or_else(|e| panic!("{tag}: {f}: {e}")))
            .unwrap_or_else(|e| panic!("{tag}: {f}: {e}"))
    };
    let (summary, faults) = (read("summary.json"), read("faults.json"));
    assert_eq!(summary["faults"]["lost"], serde_json::json!(sim.lost), "{tag}: {summary}");
    assert_eq!(summary["steps_done"], summary["steps"], "{tag}: the rest of the chain ran to the end");
    let reference = wavechain::summary::Summary::new(
        "run",
        &setup,
        &sim.metrics,
        setup.steps,
        wavechain::summary::PerfSummary::default(),
    );
    let reference = serde_json::to_value(&reference).expect("summary as json");
    assert_eq!(summary["error"], reference["error"], "{tag}: error figures");
    // The neighbours across the cut counted the steps they held the lost robot.
    let stale: u64 = sim.counters.iter().map(|c| c.stale).sum();
    assert_eq!(faults["counters"]["stale"].as_u64(), Some(stale), "{tag}: {faults}");
    faults
}

#[test]
fn a_robot_at_a_cut_crashing_is_held_or_bridged_as_on_one_host() {
    watchdog(600, "crash at a cut", || {
        let chain = HostChain::start("hosts-crash", 2);
        let (dir, endpoints) = (&chain.dir, chain.endpoints().join(","));
        // Robot 14 is the left host's last, 15 the right host's first.
        let f = crash_at_cut_is_simulate("hold-14", dir, &endpoints, "hold", "crash:agent=14,at_step=150");
        assert_eq!(f["detections"][0]["agent"], 14, "{f}");
        assert_eq!(f["detections"][0]["last_published_step"], 150, "{f}");
        let f = crash_at_cut_is_simulate("bridge-14", dir, &endpoints, "bridge", "crash:agent=14,at_step=150");
        assert!(f["detections"][0]["how"].as_str().unwrap_or("").contains("bridged 13 <-> 15"), "{f}");
        let f = crash_at_cut_is_simulate("bridge-15", dir, &endpoints, "bridge", "crash:agent=15,at_step=90");
        assert!(f["detections"][0]["how"].as_str().unwrap_or("").contains("bridged 14 <-> 16"), "{f}");
        // A loss next to a cut: bridged inside the left slice, beside its relay.
        crash_at_cut_is_simulate("bridge-13", dir, &endpoints, "bridge", "crash:agent=13,at_step=120");
        chain.finish("crash at a cut");
    });
}

/// A scenario's `[hosts]` table runs it across hosts without a flag; `experiment` then
/// runs every run of a sweep across them (here: a crash at either side of the cut);
/// a `[hosts]` table that does not fit the chain is refused naming its file, line and key.
#[test]
fn a_hosts_table_runs_a_scenario_and_a_sweep_across_hosts() {
    watchdog(600, "hosts table and experiment", || {
        let hosts = HostChain::start("hosts-table", 2);
        let (dir, endpoints) = (hosts.dir.clone(), hosts.endpoints());
        let chain = dir.join("chain.toml");
        // The orchestrator's keys from the table too (`hosts.keys`).
        let table = format!(
            "agents = 30\n[hosts]\nendpoints = [\"{}\", \"{}\"]\nslices = [14, 16]\nkeys = {:?}\n",
            endpoints[0],
            endpoints[1],
            orchestrator_keys(&dir)
        );
        std::fs::write(&chain, &table).expect("scenario");
        let out = dir.join("run");
        let (chain_s, out_s) = (chain.display().to_string(), out.display().to_string());
        let o = wavechain(&["run", &chain_s, "--no-mcap", "--out", &out_s]);
        assert!(o.status.success(), "run with a [hosts] table: {}", stderr(&o));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary")).expect("json");
        let slices: Vec<(u64, u64)> = s["hosts"]
            .as_array()
            .map(|hs| {
                hs.iter().map(|h| (h["first"].as_u64().unwrap_or(99), h["last"].as_u64().unwrap_or(99))).collect()
            })
            .unwrap_or_default();
        assert_eq!(slices, vec![(0, 13), (14, 29)], "the table's slices: {s}");

        let sweep = dir.join("sweep.toml");
        std::fs::write(
            &sweep,
            "scenario = \"chain.toml\"\nset = { on_neighbor_loss = \"hold\" }\nfault = \"crash:at_step=100\"\n[vary]\n\"fault.agent\" = [13, 14]\n",
        )
        .expect("sweep");
        let exp = dir.join("exp");
        let (sweep_s, exp_s) = (sweep.display().to_string(), exp.display().to_string());
        let o = wavechain(&["experiment", &sweep_s, "--out", &exp_s]);
        assert!(o.status.success(), "experiment across hosts: {}", stderr(&o));
        let csv = std::fs::read_to_string(exp.join("experiment.csv")).expect("experiment.csv");
        let rows: Vec<&str> = csv.lines().skip(1).collect();
        assert_eq!(rows.len(), 2, "{csv}");
        for (row, lost) in rows.iter().zip(["13", "14"]) {
            let cells: Vec<&str> = row.split(',').collect();
            assert!(cells.contains(&"ok") && cells.contains(&lost), "a row per crash, held: {row}");
        }
        for i in 0..2 {
            let run = exp.join("runs").join(format!("{i:03}")).join("summary.json");
            let s: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&run).expect("summary")).expect("json");
            assert_eq!(s["hosts"].as_array().map(Vec::len), Some(2), "run {i} across both hosts: {s}");
        }

        // A table that does not fit: refused before anything runs, with file, line and key.
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, table.replace("slices = [14, 16]", "slices = [14, 15]")).expect("bad scenario");
        let bad_out = dir.join("bad-run");
        let (bad_s, bad_out_s) = (bad.display().to_string(), bad_out.display().to_string());
        let o = wavechain(&["run", &bad_s, "--out", &bad_out_s]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(e.contains("bad.toml") && e.contains(":4") && e.contains("hosts.slices") && e.contains("29"), "{e}");
        assert!(!bad_out.exists(), "written on bad input");
        hosts.finish("hosts table");
    });
}

/// `[[legs]]` across hosts: at each hand-over the orchestrator pauses every slice,
/// gathers the chain's states from the hosts, re-plans, and the leaders' hosts rewrite
/// their replay; the trajectory and the plan are `simulate`'s byte for byte (both
/// methods, the leaders on different hosts).
#[test]
fn two_hosts_run_a_reformation_as_simulate_does() {
    watchdog(600, "2 hosts, legs", || {
        let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/reformation.toml");
        let example = example.display().to_string();
        across_hosts_is_simulate("hosts2-legs-one", 2, &[&example, "--agents", "20"], Some("7,13"));
        across_hosts_is_simulate("hosts2-legs-two", 2, &[&example, "--agents", "24", "--method", "two-sided"], None);
    });
}

/// Paced runs across hosts: each host paces its slice from its own release, lockstep
/// across the cut keeps them together. As on one host (`tests/process/runtime.rs`): slow
/// pacing cannot end before duration / factor, uses no stale sample and gives the
/// lockstep trajectory bit for bit; absurdly fast pacing uses stale samples.
#[test]
fn two_hosts_pace_their_slices_and_slow_pacing_reproduces_lockstep() {
    watchdog(300, "2 hosts, paced", || {
        let chain = HostChain::start("hosts2-paced", 2);
        let (dir, endpoints) = (chain.dir.clone(), chain.endpoints());
        let (duration, factor) = (1.0, 0.25);
        let slow =
            ["--preset", "circle", "--agents", "10", "--duration-secs", "1", "--runtime.real-time-factor", "0.25"];
        run_is_simulate("paced across hosts", &dir, &endpoints, &slow, Some("4,6"));
        let summary = |run: &Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).expect("summary")).expect("json")
        };
        let s = summary(&dir.join("run"));
        for h in s["hosts"].as_array().expect("hosts") {
            let wall = h["wall_secs"].as_f64().expect("wall_secs");
            assert!(wall >= 0.95 * duration / factor, "a paced slice took only {wall} s: {h}");
        }
        assert_eq!(s["perf"]["stale_samples"].as_u64(), Some(0), "stale samples under slow pacing: {}", s["perf"]);
        chain.assert_clean();

        // Absurdly fast pacing: every deadline has passed, robots use what they have.
        let fast = dir.join("fast");
        let (hosts_s, fast_s) = (endpoints.join(","), fast.display().to_string());
        let args = ["run", "--preset", "circle", "--agents", "10", "--runtime.real-time-factor", "1e6", "--no-mcap"];
        let keys = orchestrator_keys(&dir);
        let o = wavechain(&[&args[..], &["--hosts", &hosts_s, "--keys", &keys, "--out", &fast_s]].concat());
        assert!(o.status.success(), "fast paced run across hosts: {}", stderr(&o));
        let stale = summary(&fast)["perf"]["stale_samples"].as_u64();
        assert!(stale.is_some_and(|v| v > 0), "no stale samples at a real-time factor of 1e6: {stale:?}");
        chain.finish("paced");
    });
}

/// A `wavechain run --hosts ...` in the background, its stderr collected as it comes.
struct Orchestrator {
    child: Child,
    err: Arc<Mutex<String>>,
}

impl Orchestrator {
    fn start(args: &[&str]) -> Orchestrator {
        let mut child = Command::new(wavechain_exe())
            .args(args)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn wavechain run");
        let err = Arc::new(Mutex::new(String::new()));
        let (pipe, sink) = (child.stderr.take().expect("stderr"), err.clone());
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                if let Ok(mut e) = sink.lock() {
                    e.push_str(&line);
                    e.push('\n');
                }
            }
        });
        Orchestrator { child, err }
    }

    fn stderr(&self) -> String {
        self.err.lock().map(|e| e.clone()).unwrap_or_default()
    }

    /// Waits (bounded) until every host reported its slice's robots connected (the
    /// orchestrator then releases step 0), then `settle` more: the run is under way.
    fn wait_under_way(&mut self, n_hosts: usize, settle: Duration) {
        let until = Instant::now() + Duration::from_secs(120);
        while self.stderr().matches("robots connected").count() < n_hosts {
            if let Ok(Some(s)) = self.child.try_wait() {
                panic!("the run ended ({s}) before it was under way: {}", self.stderr());
            }
            assert!(Instant::now() < until, "the run never got under way: {}", self.stderr());
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(settle);
        if let Ok(Some(s)) = self.child.try_wait() {
            panic!("the run ended ({s}) before the test could interfere: {}", self.stderr());
        }
    }

    /// Its exit status if it exits within `within`.
    fn exit_within(&mut self, within: Duration) -> Option<std::process::ExitStatus> {
        let until = Instant::now() + within;
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            if Instant::now() >= until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Orchestrator {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A run long enough to be interfered with: 40 robots for 40 simulated seconds (several
/// thousand steps, tens of seconds of wall time on 2 cores).
fn long_run_args<'a>(hosts: &'a str, keys: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "run",
        "--preset",
        "line",
        "--agents",
        "40",
        "--duration-secs",
        "40",
        "--no-mcap",
        "--hosts",
        hosts,
        "--keys",
        keys,
        "--out",
        out,
    ]
}

/// The default `runtime.step_deadline_secs`, plus the orchestrator's control timeout: the
/// longest a lost host may go unnoticed (the vanished token is normally seen at once).
const LOSS_NOTICED_WITHIN: Duration = Duration::from_secs(5 + 10 + 10);

/// Two hosts run the long run (with `extra` flags); the right one's daemon is SIGKILLed
/// once it is under way. Returns the orchestrator's exit status and stderr and the run
/// directory's path, after checking that no robot, file or board of the run remains on
/// either host; `within`: how long the orchestrator may take to end after the kill.
fn kill_a_host_mid_run(tag: &str, extra: &[&str], within: Duration) -> (std::process::ExitStatus, String, TestDir) {
    let dir = scratch(tag);
    let ports = [free_port(), free_port()];
    let work = [dir.join("host0"), dir.join("host1")];
    let mut hosts = start_chain_of_hosts(&dir, &ports, &work);
    let endpoints = format!("{},{}", tls_ep(ports[0]), tls_ep(ports[1]));
    let out = dir.join("run");
    let (out_s, keys) = (out.display().to_string(), orchestrator_keys(&dir));
    let mut orch = Orchestrator::start(&[&long_run_args(&endpoints, &keys, &out_s)[..], extra].concat());
    orch.wait_under_way(2, Duration::from_millis(1500));

    let (a, b) = (hosts[0].child.id(), hosts[1].child.id());
    let mut robots = children_of(a);
    let robots_b = children_of(b);
    assert_eq!((robots.len(), robots_b.len()), (20, 20), "{tag}: robots per host");
    robots.extend(&robots_b);
    let _ = hosts[1].child.kill();
    let _ = hosts[1].child.wait();
    let killed = Instant::now();

    let status = orch.exit_within(within).unwrap_or_else(|| {
        panic!("{tag}: the orchestrator did not end within {within:?} of losing a host: {}", orch.stderr())
    });
    let e = orch.stderr();
    eprintln!("{tag}: orchestrator ended {:.2} s after the kill", killed.elapsed().as_secs_f64());
    // The host's name is its certificate's.
    let named = "host h1 (robots 20..=39)";
    assert!(e.contains(named) && e.contains("lost"), "{tag}: stderr names the lost host and its slice: {e}");

    // The survivor's robots are stopped by their daemon (or finished); the killed daemon's
    // robots are orphans: they see their parent gone (parent-death signal, parent check),
    // stop, and the last one out removes the run's domain files and board.
    if let Err(left) = all_gone_within(&robots, 30.0) {
        panic!("{tag}: robots {left:?} outlived the run");
    }
    let until = Instant::now() + Duration::from_secs(30);
    while !leftovers(b, &work[1]).is_empty() {
        assert!(Instant::now() < until, "{tag}: the killed host's run left {:?}", leftovers(b, &work[1]));
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_clean(a, &work[0]);
    let s = hosts[0].stop();
    assert!(s.success(), "{tag}: the surviving host exited with {s}");
    (status, e, TestDir { dir, out })
}

/// A test's scratch directory (removed on drop) and the run directory in it.
struct TestDir {
    dir: std::path::PathBuf,
    out: std::path::PathBuf,
}

impl TestDir {
    fn json(&self, f: &str) -> serde_json::Value {
        let text = std::fs::read_to_string(self.out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{f}: {e}"))
    }

    /// Per frame, every robot's position (from trajectory.npy).
    fn frames(&self, n: usize) -> Vec<Vec<[f64; 3]>> {
        let (_, flat) =
            wavechain::record::Recording::read_npy(&self.out.join("trajectory.npy")).unwrap_or_else(|e| panic!("{e}"));
        flat.chunks(3 * n).map(|f| f.chunks(3).map(|p| [p[0], p[1], p[2]]).collect()).collect()
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

#[test]
fn a_host_killed_mid_run_aborts_the_run_and_keeps_what_was_recorded() {
    watchdog(300, "host killed mid-run", || {
        let (status, e, run) = kill_a_host_mid_run("hosts-killed", &[], LOSS_NOTICED_WITHIN);
        assert_eq!(status.code(), Some(3), "a lost host aborts the run (exit 3): {e}");
        // What was recorded up to the loss is kept, as on one host.
        let s = run.json("summary.json");
        let (done, steps) = (s["steps_done"].as_u64().unwrap_or(0), s["steps"].as_u64().unwrap_or(0));
        assert!(0 < done && done < steps, "steps done {done} of {steps}: {s}");
        assert!(s["hosts"][1]["lost"].is_null(), "lost under abort is an error, not a held block: {s}");
        let frames = run.frames(40);
        assert!(frames.len() > 1, "frames recorded before the loss: {}", frames.len());
        assert!(!run.out.join("final_state.bin").exists(), "a final state of an unfinished run");
    });
}

#[test]
fn a_host_killed_mid_run_under_hold_is_held_as_a_block_and_the_chain_runs_on() {
    watchdog(300, "host killed, hold", || {
        let (status, e, run) =
            kill_a_host_mid_run("hosts-killed-hold", &["--on-neighbor-loss", "hold"], Duration::from_secs(240));
        assert_eq!(status.code(), Some(0), "the rest of the chain runs to the end: {e}");
        assert!(e.contains("held as a block"), "{e}");
        let s = run.json("summary.json");
        assert_eq!(s["steps_done"], s["steps"], "{s}");
        let lost: Vec<u64> = (20..40).collect();
        assert_eq!(s["faults"]["lost"], serde_json::json!(lost), "the whole slice is lost: {s}");
        assert!(s["hosts"][1]["lost"].as_str().is_some_and(|l| l.contains("its daemon")), "{s}");
        let f = run.json("faults.json");
        assert_eq!(f["detections"].as_array().map(Vec::len), Some(20), "one detection per robot: {f}");
        // Every frame is there; the lost block stands still from some frame on, while the
        // surviving slice keeps moving to the end, its cut robot holding its neighbour.
        let frames = run.frames(40);
        let last = frames.len() - 1;
        let still_from = (0..=last).rev().take_while(|&f| frames[f][20..] == frames[last][20..]).last().unwrap_or(last);
        assert!(still_from > 0 && still_from < last, "the block is held from frame {still_from} of {last}");
        assert_ne!(frames[still_from][..20], frames[last][..20], "the survivors ran on after the loss");
    });
}

#[test]
fn an_orchestrator_killed_mid_run_stops_every_hosts_robots_and_the_hosts_serve_on() {
    watchdog(300, "orchestrator killed mid-run", || {
        let mut chain = HostChain::start("hosts-orch-killed", 2);
        let (dir, endpoints) = (chain.dir.clone(), chain.endpoints());
        let out = dir.join("killed");
        let (out_s, keys) = (out.display().to_string(), orchestrator_keys(&dir));
        let mut orch = Orchestrator::start(&long_run_args(&endpoints.join(","), &keys, &out_s));
        orch.wait_under_way(2, Duration::from_millis(1500));

        let daemons: Vec<u32> = chain.hosts.iter().map(|h| h.child.id()).collect();
        let robots: Vec<u32> = daemons.iter().flat_map(|d| children_of(*d)).collect();
        assert_eq!(robots.len(), 40, "robots of both hosts");
        let _ = orch.child.kill();
        let _ = orch.child.wait();
        let killed = Instant::now();

        // Each daemon sees the orchestrator's run token vanish and stops its slice.
        if let Err(left) = all_gone_within(&robots, 10.0) {
            panic!("robots {left:?} outlived their orchestrator by 10 s");
        }
        eprintln!("orchestrator lost: every robot gone {:.2} s after the kill", killed.elapsed().as_secs_f64());
        for h in &mut chain.hosts {
            assert!(h.child.try_wait().expect("wait").is_none(), "host on {} died with its orchestrator", h.port);
        }
        chain.assert_clean();
        assert!(!out.exists(), "{} was written by a killed run", out.display());

        // The hosts are free again: the next run uses them and records what simulate does.
        run_is_simulate("after a killed orchestrator", &dir, &endpoints, &["--preset", "line", "--agents", "20"], None);
        chain.finish("after a killed orchestrator");
    });
}

/// Runs `prog args` (a network set-up command), panicking with its stderr if it fails.
fn sh(prog: &str, args: &[&str]) {
    let o = Command::new(prog)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("{prog} {}: {e}", args.join(" ")));
    assert!(o.status.success(), "{prog} {}: {}", args.join(" "), stderr(&o));
}

/// What the namespace test needs, or why it cannot run here. Not a skip: a test that
/// silently passes where it cannot run would claim what nobody checked.
fn namespaces_prerequisites() -> Result<(), String> {
    // Safety: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("it must run as root (network namespaces, veth pairs, tmpfs mounts)".into());
    }
    for (prog, arg, pkg) in
        [("ip", "-V", "iproute2"), ("unshare", "--version", "util-linux"), ("nsenter", "--version", "util-linux")]
    {
        let ok =
            Command::new(prog).arg(arg).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
        if !ok {
            return Err(format!("`{prog}` ({pkg}) is not on PATH"));
        }
    }
    Ok(())
}

/// Host daemons, each in its own network namespace and its own mount namespace with a
/// private tmpfs on /dev/shm, and the veth pairs that link them. The namespaces are the
/// daemons' own (`unshare`, no `ip netns add` name), so they end with the daemons' last
/// process, and a veth pair ends with either of its namespaces: nothing outlives the
/// test, even when the watchdog aborts it (it kills the daemons, this process's children).
/// Dropping it kills what still runs and deletes the veths still in this namespace.
struct Namespaced {
    hosts: Vec<Host>,
    veths: Vec<String>,
}

impl Namespaced {
    /// A daemon held before its `exec` (it reads a line first), in fresh namespaces, so
    /// that its links and addresses exist before it listens.
    fn spawn_held(args: &[String]) -> Child {
        let script = "mount -t tmpfs -o mode=1777 tmpfs /dev/shm && mkdir /dev/shm/work && ip link set lo up && read go && exec \"$@\"";
        Command::new("unshare")
            .args(["--net", "--mount", "--propagation", "private", "sh", "-c", script, "sh"])
            .arg(wavechain_exe())
            .arg("host")
            .args(args)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn unshare")
    }

    /// A veth pair `a`-`b`: `a` moved into the namespaces of process `pa` (or left here
    /// if `None`) with address `ip_a`, `b` likewise.
    fn link(&mut self, (a, pa, ip_a): (&str, Option<u32>, &str), (b, pb, ip_b): (&str, Option<u32>, &str)) {
        sh("ip", &["link", "add", a, "type", "veth", "peer", "name", b]);
        self.veths.extend([a.to_string(), b.to_string()]);
        for (dev, pid, ip) in [(a, pa, ip_a), (b, pb, ip_b)] {
            match pid {
                Some(pid) => {
                    let t = pid.to_string();
                    sh("ip", &["link", "set", dev, "netns", &t]);
                    sh("nsenter", &["--target", &t, "--net", "ip", "addr", "add", ip, "dev", dev]);
                    sh("nsenter", &["--target", &t, "--net", "ip", "link", "set", dev, "up"]);
                }
                None => {
                    sh("ip", &["addr", "add", ip, "dev", dev]);
                    sh("ip", &["link", "set", dev, "up"]);
                }
            }
        }
    }

    /// Lets held daemon `i` exec, and waits (bounded) until it listens at `target`.
    fn release(&mut self, i: usize, target: &str) {
        let h = &mut self.hosts[i];
        let mut stdin = h.child.stdin.take().expect("stdin");
        stdin.write_all(b"go\n").expect("release the daemon");
        drop(stdin);
        let target: std::net::SocketAddr = target.parse().expect("addr");
        let until = Instant::now() + Duration::from_secs(60);
        while TcpStream::connect_timeout(&target, Duration::from_millis(500)).is_err() {
            if let Ok(Some(s)) = h.child.try_wait() {
                panic!("host daemon at {target} exited early: {s}");
            }
            assert!(Instant::now() < until, "host daemon at {target} never listened");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Namespaced {
    fn drop(&mut self) {
        self.hosts.clear(); // each is killed and reaped: its namespaces end
        for v in &self.veths {
            let _ = Command::new("ip").args(["link", "del", v]).stdout(Stdio::null()).stderr(Stdio::null()).status();
        }
    }
}

/// Every file (not directory) in the daemon's own /dev/shm, seen from inside its mount
/// namespace.
fn files_in_private_shm(daemon: u32) -> Vec<String> {
    let o = Command::new("nsenter")
        .args(["--target", &daemon.to_string(), "--mount", "find", "/dev/shm", "!", "-type", "d"])
        .stdin(Stdio::null())
        .output()
        .expect("nsenter find");
    assert!(o.status.success(), "looking into host {daemon}'s /dev/shm: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).lines().map(str::to_string).collect()
}

fn same_namespace(pid: u32, kind: &str) -> bool {
    let of = |p: &str| std::fs::read_link(format!("/proc/{p}/ns/{kind}")).unwrap_or_else(|e| panic!("ns of {p}: {e}"));
    of(&pid.to_string()) == of("self")
}

#[test]
fn hosts_in_their_own_network_and_mount_namespaces_record_what_simulate_records() {
    watchdog(300, "hosts in namespaces", || {
        if let Err(why) = namespaces_prerequisites() {
            panic!("this test runs two host daemons in network and mount namespaces of their own; {why}");
        }
        let me = std::process::id();
        // Addresses of our own: 10.(200 + pid % 50).(pid / 50 % 256).0/28, cut into /30s.
        let net = format!("10.{}.{}", 200 + me % 50, (me / 50) % 256);
        let addr = |k: u32| format!("{net}.{k}");
        let port = 7450; // each daemon has a network of its own
                         // Non-loopback addresses: mutual TLS, keys made for this test.
        let endpoint = |k: u32| format!("tls/{}:{port}", addr(k));
        let mut ns = Namespaced { hosts: Vec::new(), veths: Vec::new() };
        let dir = scratch("hosts-netns");
        let keys = Keys::init(&dir.join("keys"), 2);

        // Host A listens on its link to us (.2) and on its link to host B (.9); host B
        // listens on its link to us (.6) and connects to A over theirs.
        let a_args: Vec<String> = [
            "--listen",
            &format!("{},{}", endpoint(2), endpoint(9)),
            "--keys",
            &keys.host(0),
            "--board-dir",
            "/dev/shm/work",
        ]
        .map(String::from)
        .into();
        let b_args: Vec<String> = [
            "--listen",
            &endpoint(6),
            "--connect",
            &endpoint(9),
            "--keys",
            &keys.host(1),
            "--board-dir",
            "/dev/shm/work",
        ]
        .map(String::from)
        .into();
        for args in [a_args, b_args] {
            let child = Namespaced::spawn_held(&args);
            ns.hosts.push(Host { child, port });
        }
        let (pa, pb) = (ns.hosts[0].child.id(), ns.hosts[1].child.id());
        let v = |s: &str| format!("wc{me}{s}");
        ns.link((&v("ra"), None, &format!("{}/30", addr(1))), (&v("a"), Some(pa), &format!("{}/30", addr(2))));
        ns.link((&v("rb"), None, &format!("{}/30", addr(5))), (&v("b"), Some(pb), &format!("{}/30", addr(6))));
        ns.link((&v("ab"), Some(pa), &format!("{}/30", addr(9))), (&v("ba"), Some(pb), &format!("{}/30", addr(10))));
        for (pid, kind) in [(pa, "net"), (pa, "mnt"), (pb, "net"), (pb, "mnt")] {
            assert!(!same_namespace(pid, kind), "host daemon {pid} shares our {kind} namespace");
        }
        // Release A, then B, each once it listens on its link to us (bounded).
        for (i, k) in [(0, 2), (1, 6)] {
            ns.release(i, &format!("{}:{port}", addr(k)));
        }

        run_is_simulate("namespaces", &dir, &[endpoint(2), endpoint(6)], &["--preset", "line", "--agents", "40"], None);

        for pid in [pa, pb] {
            if let Err(left) = all_gone_within(&children_of(pid), 30.0) {
                panic!("robots {left:?} of host daemon {pid} outlived the run");
            }
            let until = Instant::now() + Duration::from_secs(30);
            loop {
                let left = files_in_private_shm(pid);
                if left.is_empty() {
                    break;
                }
                assert!(Instant::now() < until, "host daemon {pid} left in its /dev/shm: {left:?}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        for h in &mut ns.hosts {
            let s = h.stop();
            assert!(s.success(), "host daemon {} exited with {s}", h.child.id());
        }
        drop(ns);
        let _ = std::fs::remove_dir_all(&dir);
    });
}

/// Waits (bounded) until no robot in `robots` is left and each daemon's private /dev/shm
/// holds no file: nothing of a run remains in any namespace.
fn namespaces_clean(tag: &str, daemons: &[u32], robots: &[u32]) {
    if let Err(left) = all_gone_within(robots, 30.0) {
        panic!("{tag}: robots {left:?} outlived the run");
    }
    for &pid in daemons {
        assert!(children_of(pid).is_empty(), "{tag}: host daemon {pid} has robots left: {:?}", children_of(pid));
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            let left = files_in_private_shm(pid);
            if left.is_empty() {
                break;
            }
            assert!(Instant::now() < until, "{tag}: host daemon {pid} left in its /dev/shm: {left:?}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// Waits (bounded) until the hosts at `hosts` run a small run: after a partition, zenoh
/// reconnects the hosts' sessions in its own time, and until it has, the pre-flight
/// refuses (exit 2, nothing started) because neighbouring hosts are not connected, or,
/// while a host still takes a dead session for a live one, the run's cut links do not
/// connect within their bound (exit 3, said so).
fn until_reconnected(tag: &str, hosts: &str, keys: &str, probe: &Path) {
    let probe_s = probe.display().to_string();
    let until = Instant::now() + Duration::from_secs(120);
    loop {
        let args = ["run", "--preset", "line", "--agents", "6", "--no-mcap", "--hosts", hosts, "--keys", keys];
        let o = wavechain(&[&args[..], &["--out", &probe_s]].concat());
        if o.status.success() {
            return;
        }
        let e = stderr(&o);
        eprintln!("{tag}: probe run ended with {:?}: {e}", o.status.code());
        assert!(
            (o.status.code() == Some(2) && e.contains("not connected to each other"))
                || (o.status.code() == Some(3) && e.contains("did not connect within")),
            "{tag}: once the links are up, the hosts refuse for another reason: {e}"
        );
        assert!(Instant::now() < until, "{tag}: the hosts never reconnected: {e}");
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// The robots `faults.json` of a run directory has a detection of, in order.
fn detected(run: &TestDir) -> Vec<u64> {
    let f = run.json("faults.json");
    let mut agents: Vec<u64> = f["detections"]
        .as_array()
        .unwrap_or_else(|| panic!("no detections: {f}"))
        .iter()
        .map(|d| d["agent"].as_u64().unwrap_or(u64::MAX))
        .collect();
    agents.sort_unstable();
    agents
}

/// Three host daemons in network and mount namespaces of their own, chained A - B - C by
/// veth pairs (each also linked to us, where the orchestrator runs). Mid-run, B's network
/// is cut: its links are set down inside its namespace, its daemon stays up (a partition,
/// not a death). Under `hold` the run ends with exit 0 and only B's slice is lost: the cut
/// robots of A and C hold their neighbours across the cut and run on; under `abort` it
/// ends with exit 3 naming B. Either way nothing of the run is left in any namespace, B's
/// included (it stops its slice once it no longer sees the orchestrator), and once B's
/// links are up again the three hosts run the next run as `simulate` does.
#[test]
fn a_host_cut_off_the_network_mid_run_loses_only_its_slice() {
    watchdog(600, "host partitioned", || {
        if let Err(why) = namespaces_prerequisites() {
            panic!("this test runs three host daemons in network and mount namespaces of their own; {why}");
        }
        let me = std::process::id();
        // Our own addresses, apart from the other namespace test's (.0/28): .32/27 in /30s.
        let net = format!("10.{}.{}", 200 + me % 50, (me / 50) % 256);
        let addr = |k: u32| format!("{net}.{k}");
        let port = 7450;
        let endpoint = |k: u32| format!("tls/{}:{port}", addr(k));
        let mut ns = Namespaced { hosts: Vec::new(), veths: Vec::new() };
        let dir = scratch("hosts-partition");
        let keys = Keys::init(&dir.join("keys"), 3);
        let orch_keys = keys.orchestrator();

        // A listens on its links to us (.34) and to B (.45); B on its links to us (.38) and
        // to C (.49), and connects to A; C listens on its link to us (.42), connects to B.
        let args: [Vec<String>; 3] = [
            vec!["--listen".into(), format!("{},{}", endpoint(34), endpoint(45))],
            vec!["--listen".into(), format!("{},{}", endpoint(38), endpoint(49)), "--connect".into(), endpoint(45)],
            vec!["--listen".into(), endpoint(42), "--connect".into(), endpoint(49)],
        ];
        for (i, mut a) in args.into_iter().enumerate() {
            a.extend(["--keys".into(), keys.host(i), "--board-dir".into(), "/dev/shm/work".into()]);
            ns.hosts.push(Host { child: Namespaced::spawn_held(&a), port });
        }
        let pids: Vec<u32> = ns.hosts.iter().map(|h| h.child.id()).collect();
        let (pa, pb, pc) = (pids[0], pids[1], pids[2]);
        let v = |s: &str| format!("wc{me}{s}");
        let cidr = |k: u32| format!("{}/30", addr(k));
        ns.link((&v("qa"), None, &cidr(33)), (&v("xa"), Some(pa), &cidr(34)));
        ns.link((&v("qb"), None, &cidr(37)), (&v("xb"), Some(pb), &cidr(38)));
        ns.link((&v("qc"), None, &cidr(41)), (&v("xc"), Some(pc), &cidr(42)));
        ns.link((&v("ya"), Some(pa), &cidr(45)), (&v("yb"), Some(pb), &cidr(46)));
        ns.link((&v("zb"), Some(pb), &cidr(49)), (&v("zc"), Some(pc), &cidr(50)));
        for (i, k) in [(0, 34), (1, 38), (2, 42)] {
            ns.release(i, &format!("{}:{port}", addr(k)));
        }
        let endpoints = [endpoint(34), endpoint(38), endpoint(42)];
        let hosts_s = endpoints.join(",");
        // B's ends of its links, set down and up from inside its namespace: all three (B
        // is cut off), or only the one to A (A and B each still reach the orchestrator).
        let set_b = |devs: &[String], state: &str| {
            let t = pb.to_string();
            for dev in devs {
                sh("nsenter", &["--target", &t, "--net", "ip", "link", "set", dev, state]);
            }
        };
        let (whole, a_to_b) = ([v("xb"), v("yb"), v("zb")], [v("yb")]);
        let named = "host h1 (robots 10..=19)".to_string();

        for (cut_off, policy) in [(true, "hold"), (true, "abort"), (false, "hold"), (false, "abort")] {
            let tag = format!("{} under {policy}", if cut_off { "B cut off" } else { "link A-B cut" });
            let out = dir.join(format!("run-{}-{policy}", if cut_off { "b" } else { "ab" }));
            let out_s = out.display().to_string();
            let run_args = [
                "run",
                "--preset",
                "line",
                "--agents",
                "30",
                "--duration-secs",
                "40",
                "--no-mcap",
                "--on-neighbor-loss",
                policy,
                "--hosts",
                &hosts_s,
                "--keys",
                &orch_keys,
                "--out",
                &out_s,
            ];
            let devs: &[String] = if cut_off { &whole } else { &a_to_b };
            let mut orch = Orchestrator::start(&run_args);
            orch.wait_under_way(3, Duration::from_millis(1500));
            let robots: Vec<u32> = pids.iter().flat_map(|&d| children_of(d)).collect();
            assert_eq!(robots.len(), 30, "{tag}: robots of the three hosts");
            set_b(devs, "down");
            let cut = Instant::now();
            let status = orch.exit_within(Duration::from_secs(300)).unwrap_or_else(|| {
                panic!("{tag}: the orchestrator did not end within 300 s of the partition: {}", orch.stderr())
            });
            let e = orch.stderr();
            eprintln!("{tag}: orchestrator ended {:.2} s after the partition", cut.elapsed().as_secs_f64());
            let run = TestDir { dir: out.clone(), out };
            match (cut_off, policy) {
                (true, "hold") => {
                    assert!(e.contains(&named) && e.contains("lost"), "{tag}: stderr names B and its slice: {e}");
                    assert_eq!(status.code(), Some(0), "{tag}: the rest of the chain runs to the end: {e}");
                    assert!(e.contains("held as a block"), "{tag}: {e}");
                    let s = run.json("summary.json");
                    assert_eq!(s["steps_done"], s["steps"], "{tag}: {s}");
                    // Only the unreachable slice: not the cut robots 9 and 20 next to it.
                    let lost: Vec<u64> = (10..20).collect();
                    assert_eq!(s["faults"]["lost"], serde_json::json!(lost), "{tag}: only B's slice is lost: {s}");
                    assert!(s["hosts"][1]["lost"].is_string(), "{tag}: {s}");
                    assert!(s["hosts"][0]["lost"].is_null() && s["hosts"][2]["lost"].is_null(), "{tag}: {s}");
                    assert_eq!(detected(&run), lost, "{tag}: one detection per robot of B, none else");
                    // B's block stands still from some frame on; A's and C's followers,
                    // their cut robots included, move on after it (robot 0 never moves on
                    // the line and the leaders may have arrived: followers are checked).
                    let frames = run.frames(30);
                    let last = frames.len() - 1;
                    let still_from = (0..=last)
                        .rev()
                        .take_while(|&f| frames[f][10..20] == frames[last][10..20])
                        .last()
                        .unwrap_or(last);
                    assert!(
                        still_from > 0 && still_from < last,
                        "{tag}: the block is held from frame {still_from} of {last}"
                    );
                    for j in [1, 9, 20, 28] {
                        assert_ne!(
                            frames[still_from][j], frames[last][j],
                            "{tag}: robot {j} ran on after the partition"
                        );
                    }
                }
                (true, _) => {
                    assert!(e.contains(&named) && e.contains("lost"), "{tag}: stderr names B and its slice: {e}");
                    assert_eq!(status.code(), Some(3), "{tag}: a lost host aborts the run: {e}");
                }
                // Every host still answers the orchestrator: the relays on each side of
                // the silent link give up on it, without the orchestrator.
                (false, "hold") => {
                    assert_eq!(status.code(), Some(0), "{tag}: the chain runs to the end, held at the cut: {e}");
                    assert!(!e.contains("held as a block"), "{tag}: no host was lost: {e}");
                    let s = run.json("summary.json");
                    assert_eq!(s["steps_done"], s["steps"], "{tag}: {s}");
                    // Each side held the other's cut robot: A robot 10, B robot 9.
                    assert_eq!(s["faults"]["lost"], serde_json::json!([9, 10]), "{tag}: {s}");
                    assert!((0..3).all(|i| s["hosts"][i]["lost"].is_null()), "{tag}: {s}");
                    assert_eq!(detected(&run), vec![9, 10], "{tag}");
                    let f = run.json("faults.json");
                    let hows = f["detections"].to_string();
                    assert!(hows.contains("nothing came over the link"), "{tag}: {f}");
                }
                _ => {
                    assert_eq!(status.code(), Some(3), "{tag}: the silent link aborts the run: {e}");
                    assert!(e.contains("nothing came over the link"), "{tag}: stderr says why: {e}");
                }
            }
            namespaces_clean(&tag, &pids, &robots);
            set_b(devs, "up");
            until_reconnected(&tag, &hosts_s, &orch_keys, &dir.join(format!("probe-{}-{policy}", u8::from(cut_off))));
        }

        // The three hosts serve the next run as they did before the partitions.
        run_is_simulate("after a partition", &dir, &endpoints, &["--preset", "line", "--agents", "30"], None);
        namespaces_clean("after a partition", &pids, &[]);
        for h in &mut ns.hosts {
            let s = h.stop();
            assert!(s.success(), "host daemon {} exited with {s}", h.child.id());
        }
        drop(ns);
        let _ = std::fs::remove_dir_all(&dir);
    });
}

#[test]
fn bench_across_hosts_starts_its_daemons_and_leaves_nothing() {
    watchdog(600, "bench --hosts", || {
        let dir = scratch("hosts-bench");
        let out = dir.join("bench");
        let out_s = out.display().to_string();
        let o = wavechain(&[
            "bench",
            "--hosts",
            "2",
            "--sizes",
            "12,24",
            "--bench-steps",
            "150",
            "--link-samples",
            "100",
            "--out",
            &out_s,
        ]);
        let (text, e) = (String::from_utf8_lossy(&o.stdout).into_owned(), stderr(&o));
        assert!(o.status.success(), "bench --hosts 2: {e}\n{text}");
        assert!(text.contains("1 host vs 2 host daemons") && text.contains("ratio"), "{text}");
        // Both cut sides at both sizes, then the link bench.
        let cut_lines = text.lines().filter(|l| l.contains(" <- ") && !l.contains("remote")).count();
        assert_eq!(cut_lines, 4, "{text}");
        // Over TCP and over mutual TLS, in the same invocation: steps/s and round trips.
        assert!(text.contains("plain TCP (loopback) vs mutual TLS"), "{text}");
        let tls_rows =
            text.lines().filter(|l| l.trim_start().starts_with("12 |") || l.trim_start().starts_with("24 |"));
        assert_eq!(tls_rows.count(), 2, "a TCP/TLS row per N: {text}");
        assert!(text.contains("zenoh TLS / zenoh TCP") && text.contains("zenoh TCP / raw TCP"), "{text}");
        // The daemons are gone, their ports free, the bench's directory removed.
        let line = e.lines().find(|l| l.contains("host daemons at")).unwrap_or_else(|| panic!("no endpoints: {e}"));
        let endpoints: Vec<&str> =
            line.split([' ', ',']).filter(|t| t.starts_with("tcp/") || t.starts_with("tls/")).collect();
        assert_eq!(endpoints.len(), 4, "2 over TCP, 2 over TLS: {line}");
        for ep in endpoints {
            assert!(processes_with(&format!("--listen {ep}")).is_empty(), "a daemon at {ep} outlived the bench");
            let port: u16 = ep.rsplit(':').next().and_then(|p| p.trim().parse().ok()).expect("port");
            TcpListener::bind(("127.0.0.1", port)).unwrap_or_else(|e| panic!("port {port} still taken: {e}"));
        }
        assert!(!out.exists(), "{} left behind", out.display());

        // A count the bench cannot start, or endpoints, are refused as bad input.
        for bad in ["1", "tcp/127.0.0.1:7450,tcp/127.0.0.1:7451", "many"] {
            let o = wavechain(&["bench", "--hosts", bad, "--sizes", "12", "--out", &out_s]);
            assert_eq!(o.status.code(), Some(2), "bench --hosts {bad}: {}", stderr(&o));
            assert!(stderr(&o).contains("bench --hosts COUNT"), "{}", stderr(&o));
        }
        let _ = std::fs::remove_dir_all(&dir);
    });
}
