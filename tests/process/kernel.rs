//! One kernel, two drivers: the multi-process runtime reproduces the in-process
//! simulator bit for bit, with every step-exact fault, re-formation legs, post-arrival
//! damping and the absorbing leader, and on random small scenarios (proptest). Every
//! run is under a watchdog and must leave no process and no shared-memory file behind.

mod support;

use proptest::prelude::*;
use support::*;
use wavechain::runtime::Swarm;
use wavechain::sim::simulate_with_faults;
use wavechain::Setup;

/// A setup from a preset, flag-style overrides and `--fault` specs.
fn setup_with(preset: &str, overrides: &[(&str, &str)], faults: &[&str]) -> Setup {
    let mut o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    for f in faults {
        let table = wavechain_config::fault_flag_to_toml(f).unwrap_or_else(|e| panic!("{f}: {e}"));
        o.push(("fault[]".into(), table));
    }
    let source = wavechain_config::Source { preset: Some(preset.into()), file: None, overrides: o };
    Setup::new(wavechain_config::load(&source).unwrap_or_else(|e| panic!("{e}"))).unwrap_or_else(|e| panic!("{e}"))
}

/// What a run saw of its faults: lost robots and summed [rejected, stale, dropped].
struct Seen {
    lost: Vec<usize>,
    counters: [u64; 3],
}

/// Run `setup` through the runtime and the simulator (with the same fault records) and
/// require the same recording, per-robot accounting, counters and lost robots.
fn assert_run_equals_sim(setup: &Setup, tag: &str) -> Seen {
    let dir = scratch(tag);
    let mut swarm = Swarm::launch(setup, &options(&dir)).unwrap_or_else(|e| panic!("{tag}: launch: {e}"));
    let prefix = swarm.domain().prefix().to_string();
    let pids = swarm.pids();
    swarm.run_scenario(setup, &mut |_| {}).unwrap_or_else(|e| panic!("{tag}: {e}"));
    let (run, last) = swarm.recording(setup);
    let metrics = swarm.metrics();
    let lost = swarm.lost_robots();
    let counters: Vec<[u64; 3]> = (0..setup.n_agents)
        .map(|j| {
            let s = swarm.board().slot(j);
            let load = |a: &std::sync::atomic::AtomicU64| a.load(std::sync::atomic::Ordering::Acquire);
            [load(&s.rejected), load(&s.stale), load(&s.dropped)]
        })
        .collect();
    drop(swarm);
    assert_eq!(all_gone_within(&pids, 5.0), Ok(()), "{tag}: robots left running");
    assert!(shm_files_with(&prefix).is_empty(), "{tag}: leftover files {:?}", shm_files_with(&prefix));
    let _ = std::fs::remove_dir_all(&dir);

    let sim = simulate_with_faults(setup, &wavechain::faults::records(&setup.scenario), &mut |_| {});
    assert_eq!(last, setup.steps, "{tag}: the run did not complete");
    assert_eq!(sim.steps_done, setup.steps, "{tag}: the simulation did not complete");
    let mut sorted = sim.lost.clone();
    sorted.sort();
    assert_eq!(lost, sorted, "{tag}: lost robots");
    assert_eq!(run.steps, sim.recording.steps, "{tag}");
    for (i, (a, b)) in run.positions.iter().zip(&sim.recording.positions).enumerate() {
        // Bits, not values: -0.0 vs 0.0 or a NaN would be a difference.
        let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same, "{tag}: frame {} robot {}: run {a:?} sim {b:?}", i / setup.n_agents, i % setup.n_agents);
    }
    assert_eq!(run.positions.len(), sim.recording.positions.len(), "{tag}");
    assert_eq!(metrics, sim.metrics, "{tag}: per-robot accounting differs");
    // A lost robot's own counters stop at an arbitrary point of its last step.
    for j in (0..setup.n_agents).filter(|j| !lost.contains(j)) {
        let c = sim.counters[j];
        assert_eq!(counters[j], [c.rejected, c.stale, c.dropped], "{tag}: robot {j}: [rejected, stale, dropped]");
    }
    let sum = counters.iter().fold([0; 3], |a, c| [a[0] + c[0], a[1] + c[1], a[2] + c[2]]);
    Seen { lost, counters: sum }
}

const SHORT: &[(&str, &str)] = &[("agents", "20"), ("duration_secs", "2.5")];

#[test]
fn every_step_exact_fault_is_bit_identical_in_the_runtime() {
    // (tag, faults, extra settings, lost robots, what the counters must show: [rejected, stale, dropped] > 0)
    type Case<'a> = (&'a str, &'a [&'a str], &'a [(&'a str, &'a str)], &'a [usize], [bool; 3]);
    let hold: &[(&str, &str)] = &[("on_neighbor_loss", "hold")];
    let cases: &[Case] = &[
        ("crash-hold", &["crash:agent=7,at_step=40"], hold, &[7], [false, true, false]),
        ("crash-leader", &["crash:agent=right-leader,at_step=30"], hold, &[19], [false, true, false]),
        ("crash-bridge", &["crash:agent=9,at_step=50"], &[("on_neighbor_loss", "bridge")], &[9], [false; 3]),
        ("drop", &["drop:agent=[4,12],p=0.3"], &[], &[], [false, true, true]),
        ("delay", &["delay:agent=6,steps=3,at_step=20,until_step=70"], &[], &[], [false; 3]),
        ("sensor-noise", &["sensor-noise:agent=[3,10],sigma=0.002,bias=[0.001,0,0]"], &[], &[], [false; 3]),
        ("actuator-noise", &["actuator-noise:agent=11,sigma=0.05"], &[], &[], [false; 3]),
        ("corrupt-nan", &["corrupt:agent=5,at_step=30,value=nan"], &[], &[], [true, true, false]),
        ("corrupt-absurd", &["corrupt:agent=14,at_step=60,value=absurd"], &[], &[], [true, true, false]),
    ];
    watchdog(600, "faults bit-identity", || {
        for (tag, faults, extra, lost, counts) in cases {
            let mut o = SHORT.to_vec();
            o.extend_from_slice(extra);
            let s = setup_with("circle", &o, faults);
            assert!(!s.scenario.fault.is_empty(), "{tag}: no fault in the scenario");
            let seen = assert_run_equals_sim(&s, tag);
            assert_eq!(seen.lost, *lost, "{tag}: lost robots");
            for (i, must) in counts.iter().enumerate() {
                assert!(
                    !must || seen.counters[i] > 0,
                    "{tag}: counters {:?} (rejected, stale, dropped)",
                    seen.counters
                );
            }
        }
    });
}

#[test]
fn faults_change_the_trajectory_the_runtime_reproduces() {
    // Guards the test above against a fault that silently does nothing in both modes.
    let nominal = setup_with("circle", SHORT, &[]);
    let base = wavechain::sim::simulate(&nominal, &mut |_| {}).recording;
    for f in [
        "drop:agent=[4,12],p=0.3",
        "delay:agent=6,steps=3,at_step=20,until_step=70",
        "actuator-noise:agent=11,sigma=0.05",
    ] {
        let s = setup_with("circle", SHORT, &[f]);
        let faulty = simulate_with_faults(&s, &wavechain::faults::records(&s.scenario), &mut |_| {});
        assert_ne!(faulty.recording, base, "{f}: no effect on the simulated chain");
    }
}

#[test]
fn damping_absorbing_and_legs_are_bit_identical_with_faults() {
    watchdog(600, "feedback and legs with faults", || {
        let s = setup_with(
            "knot",
            &[
                ("agents", "16"),
                ("duration_secs", "3"),
                ("post_arrival.damping", "0.02"),
                ("post_arrival.damping_substeps", "1"),
                ("post_arrival.absorbing_leader", "true"),
            ],
            &["drop:agent=5,p=0.2", "sensor-noise:agent=9,sigma=0.001"],
        );
        assert_run_equals_sim(&s, "feedback-faults");
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/reformation.toml");
        let source = wavechain_config::Source {
            preset: None,
            file: Some(path),
            overrides: vec![
                ("agents".into(), "14".into()),
                (
                    "fault[]".into(),
                    wavechain_config::fault_flag_to_toml("actuator-noise:agent=4,sigma=0.02").unwrap_or_default(),
                ),
            ],
        };
        let s = Setup::new(wavechain_config::load(&source).unwrap_or_else(|e| panic!("{e}")))
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(s.legs.len() > 1 && !s.scenario.fault.is_empty());
        assert_run_equals_sim(&s, "legs-faults");
    });
}

/// A random small scenario: preset, size, method, feedback and up to two faults, each
/// `(kind, robot, when)` with `when` a fraction of the run.
#[derive(Debug, Clone)]
struct Case {
    preset: &'static str,
    agents: usize,
    method: &'static str,
    damping: bool,
    absorbing: bool,
    faults: Vec<(usize, usize, f64)>,
}

fn case() -> impl Strategy<Value = Case> {
    (
        prop::sample::select(vec!["line", "circle", "knot", "sine"]),
        4usize..=30,
        prop::sample::select(vec!["one-sided", "two-sided"]),
        any::<bool>(),
        any::<bool>(),
        prop::collection::vec((0usize..5, 0usize..30, 0.0f64..0.6), 0..=2),
    )
        .prop_map(|(preset, agents, method, damping, absorbing, faults)| Case {
            preset,
            agents,
            method,
            damping,
            absorbing,
            faults: faults.into_iter().map(|(kind, robot, when)| (kind, robot % agents, when)).collect(),
        })
}

/// A fault spec of `kind` on `robot` from step `at` of a run of `steps` steps.
fn fault_spec(kind: usize, robot: usize, at: u64, steps: u64) -> String {
    let until = (at + 20).min(steps);
    match kind {
        0 => format!("drop:agent={robot},p=0.25"),
        1 => format!("delay:agent={robot},steps=2,at_step={at},until_step={until}"),
        2 => format!("sensor-noise:agent={robot},sigma=0.001"),
        3 => format!("actuator-noise:agent={robot},sigma=0.03"),
        _ => format!("corrupt:agent={robot},at_step={at},value=inf"),
    }
}

proptest! {
    // Each case launches up to 30 processes: few cases.
    #![proptest_config(ProptestConfig { cases: 6, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_small_scenarios_are_bit_identical(c in case()) {
        let agents = c.agents.to_string();
        let mut o: Vec<(&str, &str)> = vec![("agents", &agents), ("method", c.method), ("duration_secs", "2")];
        if c.damping {
            o.extend([("post_arrival.damping", "0.01"), ("post_arrival.damping_substeps", "1")]);
        }
        if c.absorbing {
            o.push(("post_arrival.absorbing_leader", "true"));
        }
        let steps = setup_with(c.preset, &o, &[]).steps;
        let specs: Vec<String> =
            c.faults.iter().map(|&(kind, robot, when)| fault_spec(kind, robot, (when * steps as f64) as u64, steps)).collect();
        let faults: Vec<&str> = specs.iter().map(String::as_str).collect();
        let s = setup_with(c.preset, &o, &faults);
        let tag = format!("prop-{}-{}", c.preset, c.agents);
        watchdog(240, &tag, || {
            assert_run_equals_sim(&s, &tag);
        });
    }
}
