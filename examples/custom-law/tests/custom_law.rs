//! The example's binary as a user runs it: each custom law through the simulator and
//! through one process per robot (this binary as its own robots), bit for bit; a fault
//! sweep with the saturated law; `conform` with this binary's robots, and its refusal
//! of deliberately broken ones. Every child runs under a deadline; N <= 30.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_custom-law"))
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wc-custom-law-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::create_dir_all(&d);
    d
}

/// Run `custom-law ARGS` with a deadline (killed and failed past it).
fn run(args: &[&str], secs: u64) -> Output {
    let mut child = Command::new(exe())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("starting custom-law: {e}"));
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("custom-law {args:?} did not finish within {secs} s");
            }
        }
    }
    child.wait_with_output().unwrap_or_else(|e| panic!("{e}"))
}

fn ok(out: &Output) -> String {
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "failed: {text}");
    text
}

fn summary(dir: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("summary.json")).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    serde_json::from_str(&t).unwrap_or_else(|e| panic!("{e}"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

/// simulate and run of one law: the same trajectory bit for bit; returns the summary.
fn simulate_and_run(law_file: &str, tag: &str) -> serde_json::Value {
    let d = scratch(tag);
    let file = scenarios().join(law_file);
    let (a, b) = (d.join("sim"), d.join("run"));
    ok(&run(&["simulate", s(&file), "--agents", "30", "--out", s(&a)], 120));
    ok(&run(&["run", s(&file), "--agents", "30", "--robots", "self", "--out", s(&b)], 180));
    let ta = std::fs::read(a.join("trajectory.npy")).unwrap_or_default();
    let tb = std::fs::read(b.join("trajectory.npy")).unwrap_or_default();
    assert!(!ta.is_empty() && ta == tb, "{law_file}: simulate and run differ");
    let (sa, sb) = (summary(&a), summary(&b));
    assert_eq!(sa["error"], sb["error"], "{law_file}");
    assert_eq!(sa["effort"]["follower_accel_max"], sb["effort"]["follower_accel_max"], "{law_file}");
    assert!(std::fs::read_dir(&b)
        .map(|rd| rd.flatten().all(|e| !e.path().to_string_lossy().ends_with(".board")))
        .unwrap_or(false));
    let _ = std::fs::remove_dir_all(&d);
    sa
}

#[test]
fn each_law_is_bit_identical_in_simulate_and_run() {
    let sat = simulate_and_run("knot-saturated.toml", "sat");
    let a = sat["effort"]["follower_accel_max"].as_f64().unwrap_or(f64::NAN);
    assert!(a <= 20.0 + 1e-9, "saturated effort {a} above a_max = 20");
    let damped = simulate_and_run("knot-damped.toml", "damped");
    let d = scratch("paper");
    let knot = d.join("paper");
    ok(&run(&["simulate", "--preset", "knot", "--agents", "30", "--out", s(&knot)], 120));
    let paper = summary(&knot);
    // The laws are not the paper's: their results differ from it.
    assert_ne!(paper["error"]["window_max"], damped["error"]["window_max"]);
    assert_ne!(paper["effort"]["follower_accel_max"], sat["effort"]["follower_accel_max"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_fault_sweep_runs_with_the_saturated_law() {
    let d = scratch("sweep");
    let out =
        run(&["experiment", s(&scenarios().join("sweep-saturated.toml")), "--robots", "self", "--out", s(&d)], 400);
    ok(&out);
    let csv = std::fs::read_to_string(d.join("experiment.csv")).unwrap_or_default();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    let sc = std::fs::read_to_string(d.join("runs/000/scenario.json")).unwrap_or_default();
    assert!(sc.contains("saturated"), "the sweep's runs use the law: {sc}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn this_binarys_robots_conform() {
    let d = scratch("conform");
    let out = run(
        &["conform", "--robots", s(&exe()), "--set", "law.kind=saturated", "--set", "law.a_max=20", "--out", s(&d)],
        300,
    );
    let text = ok(&out);
    assert!(text.contains(" pass") && !text.contains("FAIL"), "{text}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A robot pair in `dir`: shell scripts that answer `--protocol` with `answer` (a shell
/// word list) and, started as a robot, run `body`.
fn broken(dir: &Path, answer: &str, body: &str) {
    use std::os::unix::fs::PermissionsExt as _;
    for name in ["wavechain-agent", "wavechain-leader"] {
        let p = dir.join(name);
        let script = format!("#!/bin/sh\nif [ \"$1\" = --protocol ]; then {answer}; exit 0; fi\n{body}\n");
        std::fs::write(&p, script).unwrap_or_else(|e| panic!("{e}"));
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn broken_robots_fail_conform_with_a_clear_message() {
    let d = scratch("broken");
    // A robot of another layout version.
    let wrong = d.join("wrong-layout");
    let _ = std::fs::create_dir_all(&wrong);
    broken(&wrong, "echo wavechain-robot layout=0000000000000bad laws=paper,saturated,damped", "exit 0");
    let out = run(&["conform", "--robots", s(&wrong), "--out", s(&d.join("o1"))], 120);
    assert!(!out.status.success());
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("FAIL") && text.contains("layout version 0000000000000bad"), "{text}");
    // A robot that speaks the protocol but never takes a step (exits at start).
    let lazy = d.join("no-steps");
    let _ = std::fs::create_dir_all(&lazy);
    let me = exe();
    broken(&lazy, &format!("exec '{}' __robot wavechain-agent --protocol", me.display()), "exit 0");
    let out = run(&["conform", "--robots", s(&lazy), "--out", s(&d.join("o2"))], 200);
    assert!(!out.status.success());
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("start-up  FAIL") || text.contains("FAIL: robot"), "{text}");
    assert!(text.contains("does not conform"), "{text}");
    let _ = std::fs::remove_dir_all(&d);
}
