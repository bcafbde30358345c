//! A served chain ended by SIGINT (its own test binary: the interrupt flag is
//! process-wide): the recording kept with every output, the accepted leg in it, the
//! simulator's replay of it bit-identical, nothing left behind. Under a watchdog.

mod support;

use std::sync::mpsc;
use std::time::Duration;

use support::*;
use wavechain::execute::{serve_multiprocess, serve_setup};
use wavechain::runtime::{RobotBin, ServeEvent, ServeOptions};
use wavechain::sim::simulate;
use wavechain::Setup;

#[test]
fn sigint_ends_a_served_run_with_its_outputs_kept_and_nothing_left() {
    watchdog(300, "served run, SIGINT", || {
        let scenario = support::scenario(
            "line",
            &[("agents", "20"), ("duration_secs", "60"), ("record_stride", "1"), ("runtime.real_time_factor", "1")],
        );
        let (mut setup, rtf) = serve_setup(scenario).unwrap_or_else(|e| panic!("{e}"));
        let opts = ServeOptions::paced(&setup, rtf);
        let dir = scratch("serve-sigint");
        let (target_tx, target_rx) = mpsc::channel();
        let (event_tx, event_rx) = mpsc::channel();
        // A wave of a target (a sine over the line's span), then SIGINT once the chain
        // is on its way there: the source stays open, only the signal ends the run.
        let feeder = std::thread::spawn(move || {
            wait_for(&event_rx, "leg 0's arrival", |e| matches!(e, ServeEvent::Arrived { leg: 0, .. }));
            let wave: Vec<[f64; 3]> =
                (0..50).map(|i| i as f64 / 49.0).map(|x| [x, 0.2 * (std::f64::consts::TAU * x).sin(), 0.0]).collect();
            target_tx.send(wave).unwrap_or_else(|e| panic!("{e}"));
            let accepted = wait_for(&event_rx, "the wave's verdict", |e| {
                matches!(e, ServeEvent::Accepted { .. } | ServeEvent::Refused(_))
            });
            // Not a timed check: only so that the chain is some way into the new leg.
            std::thread::sleep(Duration::from_millis(500));
            // kill(2) on this very process, whose handlers the serve installed.
            let rc = unsafe { libc::kill(libc::getpid(), libc::SIGINT) };
            assert_eq!(rc, 0, "kill(SIGINT)");
            (accepted, target_tx)
        });
        let mut events = |e: ServeEvent| {
            let _ = event_tx.send(e);
        };
        let ex =
            serve_multiprocess(&mut setup, &dir, RobotBin::Exe(wavechain_exe()), true, &target_rx, &opts, &mut events)
                .unwrap_or_else(|e| panic!("serve: {e:#}"));
        let (accepted, _source) = feeder.join().unwrap_or_else(|_| panic!("the feeder panicked"));
        assert!(ex.result.is_ok(), "an interrupted served run ends cleanly: {:?}", ex.result);
        let ServeEvent::Accepted { leg: 1, handover_step, .. } = accepted else {
            panic!("the wave was not accepted: {accepted:?}")
        };
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("summary.json")).unwrap_or_else(|e| panic!("summary.json: {e}")),
        )
        .unwrap_or_else(|e| panic!("summary.json: {e}"));
        assert_eq!(summary["recording"]["ended"], "interrupted", "{summary}");
        assert_eq!(summary["error"]["window_start_secs"].as_f64(), Some(setup.t_of(setup.windows.bounds[0][0])));
        assert_eq!(summary["legs"].as_array().map(Vec::len), Some(2), "{summary}");
        for f in ["trajectory.csv", "trajectory.npy", "plan.csv", "scenario.json", "leg_1.csv", "trajectory.mcap"] {
            assert!(dir.join(f).is_file(), "{f} missing after SIGINT");
        }
        assert!(!dir.join("final_state.bin").exists(), "an interrupted run has no one final step");
        let last = summary["recording"]["recorded_through_step"].as_u64().unwrap_or(0);
        assert!(last >= handover_step && last < setup.steps, "recorded through step {last}: {summary}");

        // What was recorded is what the simulator makes of the recorded legs, bit for bit.
        let sim = simulate(&Setup::new(setup.scenario.clone()).unwrap_or_else(|e| panic!("{e}")), &mut |_| {});
        let (shape, run) = wavechain::record::Recording::read_npy(&dir.join("trajectory.npy"))
            .unwrap_or_else(|e| panic!("trajectory.npy: {e}"));
        assert_eq!(shape[0] as u64, last + 1, "every step through {last} recorded: shape {shape:?}");
        let sim_bits: Vec<u64> = sim.recording.positions.iter().flatten().map(|x| x.to_bits()).collect();
        let run_bits: Vec<u64> = run.iter().map(|x| x.to_bits()).collect();
        assert!(run_bits.len() <= sim_bits.len());
        assert!(run_bits == sim_bits[..run_bits.len()], "the interrupted run and the simulator's replay differ");
        let me = std::process::id();
        assert_eq!(children_of(me), Vec::<u32>::new(), "robots left running");
        let tag = format!("wcrun-{me}-");
        assert!(shm_files_with(&tag).is_empty(), "leftover files {:?}", shm_files_with(&tag));
    });
}
