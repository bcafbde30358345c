//! What crosses the wire to a host daemon, against real `wavechain host` daemons on
//! 127.0.0.1: a batch of garbage, mutated and oversized requests gets an answer each,
//! starts no robot, and leaves the daemon serving a valid 2-host run that records what
//! `simulate` records; a scenario's files (a points target, a start state from a state
//! file) travel as values, so a run across hosts whose daemons sit in another directory
//! holding other files of the same names records `simulate`'s bytes; and a hand-made
//! assignment that names a path on the host is refused by that name, no robot started.

mod support;

use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use support::{children_of, scratch, watchdog, wavechain_exe};
use wavechain::hosts::control::{discover, Client};
use wavechain::hosts::files::Files;
use wavechain::hosts::keys::name_of_endpoint;
use wavechain::hosts::protocol::{
    build_fingerprint, encode, plan_fingerprint, Assignment, Handover, Request, Slice, MAX_REQUEST_BYTES,
    PROTOCOL_VERSION,
};
use wavechain::hosts::session::SessionSpec;
use wavechain::hosts::HostError;

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

fn ep(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A running `wavechain host` in working directory `cwd`, killed and reaped on drop.
struct Host {
    child: Child,
    port: u16,
}

impl Host {
    fn start(port: u16, cwd: &Path, board_dir: &Path, connect: Option<u16>) -> Host {
        std::fs::create_dir_all(board_dir).expect("board dir");
        let mut cmd = Command::new(wavechain_exe());
        cmd.args(["host", "--listen", &ep(port), "--board-dir"]).arg(board_dir);
        if let Some(c) = connect {
            cmd.args(["--connect", &ep(c)]);
        }
        let child = cmd
            .current_dir(cwd)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn wavechain host");
        let mut h = Host { child, port };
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

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn alive(&mut self) -> bool {
        self.child.try_wait().ok().flatten().is_none()
    }

    /// SIGTERM, then its exit status (SIGKILL after 20 s).
    fn stop(&mut self) -> std::process::ExitStatus {
        support::stop_child(&mut self.child)
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        if self.alive() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Two daemons, the second connected to the first, each in `cwd` with its own board dir.
fn two_hosts(dir: &Path, cwd: &Path) -> [Host; 2] {
    let (p0, p1) = (free_port(), free_port());
    let h0 = Host::start(p0, cwd, &dir.join("boards0"), None);
    let h1 = Host::start(p1, cwd, &dir.join("boards1"), Some(p0));
    [h0, h1]
}

/// Each host stops on SIGTERM with exit 0 and frees its port, no robot left.
fn finish(hosts: &mut [Host]) {
    for h in hosts.iter_mut() {
        assert!(children_of(h.pid()).is_empty(), "host {} has robots left", h.port);
        let s = h.stop();
        assert!(s.success(), "host on {} exited with {s}", h.port);
        TcpListener::bind(("127.0.0.1", h.port)).unwrap_or_else(|e| panic!("port {} still taken: {e}", h.port));
    }
}

fn run_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(wavechain_exe())
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("running wavechain: {e}"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `simulate` and `run --hosts` of the same scenario (in `cwd`); trajectory and plan
/// equal byte for byte (the CSV prints every f64 in its shortest round-trip form).
fn run_is_simulate(tag: &str, cwd: &Path, hosts: &[Host], scenario: &[&str]) {
    let endpoints = hosts.iter().map(|h| ep(h.port)).collect::<Vec<_>>().join(",");
    let (sim, run) = (format!("{tag}-sim"), format!("{tag}-run"));
    let mut args = vec!["simulate"];
    args.extend_from_slice(scenario);
    args.extend(["--no-mcap", "--out", &sim]);
    let o = run_in(cwd, &args);
    assert!(o.status.success(), "{tag}: simulate: {}", stderr(&o));
    let mut args = vec!["run"];
    args.extend_from_slice(scenario);
    args.extend(["--no-mcap", "--hosts", &endpoints, "--out", &run]);
    let o = run_in(cwd, &args);
    assert!(o.status.success(), "{tag}: run --hosts: {}", stderr(&o));
    for f in ["trajectory.csv", "plan.csv"] {
        let a = std::fs::read(cwd.join(&sim).join(f)).unwrap_or_else(|e| panic!("{tag}: {f} of simulate: {e}"));
        let b = std::fs::read(cwd.join(&run).join(f)).unwrap_or_else(|e| panic!("{tag}: {f} across hosts: {e}"));
        assert!(a.len() > 1000, "{tag}: {f} is nearly empty");
        assert!(a == b, "{tag}: {f} across hosts differs from simulate");
    }
}

/// An orchestrator-side session connected to every host, once each answers.
fn control_session(hosts: &[Host]) -> zenoh::Session {
    let spec = SessionSpec {
        connect: hosts.iter().map(|h| ep(h.port)).collect(),
        connect_deadline: Some(Duration::from_secs(10)),
        ..Default::default()
    };
    let session = spec.open().expect("control session");
    let found = discover(&session, hosts.len(), Duration::from_secs(30)).expect("discover");
    assert_eq!(found.len(), hosts.len(), "not every host answered hello: {found:?}");
    session
}

/// xorshift64*: the batch is the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// `seed` with 1 to 8 bytes flipped, set, inserted, deleted, or cut off.
fn mutate(rng: &mut Rng, seed: &[u8]) -> Vec<u8> {
    const TOKENS: &[&[u8]] = &[b"\"", b"{", b"}", b"[", b"]", b",", b":", b"-", b"0", b"1e999", b"null", b"\xff"];
    let mut b = seed.to_vec();
    for _ in 0..1 + rng.below(8) {
        let at = rng.below(b.len() + 1);
        match rng.below(5) {
            0 if at < b.len() => b[at] ^= 1 << rng.below(8),
            1 if at < b.len() => b[at] = rng.next() as u8,
            2 => {
                let t = TOKENS[rng.below(TOKENS.len())];
                b.splice(at..at, t.iter().copied());
            }
            3 if at < b.len() => {
                let end = (at + 1 + rng.below(16)).min(b.len());
                b.drain(at..end);
            }
            _ => b.truncate(at),
        }
    }
    b
}

/// A real assignment for host `h0`'s slice of the 20-robot `line` run of the last test.
fn real_assignment() -> Assignment {
    let setup = support::setup("line", &[("agents", "20")]);
    let (wire, files) = wavechain::hosts::files::detach(&setup.scenario);
    Assignment {
        run: "fuzzed".into(),
        build: build_fingerprint(),
        scenario: serde_json::to_value(&wire).expect("json"),
        files,
        plan_fingerprint: plan_fingerprint(&setup),
        slice: Slice { first: 0, last: 9 },
        left_host: None,
        right_host: Some("other".into()),
    }
}

#[test]
fn garbage_requests_start_nothing_and_the_host_then_serves_a_run_as_simulate() {
    watchdog(600, "garbage requests", || {
        let dir = scratch("wire-garbage");
        let mut hosts = two_hosts(&dir, &dir);
        let session = control_session(&hosts);
        let client = Client::new(&session, &name_of_endpoint(&ep(hosts[0].port))).expect("client");
        let seeds: Vec<Vec<u8>> = [
            Request::Hello { build: build_fingerprint(), protocol: PROTOCOL_VERSION },
            Request::Assign(Box::new(real_assignment())),
            Request::Release { run: "fuzzed".into() },
            Request::Budget { run: "fuzzed".into(), to_step: 10 },
            Request::Handover(Box::new(Handover {
                run: "fuzzed".into(),
                leg: 1,
                step: 5,
                positions: vec![[0.5; 3]; 20],
                velocities: vec![[0.0; 3]; 20],
                replay_fingerprint: "0".repeat(16),
            })),
            Request::Collect { run: "fuzzed".into(), from_frame: 0 },
            Request::Stop { run: "fuzzed".into() },
        ]
        .iter()
        .map(encode)
        .collect();
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut batch: Vec<Vec<u8>> = Vec::new();
        for i in 0..240 {
            if i % 6 == 0 {
                batch.push((0..rng.below(300)).map(|_| rng.next() as u8).collect());
            } else {
                let seed = &seeds[rng.below(seeds.len())];
                batch.push(mutate(&mut rng, seed));
            }
        }
        let (mut refused, mut answered) = (0, 0);
        let t = Duration::from_secs(30);
        for payload in batch {
            match client.call_bytes(payload.clone(), "mutated", t) {
                Ok(_) => answered += 1,
                Err(HostError::Refused { reason, .. }) => {
                    assert!(!reason.is_empty());
                    refused += 1;
                }
                Err(e) => panic!("no answer to {:?}: {e}", String::from_utf8_lossy(&payload)),
            }
            assert!(children_of(hosts[0].pid()).is_empty(), "a request started a process");
        }
        assert!(refused > 150, "only {refused} of the batch were refused ({answered} answered)");
        // One byte over the limit: refused, naming it, and not parsed.
        let mut big = vec![b' '; MAX_REQUEST_BYTES + 1];
        big[0] = b'{';
        match client.call_bytes(big, "oversized", Duration::from_secs(60)) {
            Err(HostError::Refused { reason, .. }) => {
                assert!(reason.contains(&MAX_REQUEST_BYTES.to_string()) && reason.contains("request"), "{reason}")
            }
            other => panic!("an oversized request was not refused: {other:?}"),
        }
        // The typed client refuses to send one at all.
        let mut huge = real_assignment();
        huge.files.target = Some(vec![[-2.2250738585072014e-308; 3]; MAX_REQUEST_BYTES / 70]);
        match client.call(&Request::Assign(Box::new(huge)), t) {
            Err(HostError::TooLarge { limit, .. }) => assert_eq!(limit, MAX_REQUEST_BYTES),
            other => panic!("an oversized assignment was sent: {other:?}"),
        }
        drop(client);
        drop(session);
        for h in hosts.iter_mut() {
            assert!(h.alive(), "host {} died of the batch", h.port);
            assert!(children_of(h.pid()).is_empty(), "host {} started a process", h.port);
        }
        run_is_simulate("after", &dir, &hosts, &["--preset", "line", "--agents", "20"]);
        finish(&mut hosts);
        let _ = std::fs::remove_dir_all(&dir);
    });
}

/// A points CSV of a wavy curve, `n` rows, the wave's phase `phase`.
fn points_csv(n: usize, phase: f64) -> String {
    (0..n).map(|i| i as f64 / (n - 1) as f64).map(|x| format!("{x},{}\n", 0.3 * (6.0 * x + phase).sin())).collect()
}

#[test]
fn files_travel_as_values_and_a_host_refuses_a_path_by_name() {
    watchdog(600, "files as values", || {
        let dir = scratch("wire-files");
        let (orch, host_cwd) = (dir.join("orch"), dir.join("hostcwd"));
        for d in [&orch, &host_cwd] {
            std::fs::create_dir_all(d).expect("dir");
        }
        // The orchestrator's files: a curve and where an earlier run of 12 robots ended.
        std::fs::write(orch.join("shape.csv"), points_csv(60, 0.0)).expect("csv");
        let o = run_in(&orch, &["simulate", "--preset", "line", "--agents", "12", "--no-mcap", "--out", "first"]);
        assert!(o.status.success(), "first simulate: {}", stderr(&o));
        let toml = "agents = 12\n[target]\nkind = \"points\"\nfile = \"shape.csv\"\n\
                    [initial]\nkind = \"state\"\nfile = \"first/final_state.bin\"\n";
        std::fs::write(orch.join("scenario.toml"), toml).expect("toml");
        // The hosts' directory holds other files of the same names: a host that opened
        // a path it was sent would plan another chain (and be refused, or record other
        // numbers).
        std::fs::write(host_cwd.join("shape.csv"), points_csv(60, 1.0)).expect("csv");
        let o = run_in(&host_cwd, &["simulate", "--preset", "knot", "--agents", "12", "--no-mcap", "--out", "first"]);
        assert!(o.status.success(), "host-side simulate: {}", stderr(&o));
        assert_ne!(
            std::fs::read(orch.join("first/final_state.bin")).expect("state"),
            std::fs::read(host_cwd.join("first/final_state.bin")).expect("state"),
            "the decoy state equals the real one"
        );

        let mut hosts = two_hosts(&dir, &host_cwd);
        run_is_simulate("files", &orch, &hosts, &["scenario.toml", "--preset", "line"]);

        // By hand: an assignment whose scenario names a file the host has.
        let session = control_session(&hosts);
        let client = Client::new(&session, &name_of_endpoint(&ep(hosts[0].port))).expect("client");
        let src = wavechain_config::Source {
            preset: Some("line".into()),
            file: Some(orch.join("scenario.toml")),
            overrides: vec![],
        };
        let setup = wavechain::Setup::new(wavechain_config::load(&src).expect("scenario")).expect("plan");
        let mut json = serde_json::to_value(&setup.scenario).expect("json");
        json["target"]["file"] = serde_json::Value::String("shape.csv".into());
        json["initial"]["file"] = serde_json::Value::String("first/final_state.bin".into());
        let assignment = Assignment {
            run: "named".into(),
            build: build_fingerprint(),
            scenario: json,
            files: Files::default(),
            plan_fingerprint: plan_fingerprint(&setup),
            slice: Slice { first: 0, last: 5 },
            left_host: None,
            right_host: Some(name_of_endpoint(&ep(hosts[1].port))),
        };
        match client.call(&Request::Assign(Box::new(assignment)), Duration::from_secs(30)) {
            Err(HostError::Refused { reason, .. }) => {
                assert!(reason.contains("target.file = shape.csv") && reason.contains("never opens"), "{reason}")
            }
            other => panic!("an assignment naming a host-side path was not refused: {other:?}"),
        }
        assert!(children_of(hosts[0].pid()).is_empty(), "the refused assignment started a process");
        drop(client);
        drop(session);
        finish(&mut hosts);
        let _ = std::fs::remove_dir_all(&dir);
    });
}

#[test]
fn a_recording_of_more_than_one_page_per_slice_is_collected_whole() {
    watchdog(900, "recording pages", || {
        let dir = scratch("wire-pages");
        let mut hosts = two_hosts(&dir, &dir);
        // 50 robots a slice: pages of 8000 frames; every one of 11 881 steps recorded.
        let page = wavechain::hosts::protocol::recording_page_frames(50);
        let args = ["--preset", "line", "--agents", "100", "--record-stride", "1", "--duration-secs", "30"];
        run_is_simulate("pages", &dir, &hosts, &args);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("pages-run/summary.json")).expect("summary.json"))
                .expect("json");
        let frames = summary["steps"].as_u64().expect("steps") as usize + 1;
        assert!(frames > page, "{frames} frames fit one page of {page}: the test needs more");
        let rows =
            std::fs::read(dir.join("pages-run/trajectory.csv")).expect("csv").iter().filter(|b| **b == b'\n').count();
        assert_eq!(rows, 1 + 100 * frames, "a row per robot and frame, and the header");
        finish(&mut hosts);
        let _ = std::fs::remove_dir_all(&dir);
    });
}
