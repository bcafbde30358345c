//! The `wavechain` command line as a user runs it: outputs, bad input, signals.

mod support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use support::*;

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn simulate_circle_1000_writes_the_run_directory() {
    watchdog(300, "simulate 1000", || {
        let dir = scratch("sim1000").join("out");
        let out = wavechain(&[
            "simulate",
            "--preset",
            "circle",
            "--agents",
            "1000",
            "--out",
            dir.to_str().unwrap_or_default(),
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let s = json(&dir.join("summary.json"));
        assert_eq!(s["agents"], 1000);
        let w = s["error"]["window_max"].as_f64().unwrap_or(f64::NAN);
        assert!(w < 1e-3, "window error {w}");
        for key in ["at_arrival_max", "at_arrival_rms", "window_rms"] {
            assert!(s["error"][key].as_f64().is_some(), "error.{key} missing");
        }
        for key in ["follower_accel_max", "leader_accel_max"] {
            assert!(s["effort"][key].as_f64().is_some_and(|v| v > 0.0), "effort.{key}");
        }
        for key in ["wall_secs", "steps_per_sec"] {
            assert!(s["perf"][key].as_f64().is_some_and(|v| v > 0.0), "perf.{key}");
        }
        let (shape, values) =
            wavechain::record::Recording::read_npy(&dir.join("trajectory.npy")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(shape[1..], [1000, 3]);
        assert_eq!(values.len(), shape.iter().product::<usize>());
        let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap_or_default();
        assert!(csv.starts_with("step,t_secs,agent,x,y,z\n"));
        assert_eq!(csv.lines().count(), 1 + shape[0] * 1000);
        let plan = std::fs::read_to_string(dir.join("plan.csv")).unwrap_or_default();
        assert!(plan.starts_with("step,t_secs,left_x"));
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("over [T, T+2/c]"), "{stdout}");
    });
}

/// Bad input exits 2, names the key and the line, and writes nothing.
#[test]
fn a_second_run_into_the_same_directory_replaces_the_first() {
    watchdog(180, "rerun", || {
        let out = scratch("rerun").join("run");
        for (cmd, agents) in [("simulate", "8"), ("simulate", "9"), ("run", "10")] {
            ok(&wavechain(&[cmd, "--preset", "line", "--agents", agents, "--out", s(&out)]));
            // Every file is the new run's, the recording included.
            assert_eq!(json(&out.join("summary.json"))["agents"], agents.parse::<u64>().unwrap_or(0), "{cmd}");
            let mcap = std::fs::metadata(out.join("trajectory.mcap")).map(|m| m.len()).unwrap_or(0);
            assert!(mcap > 0, "{cmd} {agents}: no trajectory.mcap");
            assert!(!out.join("trajectory.mcap.partial").exists(), "{cmd}: the partial file was left");
        }
    });
}

#[test]
fn bad_scenarios_are_refused_with_key_and_line() {
    watchdog(120, "bad scenarios", bad_scenarios);
}

fn bad_scenarios() {
    let dir = scratch("bad");
    let cases: &[(&str, &str, &[&str])] = &[
        ("typo", "agents = 10\nagnets = 100\n", &["agnets", ":2"]),
        ("type", "\nagents = \"many\"\n", &["agents", ":2"]),
        ("short", "method = \"one-sided\"\nwave_speed = 2.0\nt_arrive_secs = 0.9\n", &["t_arrive_secs", "T_min", ":3"]),
        ("points", "[target]\nkind = \"points\"\nfile = \"nowhere.csv\"\n", &["nowhere.csv", "target.file"]),
        ("courant", "courant = 1.01\n", &["courant", ":1"]),
    ];
    for (name, text, needles) in cases {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, text).unwrap_or_else(|e| panic!("{e}"));
        let out_dir = dir.join(format!("out-{name}"));
        for cmd in ["simulate", "run", "plan"] {
            let out =
                wavechain(&[cmd, file.to_str().unwrap_or_default(), "--out", out_dir.to_str().unwrap_or_default()]);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{name} {cmd}: {err}");
            assert!(err.contains(file.to_str().unwrap_or_default()), "{name} {cmd}: file not named: {err}");
            for n in *needles {
                assert!(err.contains(n), "{name} {cmd}: `{n}` not in: {err}");
            }
            assert!(!out_dir.exists(), "{name} {cmd}: wrote output on bad input");
        }
    }
    // A bad flag value names the command line and the key.
    let out = wavechain(&["simulate", "--agents", "two", "--out", dir.join("o").to_str().unwrap_or_default()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("agents") && err.contains("command line"), "{err}");
}

/// The robots of a `wavechain run` started from outside: (orchestrator, robot pids, domain tag).
// The child is handed to the caller, which waits for it (or the watchdog kills it).
#[allow(clippy::zombie_processes)]
fn start_long_run(dir: &Path, agents: &str) -> (std::process::Child, Vec<u32>, String) {
    let child = Command::new(wavechain_exe())
        .args([
            "run",
            "--preset",
            "circle",
            "--agents",
            agents,
            "--duration-secs",
            "600",
            "--out",
            dir.to_str().unwrap_or_default(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let want: usize = agents.parse().unwrap_or(0);
    let until = Instant::now() + Duration::from_secs(120);
    let mut child = child;
    loop {
        let robots = children_of(child.id());
        if robots.len() == want {
            // Let it get past start-up and make some progress.
            std::thread::sleep(Duration::from_millis(1500));
            let cmdline = std::fs::read(format!("/proc/{}/cmdline", robots[0])).unwrap_or_default();
            let args: Vec<String> =
                cmdline.split(|b| *b == 0).map(|s| String::from_utf8_lossy(s).into_owned()).collect();
            let tag =
                args.iter().position(|a| a == "--domain").and_then(|i| args.get(i + 1)).cloned().unwrap_or_default();
            assert!(!tag.is_empty(), "no --domain in {args:?}");
            return (child, robots, tag);
        }
        if Instant::now() >= until {
            // Kill it (its robots clean up after it) rather than leave it running.
            let _ = child.kill();
            let _ = child.wait();
            panic!("robots never all started ({} of {want})", robots.len());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn wait_exit(child: &mut std::process::Child, secs: u64) -> std::process::ExitStatus {
    let until = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Ok(Some(st)) = child.try_wait() {
            return st;
        }
        if Instant::now() > until {
            let _ = child.kill();
            panic!("wavechain did not exit within {secs} s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn sigint_stops_the_run_keeps_the_recording_and_exits_130() {
    watchdog(120, "sigint", || {
        let dir = scratch("sigint").join("out");
        let (mut child, robots, tag) = start_long_run(&dir, "30");
        // Safety: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        let st = wait_exit(&mut child, 30);
        let mut err = String::new();
        if let Some(mut e) = child.stderr.take() {
            use std::io::Read;
            let _ = e.read_to_string(&mut err);
        }
        assert_eq!(st.code(), Some(130), "{err}");
        assert!(err.contains("interrupted"), "{err}");
        let s = json(&dir.join("summary.json"));
        let done = s["steps_done"].as_u64().unwrap_or(0);
        assert!(done > 0 && done < s["steps"].as_u64().unwrap_or(0), "steps_done {done}");
        assert!(dir.join("trajectory.npy").is_file() && dir.join("trajectory.csv").is_file());
        assert_eq!(all_gone_within(&robots, 5.0), Ok(()), "robots outlived the run");
        assert!(shm_files_with(&tag).is_empty(), "leftovers: {:?}", shm_files_with(&tag));
    });
}

/// The chain cleans up after a SIGKILLed orchestrator by itself: its robots stop, and the
/// last one out removes the run's shared memory and its board. No later launch (nor any
/// cleanup call) runs here; the poll below only bounds the wait. Every robot ends
/// STOPPED, on the stop word its parent-death signal's handler raised
/// (`wavechain_agent::orphan`), not FAILED at the end of a wait slice in which it found
/// itself orphaned (what it would do if the signal never reached it).
#[test]
fn sigkill_of_the_orchestrator_leaves_no_process_no_shared_memory_and_no_board() {
    watchdog(480, "sigkill orchestrator", || {
        let dir = scratch("sigkill").join("out");
        let (mut child, robots, tag) = start_long_run(&dir, "200");
        // Mid-run: every robot has completed some steps (read on the run board).
        // The board is anonymous memory the orchestrator holds: no file anywhere.
        let board_dir = Path::new(wavechain::runtime::BOARD_DIR);
        assert!(wavechain::runtime::board_files(board_dir, &tag).is_empty(), "a board file in /dev/shm");
        assert!(wavechain::runtime::board_files(&dir, "").is_empty(), "a board in the run directory");
        let boards = [anonymous_board(child.id()).unwrap_or_else(|| panic!("the orchestrator holds no board"))];
        let until = Instant::now() + Duration::from_secs(120);
        loop {
            let board = wavechain_agent::board::Board::open(&boards[0]).unwrap_or_else(|e| panic!("{e}"));
            let done = (0..board.n_agents()).map(|j| board.slot(j).progress.load(Ordering::Acquire)).min();
            if done.is_some_and(|d| d >= 10) {
                break;
            }
            if Instant::now() >= until {
                let _ = child.kill();
                let _ = child.wait();
                panic!("the chain never got going (progress {done:?})");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        assert!(!shm_files_with(&tag).is_empty(), "the run has no shared memory to leave behind");
        // Kept mapped: the robots' final statuses stay readable after the last one out
        // removes the board's file.
        let board = wavechain_agent::board::Board::open(&boards[0]).unwrap_or_else(|e| panic!("{e}"));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        // A bound, not a speed requirement: on an idle machine this takes a second or
        // two; a loaded one (shared CI cores) can take far longer to schedule 200 robots.
        let until = Instant::now() + Duration::from_secs(180);
        loop {
            let procs: Vec<u32> = robots.iter().copied().filter(|p| alive(*p)).collect();
            let files = shm_files_with(&tag);
            let boards = wavechain::runtime::board_files(board_dir, &tag);
            if procs.is_empty() && files.is_empty() && boards.is_empty() {
                break;
            }
            assert!(
                Instant::now() < until,
                "after the orchestrator's SIGKILL: {} robots alive, {} files of the domain ({:?} ...), boards {boards:?}",
                procs.len(),
                files.len(),
                files.iter().take(5).collect::<Vec<_>>()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        use wavechain_agent::board::status;
        let ends: Vec<u64> = (0..board.n_agents()).map(|j| board.slot(j).status.load(Ordering::Acquire)).collect();
        let not_stopped: Vec<(usize, u64)> =
            ends.iter().copied().enumerate().filter(|&(_, s)| s != status::STOPPED).collect();
        assert!(not_stopped.is_empty(), "robots that did not end STOPPED (index, status): {not_stopped:?}");
    });
}

/// A run ends with `final_state.bin`; a scenario can start from it (`[initial] kind =
/// "state"`), in `simulate` and `run` alike, bit for bit; a mismatched chain is refused.
#[test]
fn a_manoeuvre_starts_where_the_previous_one_ended() {
    watchdog(120, "start from state", || {
        let dir = scratch("state");
        let first = dir.join("first");
        let out = wavechain(&[
            "simulate",
            "--preset",
            "circle",
            "--agents",
            "20",
            "--out",
            first.to_str().unwrap_or_default(),
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let state = first.join("final_state.bin");
        let saved = wavechain_config::read_state(&state).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(saved.positions.len(), 20);
        let scenario = dir.join("next.toml");
        let text = format!(
            "agents = 20\ndims = 3\n[target]\nkind = \"knot\"\n[initial]\nkind = \"state\"\nfile = \"{}\"\n",
            state.display()
        );
        std::fs::write(&scenario, text).unwrap_or_else(|e| panic!("{e}"));
        let (sim, run) = (dir.join("sim"), dir.join("run"));
        for (cmd, d) in [("simulate", &sim), ("run", &run)] {
            let o = wavechain(&[cmd, scenario.to_str().unwrap_or_default(), "--out", d.to_str().unwrap_or_default()]);
            assert!(o.status.success(), "{cmd}: {}", String::from_utf8_lossy(&o.stderr));
        }
        let a = std::fs::read(sim.join("trajectory.npy")).unwrap_or_default();
        let b = std::fs::read(run.join("trajectory.npy")).unwrap_or_default();
        assert!(!a.is_empty() && a == b, "run and simulate differ from a saved state");
        // The second manoeuvre starts exactly from the first one's last state.
        let (shape, values) =
            wavechain::record::Recording::read_npy(&sim.join("trajectory.npy")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(shape[1], 20);
        for j in 0..20 {
            for d in 0..3 {
                let v = values[j * 3 + d];
                assert!(
                    (v - saved.positions[j][d]).abs() < 1e-12,
                    "robot {j} starts at {v}, saved {}",
                    saved.positions[j][d]
                );
            }
        }
        let o = wavechain(&[
            "simulate",
            scenario.to_str().unwrap_or_default(),
            "--agents",
            "21",
            "--out",
            dir.join("x").to_str().unwrap_or_default(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("initial.file") && err.contains("20 robots"), "{err}");
    });
}

/// `--help` as a user reads it: every flag of every command has a description, and
/// `wavechain run --help` prints each scenario field's flag with its description, unit
/// and default from the schema's table, the loss policy with all three choices.
#[test]
fn help_describes_every_flag() {
    use clap::CommandFactory as _;
    let mut cli = wavechain::cli::Cli::command();
    cli.build();
    for sub in cli.get_subcommands().filter(|s| !s.is_hide_set()) {
        for arg in sub.get_arguments().filter(|a| !a.is_hide_set()) {
            let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
            assert!(!help.trim().is_empty(), "`wavechain {}`: --{} has no description", sub.get_name(), arg.get_id());
        }
    }
    let out = wavechain(&["run", "--help"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    for f in wavechain_config::FIELDS {
        assert!(text.contains(&format!("{} <{}>", f.flag(), f.value)), "{} missing from run --help:\n{text}", f.flag());
        assert!(text.contains(&f.help()), "{}: description missing:\n{text}", f.flag());
        assert!(f.help().contains("[default: "), "{}", f.key);
    }
    assert!(text.contains("--on-neighbor-loss <abort|hold|bridge>"), "{text}");
    // Each flag's description is its own (not the next field's doc comment).
    let plots = text.split("--plots").nth(1).unwrap_or("");
    assert!(plots.trim_start().starts_with("Write the figures"), "{text}");
    for choice in ["auto", "self", "dedicated"] {
        assert!(text.contains(&format!("- {choice}:")), "--robots {choice}:\n{text}");
    }
}

/// A reader that stops reading (`wavechain ... | head -1`, a closed terminal) does not stop
/// a command: `--help` and a `run` with their stdout's read end closed before they print
/// a line exit 0, and the run writes its directory (a `println!` would panic on the
/// first line, exit 101).
#[test]
fn a_closed_stdout_neither_fails_nor_cuts_a_command_short() {
    watchdog(240, "closed stdout", || {
        let dir = scratch("closed-stdout").join("out");
        let runs: [Vec<&str>; 2] = [
            vec!["--help"],
            vec!["run", "--preset", "line", "--agents", "10", "--duration-secs", "0.5", "--out", s(&dir)],
        ];
        for args in runs {
            let mut child = Command::new(wavechain_exe())
                .args(&args)
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap_or_else(|e| panic!("{e}"));
            drop(child.stdout.take()); // the reader goes away at once
            let st = wait_exit(&mut child, 180);
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                use std::io::Read;
                let _ = e.read_to_string(&mut err);
            }
            assert_eq!(st.code(), Some(0), "wavechain {args:?}: {err}");
            assert!(!err.contains("panicked"), "wavechain {args:?}: {err}");
        }
        let summary = json(&dir.join("summary.json"));
        assert!(summary["steps_done"].as_u64().unwrap_or(0) > 0, "{summary}");
        assert!(dir.join("trajectory.csv").is_file());
    });
}
