//! The chain in ROS 2 (`--ros2`), checked against implementations we did not write: an
//! Eclipse Cyclone DDS peer (`tests/process/ros2_peer.py`, the `cyclonedds` package)
//! receives the live topics, and `trajectory.ros2.mcap` is decoded by Foxglove's
//! `mcap-ros2-support` (`tests/process/ros2_bag.py`). Every DDS test runs in a network
//! namespace of its own with only the loopback device (DDS discovery is multicast: it
//! never leaves the namespace), on a domain id derived from the test's pid. Also: with
//! `--ros2` off nothing of DDS starts, and the robot binaries do not link it. The peer also
//! drives `run --ros2 --serve` (`--serve-circle`): a malformed Path, then a circle.

mod support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::*;
use wavechain::record::Recording;
use wavechain::ros2::frame::ERROR_LABEL;

/// trajectory.npy as frames of positions (as bits).
fn npy_frames(dir: &Path) -> Vec<Vec<[u64; 3]>> {
    let (shape, v) = Recording::read_npy(&dir.join("trajectory.npy")).unwrap_or_else(|e| panic!("{e}"));
    let n = shape[1];
    v.chunks_exact(3 * n)
        .map(|f| f.chunks_exact(3).map(|c| [c[0].to_bits(), c[1].to_bits(), c[2].to_bits()]).collect())
        .collect()
}

/// What the tests need, or a clear failure (never a skip).
fn prerequisites() {
    // Safety: geteuid has no preconditions.
    assert_eq!(
        unsafe { libc::geteuid() },
        0,
        "the ROS 2 tests run DDS in a network namespace of their own: run as root"
    );
    for (prog, arg) in [("ip", "-V"), ("unshare", "--version")] {
        let ok =
            Command::new(prog).arg(arg).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
        assert!(ok, "`{prog}` is not on PATH (iproute2, util-linux; .ci/run installs them)");
    }
    let py = Command::new("python3")
        .args(["-c", "import cyclonedds.domain, mcap_ros2.decoder"])
        .output()
        .unwrap_or_else(|e| panic!("python3: {e} (the ROS 2 tests need python3; .ci/run installs its packages)"));
    assert!(
        py.status.success(),
        "python3 lacks cyclonedds or mcap-ros2-support (.ci/run's pip line installs them): {}",
        String::from_utf8_lossy(&py.stderr)
    );
}

/// The DDS tests with a chain take turns: `run --ros2` and `run --ros2 --serve` are
/// chains at the wall clock's pace, and a second chain (or simulation and peer) beside
/// one on a small machine starves its robots (stale samples change its trajectory) and
/// the peer's discovery.
fn paced_run_turn() -> std::sync::MutexGuard<'static, ()> {
    static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());
    TURN.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A domain id of this test process's own (`k` tells a process's tests apart).
fn domain(k: u32) -> String {
    (1 + (std::process::id() % 50) * 4 + k).to_string()
}

fn script(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/process").join(name).display().to_string()
}

/// Runs `args` in a fresh network namespace holding only `lo` (up, multicast on, the
/// multicast range routed to it), `ROS_DOMAIN_ID` set; its stdout, stderr and exit.
fn in_netns(domain: &str, args: &[String]) -> std::process::Output {
    let setup = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$@\"";
    Command::new("unshare")
        .args(["--net", "sh", "-c", setup, "sh"])
        .args(args)
        .env("ROS_DOMAIN_ID", domain)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("unshare: {e}"))
}

/// The peer's samples by topic.
struct Received {
    by_topic: std::collections::BTreeMap<String, Vec<serde_json::Value>>,
}

/// `wavechain ARGS` under the Cyclone DDS peer (subscribed before it starts).
fn with_peer(domain: &str, wavechain_args: &[&str]) -> Received {
    with_peer_driving(domain, &[], wavechain_args)
}

/// `with_peer`, the peer given `peer_opts` (its `--serve-circle R N`) before `--`.
fn with_peer_driving(domain: &str, peer_opts: &[&str], wavechain_args: &[&str]) -> Received {
    let mut args =
        vec!["python3".to_string(), script("ros2_peer.py"), domain.to_string(), "/wavechain".into(), "150".into()];
    args.extend(peer_opts.iter().map(|a| a.to_string()));
    args.push("--".into());
    args.push(wavechain_exe().display().to_string());
    args.extend(wavechain_args.iter().map(|a| a.to_string()));
    let out = in_netns(domain, &args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "peer exit {:?}\nstdout (tail): {}\nstderr: {}",
        out.status.code(),
        tail(&stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let mut by_topic = std::collections::BTreeMap::<String, Vec<serde_json::Value>>::new();
    let mut exit = None;
    for line in stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"));
        let topic = v["topic"].as_str().unwrap_or_default().to_string();
        if topic == "exit" {
            exit = v["code"].as_i64();
        }
        by_topic.entry(topic).or_default().push(v);
    }
    assert_eq!(exit, Some(0), "wavechain under the peer: {}", String::from_utf8_lossy(&out.stderr));
    Received { by_topic }
}

fn tail(s: &str) -> String {
    s.chars().rev().take(2000).collect::<Vec<_>>().into_iter().rev().collect()
}

fn bits3(v: &serde_json::Value) -> Vec<[u64; 3]> {
    v.as_array()
        .unwrap_or_else(|| panic!("positions: {v}"))
        .iter()
        .map(|p| std::array::from_fn(|d| p[d].as_u64().unwrap_or_else(|| panic!("bits: {p}"))))
        .collect()
}

/// The frame index of each received pose array: each equals a recorded frame bit for
/// bit, in strictly increasing frame order; its stamp is that frame's simulated time.
fn frames_of(chain: &[serde_json::Value], frames: &[Vec<[u64; 3]>], stamps: &[(i64, i64)]) -> Vec<usize> {
    let mut got = Vec::new();
    let mut from = 0;
    for (i, m) in chain.iter().enumerate() {
        assert_eq!(m["frame_id"], "world", "sample {i}");
        assert_eq!(m["identity"], true, "sample {i}: orientation not identity");
        let poses = bits3(&m["positions"]);
        let f = (from..frames.len())
            .find(|&f| frames[f] == poses)
            .unwrap_or_else(|| panic!("sample {i} equals no recorded frame after frame {from} (of {})", frames.len()));
        let stamp = (m["stamp"][0].as_i64().unwrap_or(-1), m["stamp"][1].as_i64().unwrap_or(-1));
        assert_eq!(stamp, stamps[f], "sample {i} (frame {f}): stamp is not the frame's simulated time");
        got.push(f);
        from = f + 1;
    }
    got
}

/// Each recorded frame's simulated time as (sec, nanosec).
fn frame_stamps(preset: &str, overrides: &[(&str, &str)]) -> Vec<(i64, i64)> {
    let setup = setup(preset, overrides);
    setup
        .recorded_steps()
        .iter()
        .map(|&k| {
            let ns = wavechain::view::live::t_ns(&setup, k);
            ((ns / 1_000_000_000) as i64, (ns % 1_000_000_000) as i64)
        })
        .collect()
}

#[test]
fn simulate_ros2_reaches_a_cyclonedds_peer_bit_for_bit_and_its_bag_decodes_with_mcap_ros2() {
    prerequisites();
    let _turn = paced_run_turn();
    watchdog(300, "simulate --ros2", || {
        let dir = scratch("ros2-sim").join("run");
        let d = domain(0);
        let got = with_peer(
            &d,
            &[
                "simulate",
                "--preset",
                "knot",
                "--agents",
                "20",
                "--fault",
                "drop:agent=5,p=0.2",
                "--out",
                s(&dir),
                "--ros2",
            ],
        );
        let frames = npy_frames(&dir);
        let stamps = frame_stamps("knot", &[("agents", "20")]);
        assert_eq!(stamps.len(), frames.len(), "recorded steps");
        let chain = got.by_topic.get("chain").cloned().unwrap_or_default();
        let seen = frames_of(&chain, &frames, &stamps);
        // Paced at 30 frames a simulated second over ~3 s: dozens, and the last frame.
        assert!(seen.len() >= 30, "only {} of {} frames received", seen.len(), frames.len());
        assert_eq!(seen.last(), Some(&(frames.len() - 1)), "the last frame is always streamed");
        // Markers: followers and leaders as sphere lists, the chain and the target as
        // line strips, in `world`, stamped like the chain.
        let markers = got.by_topic.get("markers").cloned().unwrap_or_default();
        assert!(markers.len() >= seen.len() / 2, "{} marker arrays", markers.len());
        for m in &markers {
            let ms = m["markers"].as_array().cloned().unwrap_or_default();
            let kinds: Vec<(i64, i64)> =
                ms.iter().map(|x| (x["id"].as_i64().unwrap_or(-1), x["type"].as_i64().unwrap_or(-1))).collect();
            assert_eq!(kinds, vec![(0, 7), (1, 7), (2, 4), (3, 4)], "{m}");
            let points: Vec<i64> = ms.iter().map(|x| x["points"].as_i64().unwrap_or(-1)).collect();
            assert_eq!(&points[..3], &[18, 2, 20], "{m}");
            assert!(points[3] > 100, "the target curve: {m}");
            assert!(ms.iter().all(|x| x["frame_id"] == "world"));
            assert_ne!(ms[0]["color"], ms[1]["color"], "leaders in another colour");
        }
        // Error: [max, rms, e_0..e_19] under one labelled dimension.
        let errors = got.by_topic.get("error").cloned().unwrap_or_default();
        assert!(errors.len() >= seen.len() / 2, "{} error arrays", errors.len());
        for e in &errors {
            assert_eq!(e["labels"], serde_json::json!([ERROR_LABEL]));
            assert_eq!(e["sizes"], serde_json::json!([22]));
            let data: Vec<f64> = e["data"]
                .as_array()
                .cloned()
                .unwrap_or_default()
                .iter()
                .map(|b| f64::from_bits(b.as_u64().unwrap_or(0)))
                .collect();
            assert_eq!(data.len(), 22);
            let max = data[2..].iter().copied().fold(0.0f64, f64::max);
            assert_eq!(data[0].to_bits(), max.to_bits(), "max of {data:?}");
            let rms = (data[2..].iter().map(|x| x * x).sum::<f64>() / 20.0).sqrt();
            assert!((data[1] - rms).abs() <= 1e-12 * rms.max(1.0), "rms {} vs {rms}", data[1]);
        }
        // /clock: simulated time, never going back.
        let clock: Vec<(i64, i64)> = got
            .by_topic
            .get("clock")
            .cloned()
            .unwrap_or_default()
            .iter()
            .map(|c| (c["stamp"][0].as_i64().unwrap_or(-1), c["stamp"][1].as_i64().unwrap_or(-1)))
            .collect();
        assert!(clock.len() >= seen.len() / 2, "{} clock messages", clock.len());
        assert!(clock.windows(2).all(|w| w[0] <= w[1]), "{clock:?}");
        assert!(clock.iter().all(|c| stamps.contains(c)), "a /clock stamp that is no frame's time");
        // /rosout: the fault, as the node's warning.
        let rosout = got.by_topic.get("rosout").cloned().unwrap_or_default();
        assert!(
            rosout.iter().any(|r| r["name"] == "wavechain"
                && r["level"] == 30
                && r["msg"].as_str().is_some_and(|m| m.contains("drop"))),
            "no fault warning on /rosout: {rosout:?}"
        );

        // The bag, decoded by mcap-ros2-support: every recorded frame, bit for bit.
        let bag = dir.join("trajectory.ros2.mcap");
        let out = Command::new("python3")
            .arg(script("ros2_bag.py"))
            .arg(&bag)
            .output()
            .unwrap_or_else(|e| panic!("python3: {e}"));
        assert!(out.status.success(), "ros2_bag.py: {}", String::from_utf8_lossy(&out.stderr));
        let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
            .collect();
        let head = &lines[0];
        assert_eq!(head["profile"], "ros2");
        let of = |t: &str| lines.iter().filter(|l| l["topic"] == t).cloned().collect::<Vec<_>>();
        let chain = of("/wavechain/chain");
        assert_eq!(chain.len(), frames.len(), "one PoseArray per recorded frame");
        assert_eq!(frames_of(&chain, &frames, &stamps), (0..frames.len()).collect::<Vec<_>>());
        for (f, c) in chain.iter().enumerate() {
            let t = stamps[f];
            assert_eq!(c["log_time"].as_i64(), Some(t.0 * 1_000_000_000 + t.1), "frame {f}: log time");
            assert_eq!(c["schema"], "geometry_msgs/msg/PoseArray");
            assert_eq!(c["schema_encoding"], "ros2msg");
            assert_eq!(c["message_encoding"], "cdr");
        }
        for (t, schema) in [
            ("/wavechain/markers", "visualization_msgs/msg/MarkerArray"),
            ("/wavechain/error", "std_msgs/msg/Float64MultiArray"),
            ("/clock", "rosgraph_msgs/msg/Clock"),
        ] {
            let ms = of(t);
            assert_eq!(ms.len(), frames.len(), "{t}");
            assert!(ms.iter().all(|m| m["schema"] == schema), "{t}");
        }
        let rosout = of("/rosout");
        assert!(
            rosout.iter().any(|r| r["msg"].as_str().is_some_and(|m| m.contains("drop")) && r["level"] == 30),
            "{rosout:?}"
        );
    });
}

#[test]
fn run_ros2_reaches_a_cyclonedds_peer_and_leaves_the_trajectory_unchanged() {
    prerequisites();
    let _turn = paced_run_turn();
    watchdog(300, "run --ros2", || {
        let base = scratch("ros2-run");
        let (dir, reference) = (base.join("run"), base.join("sim"));
        // Paced at the wall clock: the run lasts its simulated ~3 s, and the node (which
        // does not wait for subscribers in `run`) has frames to publish once discovered.
        let got = with_peer(
            &domain(1),
            &[
                "run",
                "--preset",
                "knot",
                "--agents",
                "12",
                "--runtime.real-time-factor",
                "1",
                "--out",
                s(&dir),
                "--ros2",
            ],
        );
        let frames = npy_frames(&dir);
        let stamps = frame_stamps("knot", &[("agents", "12"), ("runtime.real_time_factor", "1")]);
        let chain = got.by_topic.get("chain").cloned().unwrap_or_default();
        let seen = frames_of(&chain, &frames, &stamps);
        assert!(seen.len() >= 5, "only {} of {} frames received", seen.len(), frames.len());
        assert_eq!(seen.last(), Some(&(frames.len() - 1)), "the run's last frame is published at its end");
        assert!(dir.join("trajectory.ros2.mcap").is_file(), "run --ros2 writes the bag");
        // The node only reads the board: the trajectory is the simulator's, bit for bit.
        ok(&wavechain(&["simulate", "--preset", "knot", "--agents", "12", "--out", s(&reference)]));
        assert!(npy_frames(&reference) == frames, "run --ros2 changed the trajectory");
    });
}

#[test]
fn run_ros2_serve_re_forms_the_chain_into_a_path_a_cyclonedds_peer_publishes() {
    prerequisites();
    let _turn = paced_run_turn();
    watchdog(300, "run --ros2 --serve", || {
        let dir = scratch("ros2-serve").join("run");
        // The peer: once the line has formed, a 1-pose Path (refused), then a circle of
        // radius 0.7 sampled at 200 points; SIGINT 1.5 s after the circle's arrival.
        let got = with_peer_driving(
            &domain(2),
            &["--serve-circle", "0.7", "200"],
            &[
                "run",
                "--preset",
                "line",
                "--agents",
                "50",
                "--refine",
                "discrete",
                "--duration-secs",
                "60",
                "--record-stride",
                "1",
                "--out",
                s(&dir),
                "--ros2",
                "--serve",
            ],
        );
        let logs: Vec<(u64, String)> = got
            .by_topic
            .get("rosout")
            .map(|v| {
                v.iter()
                    .map(|m| (m["level"].as_u64().unwrap_or(0), m["msg"].as_str().unwrap_or("").to_string()))
                    .collect()
            })
            .unwrap_or_default();
        let has = |level: u64, prefix: &str| logs.iter().any(|(l, m)| *l == level && m.starts_with(prefix));
        assert!(has(40, "target refused: a target needs at least 2 poses, got 1"), "no refusal ERROR: {logs:?}");
        assert!(has(20, "target accepted: leg 1,"), "no INFO for the circle's leg: {logs:?}");
        assert!(has(20, "leg 1 arrived"), "no INFO for the circle's arrival: {logs:?}");
        assert!(!has(20, "target accepted: leg 2"), "a third leg: {logs:?}");
        let chain = got.by_topic.get("chain").map(Vec::len).unwrap_or(0);
        assert!(chain > 0, "no pose array reached the peer");

        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("summary.json")).unwrap_or_else(|e| panic!("summary.json: {e}")),
        )
        .unwrap_or_else(|e| panic!("summary.json: {e}"));
        assert_eq!(summary["recording"]["ended"], "interrupted", "{summary}");
        let legs = summary["legs"].as_array().unwrap_or_else(|| panic!("no legs in {summary}"));
        assert_eq!(legs.len(), 2, "the line and the circle only (the malformed Path is no leg): {summary}");
        let (line, circle) =
            (legs[0]["window_max"].as_f64().unwrap_or(f64::NAN), legs[1]["window_max"].as_f64().unwrap_or(f64::NAN));
        assert!(line > 0.0 && line < 1e-3, "the line's window error {line} (it held its formation)");
        assert!(circle > 0.0 && circle < 1e-3, "the circle's window error {circle}");
        assert!(dir.join("leg_1.csv").is_file() && dir.join("trajectory.ros2.mcap").is_file());

        // A figure, not a check.
        let t_arrive_secs = 2.0;
        let wall = got.by_topic.get("served").and_then(|v| v[0]["wall_secs"].as_f64()).unwrap_or(f64::NAN);
        eprintln!(
            "served over ROS 2: circle published -> its arrival INFO in {wall:.3} s of wall clock \
             (t_arrive_secs + 1 s = {:.3} s); window errors line {line:e}, circle {circle:e}",
            t_arrive_secs + 1.0
        );

        // Nothing left behind: the orchestrator's shared memory.
        let pid = got.by_topic.get("exit").and_then(|v| v[0]["pid"].as_u64()).unwrap_or_else(|| panic!("no pid"));
        let tag = format!("wcrun-{pid}-");
        assert!(shm_files_with(&tag).is_empty(), "leftover files {:?}", shm_files_with(&tag));
    });
}

/// The inodes of the UDP sockets process `pid` holds (its fds against its namespace's
/// /proc/PID/net/udp and udp6); `None` once it is gone.
fn udp_sockets(pid: u32) -> Option<Vec<String>> {
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?;
    let inodes: Vec<String> = fds
        .flatten()
        .filter_map(|e| std::fs::read_link(e.path()).ok())
        .filter_map(|l| {
            l.to_string_lossy().strip_prefix("socket:[").and_then(|r| r.strip_suffix(']')).map(str::to_string)
        })
        .collect();
    let mut table = String::new();
    for f in ["udp", "udp6"] {
        table.push_str(&std::fs::read_to_string(format!("/proc/{pid}/net/{f}")).ok()?);
    }
    // Column 10 of each row is the socket's inode.
    let udp: std::collections::BTreeSet<&str> =
        table.lines().skip(1).filter_map(|l| l.split_whitespace().nth(9)).collect();
    Some(inodes.into_iter().filter(|i| udp.contains(i.as_str())).collect())
}

/// Samples the UDP sockets of `child` until it exits or `until`; the number of samples
/// taken and the most sockets seen at once.
fn watch_udp(child: &mut std::process::Child, until: Instant) -> (usize, usize) {
    let (mut samples, mut most) = (0, 0);
    while Instant::now() < until {
        if child.try_wait().ok().flatten().is_some() {
            break;
        }
        if let Some(s) = udp_sockets(child.id()) {
            samples += 1;
            most = most.max(s.len());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    (samples, most)
}

#[test]
fn without_ros2_a_simulate_opens_no_udp_socket_and_with_it_one_does() {
    prerequisites();
    let _turn = paced_run_turn();
    watchdog(240, "no DDS without --ros2", || {
        let dir = scratch("ros2-off");
        // Long enough to be watched many times: N = 3000.
        let mut off = Command::new(wavechain_exe())
            .args(["simulate", "--preset", "knot", "--agents", "3000", "--no-mcap", "--out", s(&dir.join("off"))])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{e}"));
        let (samples, most) = watch_udp(&mut off, Instant::now() + Duration::from_secs(180));
        let status = off.wait().unwrap_or_else(|e| panic!("{e}"));
        assert!(status.success(), "simulate: {status}");
        assert!(samples >= 5, "the simulate ended before it could be watched ({samples} samples)");
        assert_eq!(most, 0, "a simulate without --ros2 opened a UDP socket");
        // The same watch sees the node's sockets: in a namespace of its own, where it
        // waits for a subscriber (up to 60 s) and is stopped once seen.
        let mut on = Command::new("unshare")
            .args(["--net", "sh", "-c", "ip link set lo up && exec \"$@\"", "sh"])
            .arg(wavechain_exe())
            .args(["simulate", "--preset", "knot", "--agents", "12", "--out", s(&dir.join("on")), "--ros2"])
            .env("ROS_DOMAIN_ID", domain(2))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{e}"));
        // `unshare` execs sh, which execs wavechain: the pid stays the child's.
        let until = Instant::now() + Duration::from_secs(60);
        let mut most = 0;
        while Instant::now() < until && most == 0 {
            most = udp_sockets(on.id()).map_or(0, |s| s.len());
            std::thread::sleep(Duration::from_millis(20));
        }
        // Safety: kill on our own child's pid.
        unsafe { libc::kill(on.id() as i32, libc::SIGTERM) };
        let _ = on.wait();
        assert!(most > 0, "simulate --ros2 opened no UDP socket the watch could see");
    });
}

/// `cargo tree -p PKG -e normal` (offline): the packages in its normal dependency graph.
fn normal_dependencies(pkg: &str) -> std::collections::BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| env!("CARGO").to_string());
    let out = Command::new(cargo)
        .args(["tree", "--offline", "-p", pkg, "-e", "normal", "--prefix", "none"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap_or_else(|e| panic!("cargo tree: {e}"));
    assert!(out.status.success(), "cargo tree -p {pkg}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn the_robot_binaries_do_not_link_dds() {
    let dds = ["rustdds", "ros2-client", "tokio", "cdr-encoding"];
    let robot = normal_dependencies("wavechain-agent");
    assert!(robot.contains("iceoryx2"), "the robot's tree lacks its transport: {robot:?}");
    for p in dds {
        assert!(!robot.contains(p), "wavechain-agent (the robot binaries) depends on {p}");
    }
    // The same query finds them where they are.
    let orchestrator = normal_dependencies("wavechain");
    for p in dds {
        assert!(orchestrator.contains(p), "wavechain's tree lacks {p}: the check would not see it");
    }
}

#[test]
fn commands_that_do_not_publish_refuse_ros2_and_a_bad_domain_id_is_bad_input() {
    watchdog(120, "ros2 refusals", || {
        let dir = scratch("ros2-refuse");
        for args in [
            vec!["plan", "--ros2"],
            vec!["plan", "--ros2.enabled", "true"],
            vec!["conform", "--ros2"],
            vec!["bench", "--ros2", "--only", "sim", "--sizes", "10"],
        ] {
            let mut a = args.clone();
            let out_dir = dir.join(args[0]);
            a.extend(["--out", s(&out_dir)]);
            let out = wavechain(&a);
            assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
            assert!(String::from_utf8_lossy(&out.stderr).contains("does not publish on ROS 2"), "{args:?}");
            assert!(!out_dir.exists(), "{args:?} wrote its directory");
        }
        let out_dir = dir.join("sim");
        let out = Command::new(wavechain_exe())
            .args(["simulate", "--preset", "line", "--agents", "10", "--ros2", "--out", s(&out_dir)])
            .env("ROS_DOMAIN_ID", "233")
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("ROS_DOMAIN_ID=233"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(!out_dir.exists(), "simulate ran despite the bad domain id");
        let out = wavechain(&["simulate", "--ros2", "--ros2.namespace", "chain", "--out", s(&out_dir)]);
        assert_eq!(out.status.code(), Some(2));
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("ros2.namespace"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    });
}
