//! `simulate` with faults against `run` with the same faults, through the CLI: the
//! step-exact kinds give the same trajectory bit for bit and the same `faults.json` but
//! for its wall-clock fields (`wavechain::faults::WALL_CLOCK_FIELDS`); the wall-clock
//! kinds are refused by `simulate`; an abort keeps the same frames every time; no field
//! the command cannot honour is accepted (RK4 with faults or another law, bad law
//! parameters), and a re-plan that fails fails both commands. Every test runs under a
//! watchdog, and a `run` must leave no process and no shared-memory file behind.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use serde_json::Value;
use support::*;

/// One invocation of the CLI and its run directory.
struct Cmd {
    out: Output,
    dir: PathBuf,
}

impl Cmd {
    fn code(&self) -> Option<i32> {
        self.out.status.code()
    }
    fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.out.stderr).into_owned()
    }
    fn stdout(&self) -> String {
        String::from_utf8_lossy(&self.out.stdout).into_owned()
    }
    fn bytes(&self, name: &str) -> Vec<u8> {
        let p = self.dir.join(name);
        std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}\n{}", p.display(), self.stderr()))
    }
    fn json(&self, name: &str) -> Value {
        let b = self.bytes(name);
        serde_json::from_slice(&b).unwrap_or_else(|e| panic!("{name}: {e}"))
    }
}

/// `wavechain COMMAND ARGS --out DIR`; for `run`, checks that nothing of it is left.
fn wc(command: &str, name: &str, args: &[&str]) -> Cmd {
    let dir = scratch(name).join("out");
    let child = Command::new(wavechain_exe())
        .arg(command)
        .args(args)
        .args(["--out", s(&dir)])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let tag = format!("wcrun-{}-", child.id());
    let out = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    let robots = processes_with(&tag);
    assert_eq!(all_gone_within(&robots, 5.0), Ok(()), "{name}: robots left running");
    assert!(shm_files_with(&tag).is_empty(), "{name}: leftovers {:?}", shm_files_with(&tag));
    Cmd { out, dir }
}

/// `faults.json` without exactly the documented wall-clock fields.
fn without_wall_clock(mut v: Value) -> Value {
    for path in wavechain::faults::WALL_CLOCK_FIELDS {
        let (list, field) = path.split_once("[].").unwrap_or_else(|| panic!("{path}: not `list[].field`"));
        for item in v[list].as_array_mut().into_iter().flatten() {
            let removed = item.as_object_mut().and_then(|o| o.remove(field));
            assert!(removed.is_some(), "{path} missing in {item}");
        }
    }
    v
}

/// `summary.json` without its timings.
fn without_perf(mut v: Value) -> Value {
    v.as_object_mut().map(|o| o.remove("perf"));
    v
}

const BASE: &[&str] = &["--preset", "circle", "--agents", "20", "--duration-secs", "2.5"];

/// `run` and `simulate` with the same faults: the same exit code, the same trajectory
/// (npy and csv, bytes), the same `faults.json` but for its wall-clock fields, and the
/// faults changed the trajectory (so the comparison tests something). Returns the run.
fn same_in_both(name: &str, extra: &[&str], code: i32) -> Cmd {
    let args: Vec<&str> = BASE.iter().chain(extra).copied().collect();
    let run = wc("run", &format!("{name}-run"), &args);
    let sim = wc("simulate", &format!("{name}-sim"), &args);
    assert_eq!(run.code(), Some(code), "{name}: run: {}", run.stderr());
    assert_eq!(sim.code(), Some(code), "{name}: simulate: {}", sim.stderr());
    for f in ["trajectory.npy", "trajectory.csv", "plan.csv"] {
        assert!(run.bytes(f) == sim.bytes(f), "{name}: {f} differs between run and simulate");
    }
    let (rf, sf) = (run.json("faults.json"), sim.json("faults.json"));
    assert_eq!(without_wall_clock(rf.clone()), without_wall_clock(sf), "{name}: faults.json");
    assert_eq!(rf["trajectory_changed"], true, "{name}: the fault had no effect: {rf}");
    let (rs, ss) = (run.json("summary.json"), sim.json("summary.json"));
    assert_eq!(rs["recording"], ss["recording"], "{name}");
    assert_eq!(rs["steps_done"], ss["steps_done"], "{name}");
    run
}

#[test]
fn crash_under_hold_is_the_same_in_simulate_and_run() {
    watchdog(180, "crash hold", || {
        let r = same_in_both("crash-hold", &["--on-neighbor-loss", "hold", "--fault", "crash:agent=7,at_step=40"], 0);
        assert_eq!(r.json("faults.json")["detections"][0]["last_published_step"], 40);
        same_in_both(
            "crash-leader-hold",
            &["--on-neighbor-loss", "hold", "--fault", "crash:agent=right-leader,at_step=30"],
            0,
        );
    });
}

#[test]
fn crash_under_bridge_is_the_same_in_simulate_and_run() {
    watchdog(180, "crash bridge", || {
        let r =
            same_in_both("crash-bridge", &["--on-neighbor-loss", "bridge", "--fault", "crash:agent=9,at_step=50"], 0);
        let how = r.json("faults.json")["detections"][0]["how"].as_str().unwrap_or_default().to_string();
        assert!(how.contains("bridged 8 <-> 10"), "{how}");
    });
}

#[test]
fn crash_under_abort_is_the_same_in_simulate_and_run() {
    watchdog(180, "crash abort", || {
        let r = same_in_both("crash-abort", &["--fault", "crash:agent=7,at_step=40"], 3);
        let rec = &r.json("summary.json")["recording"];
        assert_eq!(rec["ended"], "aborted", "{rec}");
        assert!(rec["recorded_through_step"].as_u64().is_some_and(|k| k < 40), "{rec}");
    });
}

#[test]
fn drop_is_the_same_in_simulate_and_run() {
    watchdog(180, "drop", || {
        let r = same_in_both("drop", &["--fault", "drop:agent=[4,12],p=0.3"], 0);
        assert!(r.json("faults.json")["counters"]["dropped"].as_u64().unwrap_or(0) > 0);
    });
}

#[test]
fn delay_is_the_same_in_simulate_and_run() {
    watchdog(180, "delay", || {
        same_in_both("delay", &["--fault", "delay:agent=6,steps=3,at_step=20,until_step=70"], 0);
    });
}

#[test]
fn sensor_noise_is_the_same_in_simulate_and_run() {
    watchdog(180, "sensor noise", || {
        same_in_both("sensor-noise", &["--fault", "sensor-noise:agent=[3,10],sigma=0.002,bias=[0.001,0,0]"], 0);
    });
}

#[test]
fn actuator_noise_is_the_same_in_simulate_and_run() {
    watchdog(180, "actuator noise", || {
        same_in_both("actuator-noise", &["--seed", "5", "--fault", "actuator-noise:agent=11,sigma=0.05"], 0);
    });
}

#[test]
fn corrupt_is_the_same_in_simulate_and_run() {
    watchdog(180, "corrupt", || {
        for value in ["nan", "inf", "absurd"] {
            let spec = format!("corrupt:agent=5,at_step=30,value={value}");
            let r = same_in_both(&format!("corrupt-{value}"), &["--fault", &spec], 0);
            assert_eq!(r.json("faults.json")["counters"]["rejected"], 2, "{value}");
        }
    });
}

#[test]
fn simulate_refuses_kill_and_freeze_by_name() {
    watchdog(60, "kill freeze refused", || {
        let args: Vec<&str> = BASE
            .iter()
            .copied()
            .chain([
                "--fault",
                "kill:agent=3,at_secs=0.1",
                "--fault",
                "drop:agent=2,p=0.1",
                "--fault",
                "freeze:agent=4,at_secs=0.1,duration_secs=1",
            ])
            .collect();
        let r = wc("simulate", "wall-refused", &args);
        let err = r.stderr();
        assert_eq!(r.code(), Some(2), "{err}");
        for needle in ["fault[0] (kind `kill`)", "fault[2] (kind `freeze`)", "use `run`"] {
            assert!(err.contains(needle), "`{needle}` not in: {err}");
        }
        assert!(!err.contains("fault[1]"), "the drop fault is step-exact: {err}");
        assert!(!r.dir.exists(), "simulate wrote output before refusing");
    });
}

/// The same crash under `abort`, three runs of the runtime: the same run directory, byte
/// for byte, but for `summary.json`'s timings; `simulate` keeps the same frames.
#[test]
fn the_same_abort_gives_the_same_run_directory_every_time() {
    watchdog(300, "abort determinism", || {
        let args =
            ["--preset", "circle", "--agents", "40", "--duration-secs", "3", "--fault", "crash:agent=20,at_step=150"];
        let runs: Vec<Cmd> = (0..3).map(|i| wc("run", &format!("abort-{i}"), &args)).collect();
        for r in &runs {
            assert_eq!(r.code(), Some(3), "{}", r.stderr());
        }
        let files = |d: &Path| -> Vec<String> {
            let mut v: Vec<String> = std::fs::read_dir(d)
                .map(|rd| rd.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect())
                .unwrap_or_default();
            v.sort();
            v
        };
        let names = files(&runs[0].dir);
        assert!(names.iter().any(|n| n == "trajectory.npy") && names.iter().any(|n| n == "faults.json"), "{names:?}");
        for r in &runs[1..] {
            assert_eq!(files(&r.dir), names);
            for n in &names {
                match n.as_str() {
                    "summary.json" => assert_eq!(without_perf(r.json(n)), without_perf(runs[0].json(n))),
                    "faults.json" => {
                        assert_eq!(without_wall_clock(r.json(n)), without_wall_clock(runs[0].json(n)))
                    }
                    _ => assert!(r.bytes(n) == runs[0].bytes(n), "{n} differs between two runs of the same abort"),
                }
            }
        }
        let summary = runs[0].json("summary.json");
        let rec = &summary["recording"];
        let stride = summary["record_stride"].as_u64().unwrap_or(0);
        assert!(stride > 0, "{summary}");
        // Every recorded step before the crash step, of every robot, and nothing after.
        assert_eq!(rec["recorded_through_step"], (149 / stride) * stride, "{rec}");
        assert_eq!(rec["frames"], 149 / stride + 1, "{rec}");
        assert_eq!(summary["steps_done"], 149, "{summary}");
        let sim = wc("simulate", "abort-sim", &args);
        assert_eq!(sim.code(), Some(3), "{}", sim.stderr());
        assert!(sim.stderr().contains("robot 20") && sim.stderr().contains("step 150"), "{}", sim.stderr());
        for f in ["trajectory.npy", "trajectory.csv"] {
            assert!(sim.bytes(f) == runs[0].bytes(f), "{f}: simulate of the same abort differs");
        }
        assert_eq!(sim.json("summary.json")["recording"], *rec);
    });
}

#[test]
fn rk4_with_a_fault_or_another_law_is_refused() {
    watchdog(60, "rk4 refusals", || {
        let base = ["--preset", "circle", "--agents", "12", "--integrator", "rk4"];
        let r = wc("simulate", "rk4-fault", &[&base[..], &["--fault", "drop:agent=2,p=0.1"]].concat());
        let err = r.stderr();
        assert_eq!(r.code(), Some(2), "{err}");
        assert!(err.contains("fault[0].kind") && err.contains("rk4") && err.contains("drop"), "{err}");
        assert!(!r.dir.exists());
        let r = wc("simulate", "rk4-law", &[&base[..], &["--set", "law.kind=saturated"]].concat());
        let err = r.stderr();
        assert_eq!(r.code(), Some(2), "{err}");
        assert!(err.contains("law.kind") && err.contains("rk4") && err.contains("saturated"), "{err}");
        assert!(!r.dir.exists());
        // RK4 with neither still runs.
        let r = wc("simulate", "rk4-ok", &base);
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
    });
}

#[test]
fn bad_law_parameters_are_refused_by_both_commands() {
    watchdog(60, "bad law parameters", || {
        for command in ["simulate", "run"] {
            let r = wc(
                command,
                &format!("law-{command}"),
                &["--preset", "circle", "--agents", "12", "--set", "law.gain=3"],
            );
            let err = r.stderr();
            assert_eq!(r.code(), Some(2), "{command}: {err}");
            assert!(
                err.contains("law.kind") && err.contains("takes no parameters") && err.contains("law.gain"),
                "{err}"
            );
            assert!(!r.dir.exists(), "{command}: wrote output");
        }
    });
}

/// A leg whose re-plan fails (the chain's state at the hand-over is not finite: an
/// actuator noise of sigma 1e308 overflows) fails `simulate` as it fails `run`: exit 1,
/// the leg named, the frames up to the hand-over kept, the same in both.
#[test]
fn a_failed_replan_fails_simulate_as_run() {
    watchdog(180, "failed re-plan", || {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/reformation.toml");
        let args = [s(&file), "--agents", "14", "--fault", "actuator-noise:agent=4,sigma=1e308,until_step=3"]
            .map(String::from);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let run = wc("run", "replan-run", &args);
        let sim = wc("simulate", "replan-sim", &args);
        for r in [&run, &sim] {
            let err = r.stderr();
            assert_eq!(r.code(), Some(1), "{err}");
            assert!(err.contains("leg 1: no plan from the chain's state at step"), "{err}");
            assert_eq!(r.json("summary.json")["recording"]["ended"], "failed");
        }
        assert!(run.bytes("trajectory.npy") == sim.bytes("trajectory.npy"), "the frames kept differ");
        assert_eq!(run.json("summary.json")["recording"], sim.json("summary.json")["recording"]);
    });
}

#[test]
fn a_fault_without_effect_says_so() {
    watchdog(120, "no effect", || {
        let args: Vec<&str> = BASE.iter().copied().chain(["--fault", "drop:agent=5,p=0"]).collect();
        for command in ["simulate", "run"] {
            let r = wc(command, &format!("no-effect-{command}"), &args);
            assert_eq!(r.code(), Some(0), "{}", r.stderr());
            assert!(r.stdout().contains("the faults had no effect"), "{command}: {}", r.stdout());
            assert_eq!(r.json("faults.json")["trajectory_changed"], false);
            assert_eq!(r.json("summary.json")["faults"]["trajectory_changed"], false);
        }
        // And a fault with an effect does not say so.
        let args: Vec<&str> = BASE.iter().copied().chain(["--fault", "drop:agent=5,p=0.5"]).collect();
        let r = wc("simulate", "effect", &args);
        assert_eq!(r.code(), Some(0), "{}", r.stderr());
        assert!(!r.stdout().contains("no effect"), "{}", r.stdout());
        assert_eq!(r.json("summary.json")["faults"]["trajectory_changed"], true);
    });
}
