//! The multi-process runtime on real processes: bit-identity with the simulator,
//! concurrent runs, dead and hung robots, and cleanup. Every test runs under a watchdog.

mod support;

use std::time::Duration;

use support::*;
use wavechain::runtime::{RuntimeError, Swarm};
use wavechain::sim::simulate;
use wavechain::Setup;

/// Run through the runtime and the simulator; return (runtime recording, sim recording).
fn run_both(setup: &Setup, tag: &str) -> (wavechain::record::Recording, wavechain::record::Recording) {
    let dir = scratch(tag);
    let mut swarm = Swarm::launch(setup, &options(&dir)).unwrap_or_else(|e| panic!("{tag}: launch: {e}"));
    let prefix = swarm.domain().prefix().to_string();
    let pids = swarm.pids();
    swarm.run_to_end(&mut |_| {}).unwrap_or_else(|e| panic!("{tag}: {e}"));
    let (rec, last) = swarm.recording(setup);
    assert_eq!(last, setup.steps, "{tag}: not every step completed");
    let metrics = swarm.metrics();
    drop(swarm);
    assert_eq!(all_gone_within(&pids, 5.0), Ok(()), "{tag}: robots left running");
    assert!(shm_files_with(&prefix).is_empty(), "{tag}: leftover files {:?}", shm_files_with(&prefix));
    let sim = simulate(setup, &mut |_| {});
    assert_eq!(metrics, sim.metrics, "{tag}: per-robot accounting differs from the simulator");
    let _ = std::fs::remove_dir_all(&dir);
    (rec, sim.recording)
}

#[test]
fn run_is_bit_identical_to_simulate() {
    let cases: &[(&str, &str, &str)] = &[
        ("line", "3", "one-sided"),
        ("circle", "17", "two-sided"),
        ("knot", "40", "one-sided"),
        ("circle", "64", "one-sided"),
        ("knot", "25", "two-sided"),
    ];
    watchdog(300, "bit-identity", || {
        for (preset, n, method) in cases {
            let s = setup(preset, &[("agents", n), ("method", method)]);
            let tag = format!("{preset}-{n}-{method}");
            let (run, sim) = run_both(&s, &tag);
            assert_eq!(run.steps, sim.steps, "{tag}");
            assert_eq!(run.positions.len(), sim.positions.len(), "{tag}");
            for (i, (a, b)) in run.positions.iter().zip(&sim.positions).enumerate() {
                // Compare bits, not values: -0.0 vs 0.0 or a NaN would be a difference.
                let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "{tag}: frame {} agent {}: run {a:?} sim {b:?}", i / s.n_agents, i % s.n_agents);
            }
        }
    });
}

#[test]
fn robots_forked_from_the_template_and_robots_execed_one_by_one_make_the_same_run() {
    watchdog(240, "template and exec", || {
        for template in ["true", "false"] {
            let s = setup("knot", &[("agents", "24"), ("runtime.template", template)]);
            let tag = format!("start-template-{template}");
            let dir = scratch(&tag);
            let mut swarm = Swarm::launch(&s, &options(&dir)).unwrap_or_else(|e| panic!("{tag}: launch: {e}"));
            let prefix = swarm.domain().prefix().to_string();
            let pids = swarm.pids();
            // Either way every robot is this process's own child (forked ones re-parented
            // here as the template exited), one process per index.
            let mine = children_of(std::process::id());
            let mut distinct = pids.clone();
            distinct.sort_unstable();
            distinct.dedup();
            assert_eq!(distinct.len(), s.n_agents, "{tag}: pids {pids:?}");
            assert!(pids.iter().all(|p| mine.contains(p)), "{tag}: robots {pids:?}, children {mine:?}");
            swarm.run_to_end(&mut |_| {}).unwrap_or_else(|e| panic!("{tag}: {e}"));
            let (rec, last) = swarm.recording(&s);
            assert_eq!(last, s.steps, "{tag}");
            drop(swarm);
            assert_eq!(all_gone_within(&pids, 5.0), Ok(()), "{tag}: robots left running");
            assert!(shm_files_with(&prefix).is_empty(), "{tag}: leftover files {:?}", shm_files_with(&prefix));
            let sim = simulate(&s, &mut |_| {});
            assert_eq!(rec, sim.recording, "{tag}: the run differs from the simulator");
            let _ = std::fs::remove_dir_all(&dir);
        }
    });
}

#[test]
fn two_runs_at_once_do_not_interfere() {
    watchdog(240, "concurrent runs", || {
        let a = setup("circle", &[("agents", "30")]);
        let b = setup("knot", &[("agents", "30"), ("method", "two-sided")]);
        let (ra, rb) = std::thread::scope(|s| {
            let ha = s.spawn(|| run_both(&a, "conc-a"));
            let hb = s.spawn(|| run_both(&b, "conc-b"));
            (ha.join(), hb.join())
        });
        let (run_a, sim_a) = ra.unwrap_or_else(|_| panic!("run a panicked"));
        let (run_b, sim_b) = rb.unwrap_or_else(|_| panic!("run b panicked"));
        assert_eq!(run_a, sim_a);
        assert_eq!(run_b, sim_b);
    });
}

#[test]
fn library_can_step_pause_and_read_states() {
    watchdog(120, "step_to", || {
        let s = setup("circle", &[("agents", "12")]);
        let dir = scratch("step");
        let mut swarm = Swarm::launch(&s, &options(&dir)).unwrap_or_else(|e| panic!("{e}"));
        swarm.step_to(50).unwrap_or_else(|e| panic!("{e}"));
        // Paused exactly at step 50: nobody runs ahead of the budget.
        assert_eq!(swarm.progress(), 51);
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(swarm.progress(), 51, "robots ran past the budget");
        let states = swarm.states();
        let sim = simulate(&s, &mut |_| {});
        let frame = sim.recording.steps.iter().position(|&k| k == 50).unwrap_or_else(|| panic!("step 50 not recorded"));
        for (j, st) in states.iter().enumerate() {
            assert_eq!(st.position, sim.recording.at(frame, j), "robot {j} at step 50");
        }
        swarm.run_to_end(&mut |_| {}).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(swarm.progress(), s.steps + 1);
    });
}

#[test]
fn a_killed_robot_ends_the_run_with_its_name_and_leaves_nothing() {
    watchdog(120, "killed robot", || {
        let s = setup("circle", &[("agents", "20"), ("duration_secs", "60")]);
        let dir = scratch("kill");
        let mut swarm = Swarm::launch(&s, &options(&dir)).unwrap_or_else(|e| panic!("{e}"));
        let prefix = swarm.domain().prefix().to_string();
        let pids = swarm.pids();
        swarm.step_to(100).unwrap_or_else(|e| panic!("{e}"));
        swarm.signal_robot(7, libc::SIGKILL).unwrap_or_else(|e| panic!("{e}"));
        let err = swarm.run_to_end(&mut |_| {}).expect_err("a dead robot must end the run");
        match &err {
            RuntimeError::RobotDied { agent, pid, step, how } => {
                assert_eq!(*agent, 7, "{err}");
                assert_eq!(*pid, pids[7]);
                assert_eq!(*step, 100, "it died while paused at step 100");
                assert!(how.contains("signal 9"), "{how}");
            }
            other => panic!("expected RobotDied, got {other}"),
        }
        let (rec, last) = swarm.recording(&s);
        assert_eq!(last, 100);
        assert!(rec.frames() > 0, "what was recorded before the failure is kept");
        drop(swarm);
        assert_eq!(all_gone_within(&pids, 5.0), Ok(()));
        assert!(shm_files_with(&prefix).is_empty(), "leftovers: {:?}", shm_files_with(&prefix));
    });
}

#[test]
fn a_frozen_robot_is_reported_hung_within_the_deadline() {
    watchdog(120, "frozen robot", || {
        let s = setup("circle", &[("agents", "20"), ("duration_secs", "60"), ("runtime.step_deadline_secs", "1")]);
        let dir = scratch("freeze");
        let mut swarm = Swarm::launch(&s, &options(&dir)).unwrap_or_else(|e| panic!("{e}"));
        let prefix = swarm.domain().prefix().to_string();
        let pids = swarm.pids();
        swarm.step_to(10).unwrap_or_else(|e| panic!("{e}"));
        swarm.signal_robot(12, libc::SIGSTOP).unwrap_or_else(|e| panic!("{e}"));
        // Detected by the step deadline (1 s without progress), not by anything else; the
        // watchdog bounds how long that may take.
        let err = swarm.run_to_end(&mut |_| {}).expect_err("a frozen robot must end the run");
        match &err {
            RuntimeError::RobotHung { agent, state, secs, .. } => {
                assert_eq!(*agent, 12, "{err}");
                assert!(state.contains("stopped"), "{err}");
                assert!(*secs >= 1.0, "reported hung before the deadline: {err}");
            }
            other => panic!("expected RobotHung, got {other}"),
        }
        drop(swarm); // SIGKILL reaches a stopped process too
        assert_eq!(all_gone_within(&pids, 5.0), Ok(()));
        assert!(shm_files_with(&prefix).is_empty(), "leftovers: {:?}", shm_files_with(&prefix));
    });
}

#[test]
fn paced_mode_follows_the_wall_clock_and_slow_pacing_reproduces_lockstep() {
    watchdog(180, "paced", || {
        // Slow pacing (a step every 0.28 s of wall clock for 36 steps): every neighbour's
        // state arrives before its step's deadline, so the trajectory is the lockstep one,
        // bit for bit, and no sample is stale. The run cannot end before duration / factor.
        let s = setup("circle", &[("agents", "10"), ("duration_secs", "1"), ("runtime.real_time_factor", "0.1")]);
        let dir = scratch("paced");
        let mut swarm = Swarm::launch(&s, &options(&dir)).unwrap_or_else(|e| panic!("{e}"));
        swarm.run_to_end(&mut |_| {}).unwrap_or_else(|e| panic!("{e}"));
        let wall = swarm.running_secs();
        assert!(wall >= 0.95 * 1.0 / 0.1, "paced run took only {wall} s");
        let (paced, last) = swarm.recording(&s);
        assert_eq!(last, s.steps);
        let (_, stale, _) = swarm.counters();
        drop(swarm);
        assert_eq!(stale, 0, "stale samples under slow pacing");
        let lockstep = simulate(&s, &mut |_| {}).recording;
        assert_eq!(paced.positions.len(), lockstep.positions.len());
        for (i, (a, b)) in paced.positions.iter().zip(&lockstep.positions).enumerate() {
            let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "frame {} agent {}: paced {a:?} lockstep {b:?}", i / s.n_agents, i % s.n_agents);
        }
        // Absurdly fast pacing: every deadline has passed, robots use what they have.
        let s = setup("circle", &[("agents", "10"), ("runtime.real_time_factor", "1e6")]);
        let mut swarm = Swarm::launch(&s, &options(&dir)).unwrap_or_else(|e| panic!("{e}"));
        swarm.run_to_end(&mut |_| {}).unwrap_or_else(|e| panic!("{e}"));
        let (_, stale, _) = swarm.counters();
        assert!(stale > 0, "no stale samples at a real-time factor of 1e6");
    });
}

#[test]
fn post_arrival_feedback_is_bit_identical_in_the_runtime() {
    watchdog(240, "feedback bit-identity", || {
        let cases: &[(&str, &[(&str, &str)])] = &[
            ("knot", &[("post_arrival.damping", "0.02"), ("post_arrival.damping_substeps", "1")]),
            ("circle", &[("post_arrival.absorbing_leader", "true")]),
            (
                "circle",
                &[
                    ("post_arrival.damping", "0.05"),
                    ("post_arrival.damping_substeps", "1"),
                    ("post_arrival.absorbing_leader", "true"),
                ],
            ),
        ];
        for (preset, extra) in cases {
            let mut o: Vec<(&str, &str)> = vec![("agents", "25"), ("duration_secs", "4")];
            o.extend_from_slice(extra);
            let s = setup(preset, &o);
            let tag = format!("feedback-{preset}-{}", extra.len());
            let (run, sim) = run_both(&s, &tag);
            assert_eq!(run, sim, "{tag}: runtime and simulator differ");
        }
    });
}

#[test]
fn reformation_legs_are_bit_identical_in_the_runtime() {
    watchdog(240, "re-formation bit-identity", || {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/reformation.toml");
        let source = wavechain_config::Source {
            preset: None,
            file: Some(path),
            overrides: vec![("agents".into(), "20".into())],
        };
        let s = Setup::new(wavechain_config::load(&source).unwrap_or_else(|e| panic!("{e}")))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.legs.len(), 3);
        let dir = scratch("legs");
        let mut swarm = Swarm::launch(&s, &options(&dir)).unwrap_or_else(|e| panic!("{e}"));
        swarm.run_scenario(&s, &mut |_| {}).unwrap_or_else(|e| panic!("{e}"));
        let (run, _) = swarm.recording(&s);
        let metrics = swarm.metrics();
        drop(swarm);
        let sim = simulate(&s, &mut |_| {});
        assert_eq!(run, sim.recording, "re-formation: runtime and simulator differ");
        assert_eq!(metrics, sim.metrics);
    });
}

#[test]
fn refined_plans_run_bit_identical_to_simulate() {
    watchdog(300, "refine bit-identity", || {
        for (preset, n, method) in [("knot", "40", "one-sided"), ("circle", "30", "two-sided")] {
            let s = setup(preset, &[("agents", n), ("method", method), ("refine", "discrete")]);
            assert!(s.plan.refinement().is_some_and(|r| r.basis[1] > 0), "{preset}: the plan was not refined");
            let tag = format!("refine-{preset}-{n}-{method}");
            let (run, sim) = run_both(&s, &tag);
            assert_eq!(run, sim, "{tag}: runtime and simulator differ");
        }
        // Re-formation: every leg's plan is refined at its hand-over from the robots' states.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/reformation.toml");
        let source = wavechain_config::Source {
            preset: None,
            file: Some(path),
            overrides: vec![("agents".into(), "20".into()), ("refine".into(), "discrete".into())],
        };
        let s = Setup::new(wavechain_config::load(&source).unwrap_or_else(|e| panic!("{e}")))
            .unwrap_or_else(|e| panic!("{e}"));
        let dir = scratch("refine-legs");
        let mut swarm = Swarm::launch(&s, &options(&dir)).unwrap_or_else(|e| panic!("{e}"));
        swarm.run_scenario(&s, &mut |_| {}).unwrap_or_else(|e| panic!("{e}"));
        let (run, _) = swarm.recording(&s);
        drop(swarm);
        let sim = simulate(&s, &mut |_| {});
        assert_eq!(run, sim.recording, "refined re-formation: runtime and simulator differ");
        let _ = std::fs::remove_dir_all(&dir);
    });
}

#[test]
fn a_launch_that_cannot_spawn_fails_cleanly() {
    watchdog(60, "bad robot binary", || {
        let s = setup("circle", &[("agents", "8")]);
        let dir = scratch("nobin");
        let mut opts = options(&dir);
        opts.robot_bin = wavechain::runtime::RobotBin::Exe(dir.join("no-such-wavechain"));
        let err = Swarm::launch(&s, &opts).expect_err("a missing robot binary must fail the launch");
        let msg = err.to_string();
        assert!(msg.contains("no-such-wavechain") && msg.contains("robot 0"), "{msg}");
        assert!(wavechain::runtime::board_files(&dir, "").is_empty(), "the board was left behind");
    });
}
