//! Watching runs: `trajectory.mcap` read back with the `mcap` crate, the live view
//! (`run --live`) through a plain WebSocket client speaking the Foxglove protocol, and the
//! report's animation.

mod support;

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use foxglove::messages::SceneUpdate;
use foxglove::Decode;
use support::*;
use wavechain::record::Recording;

/// trajectory.npy as frames of positions.
fn npy_frames(dir: &Path) -> Vec<Vec<[f64; 3]>> {
    let (shape, v) = Recording::read_npy(&dir.join("trajectory.npy")).unwrap_or_else(|e| panic!("{e}"));
    let n = shape[1];
    v.chunks_exact(3 * n).map(|f| f.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()).collect()
}

fn sphere_positions(scene: &SceneUpdate) -> Vec<[f64; 3]> {
    let robots = scene.entities.iter().find(|e| e.id == "robots").unwrap_or_else(|| panic!("no robots entity"));
    robots
        .spheres
        .iter()
        .map(|s| {
            let p = s.pose.as_ref().and_then(|p| p.position.as_ref()).unwrap_or_else(|| panic!("sphere without pose"));
            [p.x, p.y, p.z]
        })
        .collect()
}

fn bits(v: &[[f64; 3]]) -> Vec<u64> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn trajectory_mcap_reads_back_with_the_mcap_crate_bit_for_bit() {
    watchdog(180, "mcap", || {
        let dir = scratch("mcap").join("run");
        ok(&wavechain(&["simulate", "--preset", "knot", "--agents", "30", "--out", s(&dir)]));
        let bytes = std::fs::read(dir.join("trajectory.mcap")).unwrap_or_else(|e| panic!("trajectory.mcap: {e}"));
        let frames = npy_frames(&dir);
        let scenario: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("scenario.json")).unwrap_or_default())
                .unwrap_or_default();
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap_or_default())
                .unwrap_or_default();
        assert_eq!(scenario["agents"], 30);
        let dt = summary["dt_secs"].as_f64().unwrap_or(0.0);
        let mut counts = std::collections::BTreeMap::<String, usize>::new();
        let mut scenes = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap_or_else(|e| panic!("{e}")) {
            let m = m.unwrap_or_else(|e| panic!("{e}"));
            *counts.entry(m.channel.topic.clone()).or_default() += 1;
            if m.channel.topic == "/chain" {
                let schema = m.channel.schema.as_ref().unwrap_or_else(|| panic!("/chain has no schema"));
                assert_eq!(schema.name, "foxglove.SceneUpdate");
                assert_eq!(schema.encoding, "protobuf");
                assert_eq!(m.channel.message_encoding, "protobuf");
                scenes.push((m.log_time, SceneUpdate::decode(&m.data[..]).unwrap_or_else(|e| panic!("{e}"))));
            } else {
                assert_eq!(m.channel.message_encoding, "json", "{}", m.channel.topic);
                let schema = m.channel.schema.as_ref().unwrap_or_else(|| panic!("{} has no schema", m.channel.topic));
                assert_eq!(schema.encoding, "jsonschema");
            }
        }
        assert_eq!(counts.get("/chain"), Some(&frames.len()), "{counts:?}");
        assert_eq!(counts.get("/error"), Some(&frames.len()), "{counts:?}");
        assert_eq!(counts.get("/plan"), Some(&frames.len()), "{counts:?}");
        let stride = summary["record_stride"].as_u64().unwrap_or(1);
        let steps = summary["steps"].as_u64().unwrap_or(0);
        for (f, (log_time, scene)) in scenes.iter().enumerate() {
            assert_eq!(
                bits(&sphere_positions(scene)),
                bits(&frames[f]),
                "frame {f}: positions differ from trajectory.npy"
            );
            let step = (f as u64 * stride).min(steps);
            assert_eq!(*log_time, (step as f64 * dt * 1e9).round() as u64, "frame {f}: not at simulated time");
            let target = scene.entities.iter().find(|e| e.id == "target").unwrap_or_else(|| panic!("no target"));
            assert!(target.lines.first().is_some_and(|l| l.points.len() > 100), "frame {f}: no target curve");
        }

        // --no-mcap: no file.
        let off = dir.with_file_name("off");
        ok(&wavechain(&["simulate", "--preset", "knot", "--agents", "30", "--no-mcap", "--out", s(&off)]));
        assert!(!off.join("trajectory.mcap").exists());
        assert!(off.join("trajectory.npy").exists());
        let _ = std::fs::remove_dir_all(dir.parent().unwrap_or(&dir));
    });
}

/// The address the child printed ("live view: ws://ADDR ...") on stderr; the rest of
/// its stderr is drained by a thread.
fn live_addr(child: &mut std::process::Child) -> String {
    let stderr = child.stderr.take().unwrap_or_else(|| panic!("no stderr"));
    let mut lines = BufReader::new(stderr).lines();
    for line in lines.by_ref() {
        let line = line.unwrap_or_default();
        if let Some(rest) = line.strip_prefix("live view: ws://") {
            let addr = rest.split_whitespace().next().unwrap_or_default().to_string();
            std::thread::spawn(move || for _ in lines {});
            return addr;
        }
    }
    panic!("the run never printed its live address");
}

/// Connect, negotiate the Foxglove subprotocol, subscribe to `/chain`, return the first
/// scene message.
fn first_live_scene(addr: &str) -> SceneUpdate {
    use tungstenite::client::IntoClientRequest;
    use tungstenite::Message;
    let stream = TcpStream::connect(addr).unwrap_or_else(|e| panic!("connect {addr}: {e}"));
    stream.set_read_timeout(Some(Duration::from_secs(30))).unwrap_or_else(|e| panic!("{e}"));
    let mut req = format!("ws://{addr}/").into_client_request().unwrap_or_else(|e| panic!("{e}"));
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap_or_else(|e| panic!("{e}")));
    let (mut ws, resp) = tungstenite::client::client(req, stream).unwrap_or_else(|e| panic!("handshake: {e}"));
    let proto = resp.headers().get("Sec-WebSocket-Protocol").and_then(|v| v.to_str().ok()).unwrap_or_default();
    assert_eq!(proto, "foxglove.sdk.v1", "subprotocol not negotiated");
    let mut subscribed = false;
    loop {
        match ws.read().unwrap_or_else(|e| panic!("reading the live view: {e}")) {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap_or_default();
                if v["op"] == "advertise" && !subscribed {
                    let chain = v["channels"]
                        .as_array()
                        .and_then(|c| c.iter().find(|c| c["topic"] == "/chain"))
                        .unwrap_or_else(|| panic!("no /chain advertised: {t}"));
                    assert_eq!(chain["schemaName"], "foxglove.SceneUpdate");
                    let sub =
                        serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": chain["id"]}]});
                    ws.send(Message::Text(sub.to_string().into())).unwrap_or_else(|e| panic!("{e}"));
                    subscribed = true;
                }
            }
            Message::Binary(b) if subscribed && b.first() == Some(&1) && b.len() > 13 => {
                // op 1 (message data), subscription id (u32), log time (u64), payload.
                assert_eq!(u32::from_le_bytes([b[1], b[2], b[3], b[4]]), 1);
                let _ = ws.close(None);
                return SceneUpdate::decode(&b[13..]).unwrap_or_else(|e| panic!("decoding the scene: {e}"));
            }
            _ => {}
        }
    }
}

#[test]
fn run_live_serves_the_chain_over_the_foxglove_protocol_and_changes_nothing() {
    watchdog(400, "run --live", || {
        let base = scratch("live");
        let (watched, plain) = (base.join("watched"), base.join("plain"));
        let args = ["run", "--preset", "circle", "--agents", "40", "--duration-secs", "30", "--robots", "self"];
        let mut child = Command::new(wavechain_exe())
            .args(args)
            .args(["--out", s(&watched), "--live", "127.0.0.1:0"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{e}"));
        let addr = live_addr(&mut child);
        let scene = first_live_scene(&addr);
        let status = child.wait().unwrap_or_else(|e| panic!("{e}"));
        assert!(status.success(), "the watched run failed: {status}");
        let live = sphere_positions(&scene);
        assert_eq!(live.len(), 40);
        let frames = npy_frames(&watched);
        assert!(
            frames.iter().any(|f| bits(f) == bits(&live)),
            "the live scene's positions are not a frame of the run's board recording"
        );
        // The listening socket is gone with the run.
        assert!(TcpStream::connect(&addr).is_err(), "the live view still listens on {addr}");

        let mut plain_args = args.to_vec();
        plain_args.extend(["--out", s(&plain)]);
        ok(&wavechain(&plain_args));
        let a = std::fs::read(watched.join("trajectory.npy")).unwrap_or_default();
        let b = std::fs::read(plain.join("trajectory.npy")).unwrap_or_default();
        assert!(!a.is_empty() && a == b, "watching the run changed its trajectory");
        let _ = std::fs::remove_dir_all(&base);
    });
}

/// One message data a client received: its topic, log time, the step of `/error`, and
/// the positions (as bits) of `/chain`.
#[derive(Debug)]
struct Received {
    topic: String,
    log_time: u64,
    step: Option<u64>,
    positions: Option<Vec<u64>>,
}

/// The independent peer: `tests/process/live_client.py` (the `websockets` package and
/// Foxglove's published protobuf schemas, installed by `.ci/run`) subscribed to every
/// channel until the server closes. A missing package fails the test.
fn python_client(addr: &str) -> Vec<Received> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/process/live_client.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(format!("ws://{addr}/"))
        .arg("240")
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "python3 {}: {e} (the live-view tests need python3; .ci/run installs its packages)",
                script.display()
            )
        });
    assert!(
        out.status.success(),
        "the Python client failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap_or_else(|e| panic!("client line {l:?}: {e}"));
            Received {
                topic: v["topic"].as_str().unwrap_or_default().to_string(),
                log_time: v["log_time"].as_u64().unwrap_or_else(|| panic!("no log_time: {l}")),
                step: v["step"].as_u64(),
                positions: v["positions"].as_array().map(|a| {
                    a.iter()
                        .flat_map(|p| p.as_array().cloned().unwrap_or_default())
                        .filter_map(|x| x.as_u64())
                        .collect()
                }),
            }
        })
        .collect()
}

/// Run `args` (a command with `--live 127.0.0.1:0` streaming DIR's recording), receive it
/// with the Python client, and check what arrived against `dir`'s recording: every frame
/// the documented pace sends (at least one per 1/30 s of simulated time, one per slot
/// but the last, the last always), in order, each scene's positions bit for bit those of
/// trajectory.npy at its step, `/error` for the same steps. Returns the frames received.
fn check_stream_of_recording(args: &[&str], dir: &Path) -> usize {
    let mut child = Command::new(wavechain_exe())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let addr = live_addr(&mut child);
    let got = python_client(&addr);
    let status = child.wait().unwrap_or_else(|e| panic!("{e}"));
    assert!(status.success(), "{args:?} failed: {status}");

    let frames = npy_frames(dir);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap_or_default())
            .unwrap_or_default();
    let (dt, stride, steps) = (
        summary["dt_secs"].as_f64().unwrap_or(0.0),
        summary["record_stride"].as_u64().unwrap_or(1),
        summary["steps"].as_u64().unwrap_or(0),
    );
    let recorded: Vec<u64> = (0..=steps).filter(|k| k % stride == 0 || *k == steps).collect();
    assert_eq!(recorded.len(), frames.len());
    let t_ns = |k: u64| (k as f64 * dt * 1e9).round() as u64;
    let frame_of = |log_time: u64| {
        recorded
            .iter()
            .position(|&k| t_ns(k) == log_time)
            .unwrap_or_else(|| panic!("{log_time} ns is no recorded step"))
    };
    let chain: Vec<&Received> = got.iter().filter(|m| m.topic == "/chain").collect();
    let sent: Vec<usize> = chain.iter().map(|m| frame_of(m.log_time)).collect();
    assert!(sent.windows(2).all(|w| w[0] < w[1]), "frames out of order or repeated: {sent:?}");
    assert_eq!(sent.first(), Some(&0), "the first frame is missing");
    assert_eq!(sent.last(), Some(&(frames.len() - 1)), "the last frame is missing");
    // The pace, as docs/live-view.md states it: 1/30 s slots of simulated time.
    let slot = |f: usize| (recorded[f] as f64 * dt * 30.0).floor() as i64;
    for f in 0..frames.len() {
        assert!(sent.iter().any(|&g| slot(g) == slot(f)), "no frame of the 1/30 s of simulated time of frame {f}");
    }
    let body = &sent[..sent.len() - 1];
    assert!(body.windows(2).all(|w| slot(w[0]) < slot(w[1])), "more than one frame in a 1/30 s slot: {sent:?}");
    for (m, &f) in chain.iter().zip(&sent) {
        assert_eq!(
            m.positions.as_deref(),
            Some(&bits(&frames[f])[..]),
            "frame {f}: positions differ from trajectory.npy"
        );
    }
    let errors: Vec<u64> = got.iter().filter(|m| m.topic == "/error").filter_map(|m| m.step).collect();
    let sent_steps: Vec<u64> = sent.iter().map(|&f| recorded[f]).collect();
    assert_eq!(errors, sent_steps, "/error does not carry the frames /chain does");
    assert!(got.iter().filter(|m| m.topic == "/error").all(|m| m.log_time == t_ns(m.step.unwrap_or(u64::MAX))));
    sent.len()
}

#[test]
fn replay_and_simulate_live_stream_every_frame_at_the_documented_pace_to_a_python_client() {
    watchdog(420, "replay --live", || {
        let dir = scratch("replay").join("run");
        // 50 robots: 589 frames over 3 s of simulated time, 1/196 s apart.
        let sim = ["simulate", "--preset", "circle", "--agents", "50", "--out", s(&dir), "--no-mcap"];
        let mut live_sim = sim.to_vec();
        live_sim.extend(["--live", "127.0.0.1:0"]);
        let n = check_stream_of_recording(&live_sim, &dir);
        assert!(npy_frames(&dir).len() > 500, "the recording is too short to test the pace");
        // 3 s of simulated time at 30 a second, and the last.
        assert!(n >= 90, "{n} frames");
        let replayed = check_stream_of_recording(&["replay", s(&dir), "--live", "127.0.0.1:0"], &dir);
        assert_eq!(replayed, n, "replay and simulate --live sent different frames");
        let _ = std::fs::remove_dir_all(dir.parent().unwrap_or(&dir));
    });
}

#[test]
fn a_live_port_in_use_is_a_clear_error() {
    watchdog(60, "live port in use", || {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
        let addr = taken.local_addr().unwrap_or_else(|e| panic!("{e}")).to_string();
        let dir = scratch("inuse").join("run");
        let out = wavechain(&["simulate", "--preset", "line", "--agents", "10", "--out", s(&dir), "--live", &addr]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(&addr) && err.contains("cannot listen"), "{err}");
        assert!(!dir.exists(), "a run was written although the live view could not start");
    });
}

#[test]
fn report_of_a_knot_run_writes_a_bounded_animation() {
    watchdog(240, "animation", || {
        let dir = scratch("anim").join("run");
        ok(&wavechain(&["simulate", "--preset", "knot", "--agents", "30", "--out", s(&dir)]));
        ok(&wavechain(&["report", s(&dir)]));
        let file = dir.join("chain.png");
        let size = std::fs::metadata(&file).unwrap_or_else(|e| panic!("chain.png: {e}")).len();
        assert!(size < 5 * 1024 * 1024, "chain.png is {size} bytes");
        let decoder = png::Decoder::new(BufReader::new(std::fs::File::open(&file).unwrap_or_else(|e| panic!("{e}"))));
        let mut reader = decoder.read_info().unwrap_or_else(|e| panic!("{e}"));
        let actl = reader.info().animation_control.unwrap_or_else(|| panic!("chain.png is not animated"));
        let recorded = npy_frames(&dir).len();
        assert_eq!(actl.num_frames as usize, recorded.min(wavechain::report::animation::MAX_FRAMES));
        assert!(actl.num_frames <= 150 && actl.num_frames > 10, "{} frames", actl.num_frames);
        // Every frame decodes, and the frames differ (the chain moves).
        let mut buf = vec![0; reader.output_buffer_size()];
        let (mut first, mut last) = (Vec::new(), Vec::new());
        for i in 0..actl.num_frames {
            reader.next_frame(&mut buf).unwrap_or_else(|e| panic!("frame {i}: {e}"));
            if i == 0 {
                first = buf.clone();
            }
            last.clone_from(&buf);
        }
        assert_ne!(first, last, "the animation does not move");
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap_or_default();
        assert!(md.contains("](chain.png)"), "report.md does not show the animation");
        let _ = std::fs::remove_dir_all(dir.parent().unwrap_or(&dir));
    });
}
