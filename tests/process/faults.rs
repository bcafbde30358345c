//! Fault injection on real processes: every fault kind, the loss policies, determinism,
//! refusal of bad specs, and no leftovers. Every test runs under a watchdog.

mod support;

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

use support::*;

struct Run {
    out: Output,
    dir: PathBuf,
    pid_tag: String,
}

impl Run {
    fn code(&self) -> Option<i32> {
        self.out.status.code()
    }
    fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.out.stderr).into_owned()
    }
    fn json(&self, name: &str) -> serde_json::Value {
        let p = self.dir.join(name);
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}\n{}", p.display(), self.stderr()));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    }
    fn trajectory(&self) -> Vec<f64> {
        wavechain::record::Recording::read_npy(&self.dir.join("trajectory.npy")).unwrap_or_else(|e| panic!("{e}")).1
    }
}

/// `wavechain run` with these arguments; checks that nothing of the run is left behind.
fn run(name: &str, args: &[&str]) -> Run {
    let dir = scratch(name).join("out");
    let child = Command::new(wavechain_exe())
        .arg("run")
        .args(args)
        .args(["--out", dir.to_str().unwrap_or_default()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let pid_tag = format!("wcrun-{}-", child.id());
    let out = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    // No robot of the run may outlive it, and no file of its domain may remain.
    let robots = processes_with(&pid_tag);
    assert_eq!(all_gone_within(&robots, 5.0), Ok(()), "{name}: robots left running");
    assert!(shm_files_with(&pid_tag).is_empty(), "{name}: leftovers {:?}", shm_files_with(&pid_tag));
    Run { out, dir, pid_tag }
}

const BASE: &[&str] = &["--preset", "circle", "--agents", "30"];

fn with(extra: &[&'static str]) -> Vec<&'static str> {
    BASE.iter().copied().chain(extra.iter().copied()).collect()
}

#[test]
fn crash_of_a_follower_is_detected_at_its_exact_step_and_held() {
    watchdog(120, "crash follower", || {
        let r = run("crash-f", &with(&["--on-neighbor-loss", "hold", "--fault", "crash:agent=12,at_step=150"]));
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
        let f = r.json("faults.json");
        let d = &f["detections"][0];
        assert_eq!(d["agent"], 12);
        assert_eq!(d["last_published_step"], 150, "{f}");
        assert!(d["how"].as_str().unwrap_or("").contains("signal 9"), "{d}");
        let s = r.json("summary.json");
        assert_eq!(s["faults"]["lost"], serde_json::json!([12]));
        assert_eq!(s["steps_done"], s["steps"], "the rest of the chain ran to the end");
        // Its neighbours held it fixed: they counted the stale steps.
        assert!(f["counters"]["stale"].as_u64().unwrap_or(0) > 0);
        assert!(s["faults"]["blast_radius"]["robots"].as_u64().unwrap_or(0) > 0);
        let _ = &r.pid_tag;
    });
}

#[test]
fn crash_under_abort_ends_the_run_naming_the_robot() {
    watchdog(120, "crash abort", || {
        let r = run("crash-a", &with(&["--fault", "crash:agent=7,at_step=80"]));
        assert_eq!(r.code(), Some(3), "{}", r.stderr());
        let err = r.stderr();
        assert!(err.contains("robot 7") && err.contains("died") && err.contains("pid"), "{err}");
        let s = r.json("summary.json");
        assert!(s["steps_done"].as_u64().unwrap_or(999) <= 80, "{s}");
        assert!(r.dir.join("trajectory.npy").is_file(), "the recording is kept");
    });
}

#[test]
fn crash_of_a_leader_and_of_both_neighbours_of_a_robot() {
    watchdog(180, "crash leader and neighbours", || {
        let r =
            run("crash-l", &with(&["--on-neighbor-loss", "hold", "--fault", "crash:agent=right-leader,at_step=100"]));
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
        assert_eq!(r.json("summary.json")["faults"]["lost"], serde_json::json!([29]));
        let r = run(
            "crash-2",
            &with(&[
                "--on-neighbor-loss",
                "hold",
                "--fault",
                "crash:agent=9,at_step=60",
                "--fault",
                "crash:agent=11,at_step=90",
            ]),
        );
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
        let f = r.json("faults.json");
        let mut lost: Vec<(u64, u64)> = f["detections"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|d| (d["agent"].as_u64().unwrap_or(0), d["last_published_step"].as_u64().unwrap_or(0)))
                    .collect()
            })
            .unwrap_or_default();
        lost.sort();
        assert_eq!(lost, vec![(9, 60), (11, 90)]);
        // Robot 10, between them, ran to the end on two fixed points.
        assert!(r.trajectory().iter().all(|v| v.is_finite()));
    });
}

#[test]
fn freeze_longer_than_the_deadline_is_a_loss() {
    watchdog(120, "freeze", || {
        let slow = ["--duration-secs", "30", "--runtime.step-deadline-secs", "1"];
        let mut args = with(&slow);
        args.extend(["--fault", "freeze:agent=14,at_secs=0.05,duration_secs=4"]);
        // abort: the run ends, naming the frozen robot.
        let r = run("freeze-a", &args);
        assert_eq!(r.code(), Some(3), "{}", r.stderr());
        assert!(r.stderr().contains("robot 14") && r.stderr().contains("hung"), "{}", r.stderr());
        // hold: the frozen robot is killed and held; the rest runs on.
        args.extend(["--on-neighbor-loss", "hold"]);
        let r = run("freeze-h", &args);
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
        let f = r.json("faults.json");
        assert_eq!(f["detections"][0]["agent"], 14, "{f}");
        assert!(f["detections"][0]["how"].as_str().unwrap_or("").contains("hung"));
        assert!(f["faults"][0]["takes_effect"].as_str().unwrap_or("").contains("not step-exact"));
    });
}

#[test]
fn a_short_freeze_pauses_the_chain_without_changing_it() {
    watchdog(120, "short freeze", || {
        let args = with(&["--duration-secs", "30", "--fault", "freeze:agent=3,at_secs=0.05,duration_secs=0.3"]);
        let r = run("freeze-s", &args);
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
        // The freeze happened, mid-run: robot 3 was stopped and then continued, and it
        // made no progress in between (its SIGSTOP's progress is read once it was seen
        // stopped).
        let f = r.json("faults.json");
        let sent = |signal: &str| {
            let list = f["signals"].as_array().cloned().unwrap_or_default();
            let e = list.into_iter().find(|e| e["signal"] == signal).unwrap_or_else(|| panic!("no {signal}: {f}"));
            assert_eq!(e["agent"], 3, "{e}");
            assert!(e["sent_at_secs"].is_f64(), "{signal} was not sent: {e}");
            e["robot_progress"].as_u64().unwrap_or_else(|| panic!("{e}"))
        };
        let (stopped_at, continued_at) = (sent("SIGSTOP"), sent("SIGCONT"));
        let s = r.json("summary.json");
        let steps = s["steps"].as_u64().unwrap_or(0);
        assert!(stopped_at < steps, "frozen only after the run ({stopped_at} of {steps} steps): {f}");
        assert_eq!(continued_at, stopped_at, "robot 3 ran on while stopped ({stopped_at} -> {continued_at}): {f}");
        assert_eq!(f["detections"].as_array().map(Vec::len), Some(0), "a short freeze is no loss: {f}");
        assert_eq!(s["steps_done"], s["steps"], "{s}");
        // Lockstep: a pause is not a perturbation, the trajectory equals the fault-free one,
        // bit for bit.
        let sim_dir = scratch("freeze-s-sim").join("out");
        let mut sim_args: Vec<&str> = with(&["--duration-secs", "30"]);
        sim_args.extend(["--out", sim_dir.to_str().unwrap_or_default()]);
        let sim = Command::new(wavechain_exe())
            .arg("simulate")
            .args(&sim_args)
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
        let nominal =
            wavechain::record::Recording::read_npy(&sim_dir.join("trajectory.npy")).unwrap_or_else(|e| panic!("{e}")).1;
        let (a, b) = (r.trajectory(), nominal);
        assert_eq!(a.len(), b.len());
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "the freeze changed the trajectory");
        assert_eq!(s["faults"]["faulty_window_max"], s["faults"]["nominal_window_max"], "{s}");
    });
}

#[test]
fn kill_is_sent_by_the_orchestrator_and_held() {
    watchdog(120, "kill", || {
        let args =
            with(&["--duration-secs", "30", "--on-neighbor-loss", "hold", "--fault", "kill:agent=5,at_secs=0.05"]);
        let r = run("kill", &args);
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
        let f = r.json("faults.json");
        assert_eq!(f["detections"][0]["agent"], 5, "{f}");
        assert!(f["faults"][0]["takes_effect"].as_str().unwrap_or("").contains("wall clock"));
    });
}

#[test]
fn drop_half_the_messages() {
    watchdog(120, "drop", || {
        let r = run("drop", &with(&["--fault", "drop:agent=10,p=0.5"]));
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
        let steps = r.json("summary.json")["steps"].as_f64().unwrap_or(0.0);
        let dropped = r.json("faults.json")["counters"]["dropped"].as_f64().unwrap_or(0.0);
        // Outgoing on 2 links plus incoming on 2 links, each lost with p = 0.5.
        let expected = 2.0 * (steps + 1.0);
        assert!((dropped - expected).abs() < 0.15 * expected, "dropped {dropped}, expected about {expected}");
    });
}

#[test]
fn corrupt_values_are_rejected_and_never_reach_the_law() {
    watchdog(180, "corrupt", || {
        for value in ["nan", "inf", "absurd"] {
            let spec = format!("corrupt:agent=15,at_step=100,value={value}");
            let spec: &'static str = Box::leak(spec.into_boxed_str());
            let r = run("corrupt", &with(&["--fault", spec]));
            assert_eq!(r.code(), Some(0), "{}", r.stderr());
            let c = &r.json("faults.json")["counters"];
            assert_eq!(c["rejected"], 2, "{value}: both neighbours reject it once: {c}");
            assert_eq!(c["stale"], 2, "{value}: and hold the previous value instead: {c}");
            let t = r.trajectory();
            assert!(t.iter().all(|v| v.is_finite() && v.abs() < 100.0), "{value}: a corrupt value reached the law");
        }
    });
}

#[test]
fn noise_and_delay_with_the_same_seed_give_the_same_trajectory() {
    watchdog(180, "determinism", || {
        let faults = [
            "--fault",
            "sensor-noise:agent=[8,10],sigma=0.001",
            "--fault",
            "actuator-noise:agent=20,sigma=0.05,bias=[0.01,0,0]",
            "--fault",
            "delay:agent=4,steps=2,at_step=50,until_step=60",
            "--fault",
            "drop:agent=25,p=0.2",
        ];
        let a = run("seed-a", &with(&[&["--seed", "7"][..], &faults[..]].concat()));
        let b = run("seed-b", &with(&[&["--seed", "7"][..], &faults[..]].concat()));
        let c = run("seed-c", &with(&[&["--seed", "8"][..], &faults[..]].concat()));
        for r in [&a, &b, &c] {
            assert_eq!(r.code(), Some(0), "{}", r.stderr());
        }
        let (ta, tb, tc) = (a.trajectory(), b.trajectory(), c.trajectory());
        assert!(ta.iter().zip(&tb).all(|(x, y)| x.to_bits() == y.to_bits()), "same seed, different trajectories");
        assert!(ta != tc, "a different seed changed nothing");
        let f = a.json("faults.json");
        assert!(f["counters"]["dropped"].as_u64().unwrap_or(0) > 0);
        assert_ne!(
            a.json("summary.json")["faults"]["faulty_window_max"],
            a.json("summary.json")["faults"]["nominal_window_max"]
        );
    });
}

/// Bad fault specs are refused before anything starts, naming the key and line.
#[test]
fn bad_fault_specs_are_refused_with_key_and_line() {
    watchdog(120, "bad fault specs", bad_fault_specs);
}

fn bad_fault_specs() {
    let dir = scratch("badfault");
    let cases: &[(&str, &str, &[&str])] = &[
        ("kind", "[[fault]]\nkind = \"explode\"\nagent = 3\n", &["fault[0].kind", ":2:", "explode"]),
        (
            "range",
            "agents = 10\n[[fault]]\nkind = \"crash\"\nagent = 10\nat_step = 5\n",
            &["fault[0].agent", ":4", "out of range"],
        ),
        ("late", "[[fault]]\nkind = \"crash\"\nagent = 3\nat_step = 999999\n", &["fault[0].at_step", ":4", "past"]),
        ("p", "\n[[fault]]\nkind = \"drop\"\nagent = 3\np = 1.5\n", &["fault[0].p", ":5", "[0, 1]"]),
        ("sigma", "[[fault]]\nkind = \"sensor-noise\"\nagent = 3\nsigma = -0.1\n", &["fault[0].sigma", ":4"]),
    ];
    for (name, text, needles) in cases {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, text).unwrap_or_else(|e| panic!("{e}"));
        let out_dir = dir.join(format!("out-{name}"));
        let out = Command::new(wavechain_exe())
            .args(["run", file.to_str().unwrap_or_default(), "--out", out_dir.to_str().unwrap_or_default()])
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        for n in *needles {
            assert!(err.contains(n), "{name}: `{n}` not in: {err}");
        }
        assert!(!out_dir.exists(), "{name}: wrote output");
    }
    // On the command line too.
    let out = Command::new(wavechain_exe())
        .args([
            "run",
            "--preset",
            "circle",
            "--fault",
            "drop:agent=3,p=-1",
            "--out",
            dir.join("o").to_str().unwrap_or_default(),
        ])
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("fault[0].p") && err.contains("command line"), "{err}");
}

#[test]
fn bridge_links_the_robots_around_a_lost_one() {
    watchdog(180, "bridge", || {
        let args = with(&["--on-neighbor-loss", "bridge", "--fault", "crash:agent=12,at_step=150"]);
        let a = run("bridge-a", &args);
        assert_eq!(a.code(), Some(0), "{}", a.stderr());
        let f = a.json("faults.json");
        assert!(f["detections"][0]["how"].as_str().unwrap_or("").contains("bridged 11 <-> 13"), "{f}");
        // The bridge keeps the continuum model: the chain still reaches the target, far
        // closer than when the lost robot is held as a fixed point.
        let bridged = a.json("summary.json")["faults"].clone();
        let h = run("bridge-h", &with(&["--on-neighbor-loss", "hold", "--fault", "crash:agent=12,at_step=150"]));
        let held = h.json("summary.json")["faults"].clone();
        let (b, hw) = (
            bridged["faulty_window_max"].as_f64().unwrap_or(f64::NAN),
            held["faulty_window_max"].as_f64().unwrap_or(0.0),
        );
        assert!(b < hw / 3.0, "bridge {b} vs hold {hw}");
        assert!(
            bridged["blast_radius"]["robots"].as_u64() < held["blast_radius"]["robots"].as_u64(),
            "{bridged} vs {held}"
        );
        // Deterministic: the handshake happens at the step the robot was lost.
        let b2 = run("bridge-b", &args);
        let (t1, t2) = (a.trajectory(), b2.trajectory());
        assert!(t1.iter().zip(&t2).all(|(x, y)| x.to_bits() == y.to_bits()), "bridge runs differ");
        // A lost leader cannot be bridged: its neighbour holds it.
        let l =
            run("bridge-l", &with(&["--on-neighbor-loss", "bridge", "--fault", "crash:agent=left-leader,at_step=80"]));
        assert_eq!(l.code(), Some(0), "{}", l.stderr());
    });
}

#[test]
fn an_experiment_sweeps_and_writes_one_row_per_run() {
    watchdog(180, "experiment", || {
        let dir = scratch("exp");
        let sweep = dir.join("sweep.toml");
        std::fs::write(
            &sweep,
            "preset = \"circle\"\nset = { agents = 12, on_neighbor_loss = \"hold\" }\nfault = \"crash:at_step=40\"\nseeds = [1, 2]\n[vary]\n\"fault.agent\" = [3, 6]\n",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let out = dir.join("out");
        let child = Command::new(wavechain_exe())
            .args(["experiment", sweep.to_str().unwrap_or_default(), "--out", out.to_str().unwrap_or_default()])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{e}"));
        let tag = format!("wcrun-{}-", child.id());
        let o = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let csv = std::fs::read_to_string(out.join("experiment.csv")).unwrap_or_default();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + 4, "{csv}");
        assert!(lines[0].starts_with("run,fault.agent,seed,status,window_max"), "{}", lines[0]);
        for (row, agent) in lines[1..].iter().zip(["3", "3", "6", "6"]) {
            let cols: Vec<&str> = row.split(',').collect();
            assert_eq!(cols[1], agent, "{row}");
            assert_eq!(cols[3], "ok", "{row}");
            assert_eq!(cols[8], agent, "the crashed robot is the lost one: {row}");
        }
        for i in 0..4 {
            assert!(out.join(format!("runs/{i:03}/summary.json")).is_file());
        }
        // Nothing of any of the runs is left behind.
        assert!(processes_with(&tag).is_empty());
        assert!(shm_files_with(&tag).is_empty(), "{:?}", shm_files_with(&tag));
        // A bad sweep is refused before anything runs, naming the file.
        std::fs::write(&sweep, "preset = \"circle\"\n[vary]\nagents = [2]\n").unwrap_or_else(|e| panic!("{e}"));
        let bad = Command::new(wavechain_exe())
            .args([
                "experiment",
                sweep.to_str().unwrap_or_default(),
                "--out",
                dir.join("bad").to_str().unwrap_or_default(),
            ])
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        let err = String::from_utf8_lossy(&bad.stderr);
        assert_eq!(bad.status.code(), Some(2), "{err}");
        assert!(err.contains("sweep.toml") && err.contains("agents"), "{err}");
        assert!(!dir.join("bad").exists());
    });
}
