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
