//! A served chain (`execute::serve_multiprocess`, `Swarm::serve`) on real processes: a
//! line chain paced at real time re-formed into a circle sent while it runs, bad targets
//! refused with the formation kept, the accepted leg in `summary.json`, the simulator's
//! replay of the recorded legs bit-identical, nothing left behind. Under a watchdog.

mod support;

use std::sync::mpsc;
use std::time::Duration;

use support::*;
use wavechain::execute::{serve_multiprocess, serve_setup};
use wavechain::runtime::{RobotBin, ServeEvent, ServeOptions};
use wavechain::serve::TargetError;
use wavechain::sim::simulate;
use wavechain::Setup;

/// The circle of radius 0.7 about (0.5, 0.5), sampled at 200 points.
fn circle() -> Vec<[f64; 3]> {
    (0..200)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / 200.0;
            [0.5 + 0.7 * a.cos(), 0.5 + 0.7 * a.sin(), 0.0]
        })
        .collect()
}

/// The positions in a run directory's `trajectory.npy` (frames x N x 3, f64 LE).
fn npy_positions(path: &std::path::Path) -> Vec<u64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..6], b"\x93NUMPY", "{}: not an npy file", path.display());
    let header = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    bytes[10 + header..].chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect()
}

#[test]
fn a_served_line_chain_re_forms_into_a_circle_sent_while_it_runs() {
    watchdog(400, "served line chain", || {
        let scenario = support::scenario(
            "line",
            &[
                ("agents", "50"),
                ("refine", "discrete"),
                ("duration_secs", "12"),
                ("record_stride", "1"),
                ("runtime.real_time_factor", "1"),
            ],
        );
        let (mut setup, rtf) = serve_setup(scenario).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rtf, 1.0, "the pace is the scenario's real_time_factor");
        assert_eq!(setup.scenario.runtime.real_time_factor, 0.0, "the robots step in lockstep");
        let opts = ServeOptions::paced(&setup, rtf);
        let dir = scratch("serve-circle");
        let (target_tx, target_rx) = mpsc::channel();
        let (event_tx, event_rx) = mpsc::channel();
        // The feeder: once the line has formed, two bad targets (refused while the chain
        // holds the line), a moment of holding, the circle, then the source closes (the
        // run ends after the circle's window).
        let feeder = std::thread::spawn(move || {
            wait_for(&event_rx, "leg 0's arrival", |e| matches!(e, ServeEvent::Arrived { leg: 0, .. }));
            target_tx.send(vec![[0.0; 3]]).unwrap_or_else(|e| panic!("{e}"));
            let mut bad = circle();
            bad[17][1] = f64::NAN;
            target_tx.send(bad).unwrap_or_else(|e| panic!("{e}"));
            let refused: Vec<ServeEvent> =
                (0..2).map(|_| wait_for(&event_rx, "a refusal", |e| matches!(e, ServeEvent::Refused(_)))).collect();
            // Not a timed check: only so that the line is held for a while first.
            std::thread::sleep(Duration::from_millis(300));
            let sent = std::time::Instant::now();
            target_tx.send(circle()).unwrap_or_else(|e| panic!("{e}"));
            let accepted = wait_for(&event_rx, "the circle's verdict", |e| {
                matches!(e, ServeEvent::Accepted { .. } | ServeEvent::Refused(_))
            });
            drop(target_tx);
            let arrived = wait_for(&event_rx, "leg 1's arrival", |e| matches!(e, ServeEvent::Arrived { leg: 1, .. }));
            // A figure, not a check: wall clock from sending the circle to its arrival step.
            eprintln!(
                "served: circle sent -> arrival step completed in {:.3} s of wall clock",
                sent.elapsed().as_secs_f64()
            );
            (accepted, refused, Some(arrived))
        });
        let mut events = |e: ServeEvent| {
            let _ = event_tx.send(e);
        };
        let ex =
            serve_multiprocess(&mut setup, &dir, RobotBin::Exe(wavechain_exe()), false, &target_rx, &opts, &mut events)
                .unwrap_or_else(|e| panic!("serve: {e:#}"));
        let (accepted, refused, arrived) = feeder.join().unwrap_or_else(|_| panic!("the feeder panicked"));
        assert!(ex.result.is_ok(), "the served run failed: {:?}", ex.result);
        let ServeEvent::Accepted { leg: 1, handover_step, arrive_step } = accepted else {
            panic!("the circle was not accepted: {accepted:?}")
        };
        assert_eq!(arrived, Some(ServeEvent::Arrived { leg: 1, step: arrive_step }));
        assert_eq!(refused[0], ServeEvent::Refused(TargetError::TooFewPoints(1)));
        assert!(matches!(refused[1], ServeEvent::Refused(TargetError::NotFinite { index: 17, .. })), "{refused:?}");
        assert_eq!(setup.legs.len(), 2, "only the circle became a leg");
        assert_eq!(setup.legs[1].handover_step, handover_step);

        // summary.json: the leg, its error against the circle within 1e-3 after arrival.
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("summary.json")).unwrap_or_else(|e| panic!("summary.json: {e}")),
        )
        .unwrap_or_else(|e| panic!("summary.json: {e}"));
        let legs = summary["legs"].as_array().unwrap_or_else(|| panic!("no legs in {summary}"));
        assert_eq!(legs.len(), 2, "{summary}");
        let window = legs[1]["window_max"].as_f64().unwrap_or(f64::NAN);
        assert!(window < 1e-3, "window error against the circle {window} (summary {summary})");
        assert!(window > 0.0, "the window error was not measured: {summary}");
        // The line held its formation until the hand-over (the refused targets did not touch it).
        let line_window = legs[0]["window_max"].as_f64().unwrap_or(f64::NAN);
        assert!(line_window < 1e-3, "window error against the line {line_window}");
        assert!(line_window > 0.0, "the line's window was not measured: {summary}");
        assert!(handover_step > setup.legs[0].handover_step + 20, "the circle took over at step {handover_step}");
        assert_eq!(summary["recording"]["ended"], "drained", "{summary}");
        // scenario.json has the leg, its points next to it.
        let sc: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("scenario.json")).unwrap_or_else(|e| panic!("scenario.json: {e}")),
        )
        .unwrap_or_else(|e| panic!("scenario.json: {e}"));
        assert_eq!(sc["legs"].as_array().map(Vec::len), Some(1), "{sc}");
        let (points, _) = wavechain_config::parse_points(
            &std::fs::read_to_string(dir.join("leg_1.csv")).unwrap_or_else(|e| panic!("leg_1.csv: {e}")),
            "leg_1.csv",
            "legs[0].target.file",
        )
        .unwrap_or_else(|e| panic!("{e:?}"));
        assert_eq!(points, circle(), "leg_1.csv holds the points sent");

        // The simulator replays the recorded legs (same hand-over step, same target) and
        // gives the run's frames bit for bit.
        let sim_setup = Setup::new(setup.scenario.clone()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sim_setup.legs.len(), 2);
        assert_eq!(sim_setup.legs[1].handover_step, handover_step);
        let sim = simulate(&sim_setup, &mut |_| {});
        let run = npy_positions(&dir.join("trajectory.npy"));
        let sim_bits: Vec<u64> = sim.recording.positions.iter().flatten().map(|x| x.to_bits()).collect();
        assert!(run.len() > 3 * 50 * usize::try_from(arrive_step).unwrap_or(0), "{} run values", run.len());
        assert!(run.len() <= sim_bits.len(), "{} run values, {} simulated", run.len(), sim_bits.len());
        eprintln!(
            "served: hand-over at step {handover_step}, arrival at {arrive_step}; window errors line {line_window:e}, \
             circle {window:e}; {} frames compared with the simulator",
            run.len() / (3 * 50)
        );
        let first_diff = run.iter().zip(&sim_bits).position(|(a, b)| a != b);
        assert_eq!(first_diff, None, "the served run and the simulator's replay differ (value index)");

        // Nothing left behind.
        let me = std::process::id();
        assert_eq!(children_of(me), Vec::<u32>::new(), "robots left running");
        let tag = format!("wcrun-{me}-");
        assert!(shm_files_with(&tag).is_empty(), "leftover files {:?}", shm_files_with(&tag));
    });
}

#[test]
fn serve_without_ros2_across_hosts_or_in_simulate_is_refused_with_exit_2() {
    let out_dir = scratch("serve-refused").join("run");
    let o = s(&out_dir);
    for (args, why) in [
        (vec!["run", "--preset", "line", "--serve", "--out", o], "--serve takes its targets from ROS 2"),
        (
            vec!["run", "--preset", "line", "--serve", "--ros2", "--hosts", "2", "--out", o],
            "a chain across hosts (--hosts or [hosts]) cannot be served",
        ),
        (vec!["simulate", "--preset", "line", "--serve", "--out", o], "--serve"),
    ] {
        let out = wavechain(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: stderr: {stderr}");
        assert!(stderr.contains(why), "{args:?}: stderr: {stderr}");
        assert!(!out_dir.exists(), "a refused --serve wrote {}", out_dir.display());
    }
}
