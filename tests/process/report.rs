//! `wavechain report` and `wavechain paper`: every figure is written, decodes as a PNG or
//! SVG of its size and is not blank; bad run directories fail with exit code 2 and name
//! the file.

mod support;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use support::*;

/// A small knot run directory (fast in debug builds), optionally with `--plots`.
fn knot_run(name: &str, plots: bool) -> PathBuf {
    let dir = scratch(name).join("run");
    let mut args = vec!["simulate", "--preset", "knot", "--agents", "30", "--out", s(&dir)];
    if plots {
        args.push("--plots");
    }
    ok(&wavechain(&args));
    dir
}

/// The run figures and their pixel sizes.
const RUN_FIGURES: [(&str, u32, u32); 6] = [
    ("trajectories", 640, 600),
    ("snapshots", 1500, 540),
    ("error", 1000, 600),
    ("error_log", 1000, 600),
    ("plan", 1000, 1000),
    ("error_heatmap", 1100, 700),
];

/// Decode a PNG; check its size and that it is not blank (>= 1% of its pixels differ
/// from the most common colour, and it has many colours: lines, text, fills).
fn check_png(path: &Path, width: u32, height: u32) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap_or_else(|e| panic!("{}: not a PNG: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap_or_else(|e| panic!("{}: bad PNG data: {e}", path.display()));
    assert_eq!((info.width, info.height), (width, height), "{}: size", path.display());
    let channels = info.color_type.samples();
    assert!(channels >= 3, "{}: colour type {:?}", path.display(), info.color_type);
    let mut counts: HashMap<&[u8], usize> = HashMap::new();
    for px in buf[..info.buffer_size()].chunks_exact(channels) {
        *counts.entry(px).or_default() += 1;
    }
    let total = (width * height) as usize;
    let background = counts.values().copied().max().unwrap_or(0);
    assert!(
        total - background >= total / 100,
        "{}: blank ({} non-background pixels)",
        path.display(),
        total - background
    );
    assert!(counts.len() >= 16, "{}: only {} colours", path.display(), counts.len());
}

fn check_svg(path: &Path, width: u32, height: u32) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let start = text.find("<svg").unwrap_or_else(|| panic!("{}: no <svg root", path.display()));
    let root = &text[start..text[start..].find('>').map_or(text.len(), |e| start + e)];
    assert!(root.contains(&format!("width=\"{width}\"")), "{}: root {root}", path.display());
    assert!(root.contains(&format!("height=\"{height}\"")), "{}: root {root}", path.display());
    assert!(text.trim_end().ends_with("</svg>"), "{}: not closed", path.display());
    assert!(text.len() > 5_000, "{}: only {} bytes", path.display(), text.len());
    assert!(text.contains("<text"), "{}: no text (axes, titles)", path.display());
    assert!(text.matches("<polyline").count() + text.matches("<rect").count() + text.matches("<circle").count() > 10);
}

#[test]
fn report_writes_every_figure_and_report_md() {
    watchdog(120, "report", || {
        let dir = knot_run("report", false);
        let out = wavechain(&["report", s(&dir)]);
        ok(&out);
        for (stem, w, h) in RUN_FIGURES {
            check_png(&dir.join(format!("{stem}.png")), w, h);
            check_svg(&dir.join(format!("{stem}.svg")), w, h);
        }
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap_or_default();
        assert!(md.contains("| `error.window_max` |"), "{md}");
        assert!(md.contains("| `agents` | 30 |"), "{md}");
        for (stem, _, _) in RUN_FIGURES {
            assert!(md.contains(&format!("]({stem}.png)")), "report.md lacks {stem}.png");
        }
        let _ = std::fs::remove_dir_all(dir.parent().unwrap_or(&dir));
    });
}

#[test]
fn simulate_with_plots_writes_the_figures() {
    watchdog(120, "simulate --plots", || {
        let dir = knot_run("plots", true);
        for (stem, _, _) in RUN_FIGURES {
            assert!(dir.join(format!("{stem}.png")).is_file(), "{stem}.png");
            assert!(dir.join(format!("{stem}.svg")).is_file(), "{stem}.svg");
        }
        assert!(dir.join("report.md").is_file());
        let _ = std::fs::remove_dir_all(dir.parent().unwrap_or(&dir));
    });
}

/// `report` on `dir` fails with exit code 2 and an error naming `file`.
fn fails_naming(dir: &Path, file: &str) {
    let out = wavechain(&["report", s(dir)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(file), "error does not name {file}: {err}");
    assert!(!dir.join("report.md").exists(), "report.md written despite the error");
}

#[test]
fn missing_or_corrupt_files_fail_naming_the_file() {
    watchdog(120, "bad run dirs", || {
        let base = knot_run("bad", false);
        let copy = |name: &str| {
            let d = base.with_file_name(name);
            std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{e}"));
            for f in ["summary.json", "scenario.json", "trajectory.csv", "trajectory.npy", "plan.csv"] {
                std::fs::copy(base.join(f), d.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
            }
            d
        };

        let d = copy("no-summary");
        std::fs::remove_file(d.join("summary.json")).unwrap_or_default();
        fails_naming(&d, "summary.json");

        let d = copy("truncated-npy");
        let bytes = std::fs::read(d.join("trajectory.npy")).unwrap_or_default();
        std::fs::write(d.join("trajectory.npy"), &bytes[..bytes.len() / 2]).unwrap_or_default();
        fails_naming(&d, "trajectory.npy");

        let d = copy("no-npy");
        std::fs::remove_file(d.join("trajectory.npy")).unwrap_or_default();
        fails_naming(&d, "trajectory.npy");

        let d = copy("bad-scenario");
        std::fs::write(d.join("scenario.json"), "{ \"agents\": ").unwrap_or_default();
        fails_naming(&d, "scenario.json");

        let d = copy("bad-plan");
        let plan = std::fs::read_to_string(d.join("plan.csv")).unwrap_or_default();
        std::fs::write(d.join("plan.csv"), plan.replacen("\n0,", "\n0,zero,", 1)).unwrap_or_default();
        fails_naming(&d, "plan.csv");

        let d = copy("no-plan");
        std::fs::remove_file(d.join("plan.csv")).unwrap_or_default();
        fails_naming(&d, "plan.csv");

        let d = base.with_file_name("empty");
        std::fs::create_dir_all(&d).unwrap_or_default();
        fails_naming(&d, "summary.json");

        fails_naming(&base.with_file_name("does-not-exist"), "does-not-exist");
        let _ = std::fs::remove_dir_all(base.parent().unwrap_or(&base));
    });
}

#[test]
fn experiment_csv_is_plotted_against_its_first_column() {
    watchdog(60, "experiment", || {
        let dir = scratch("experiment");
        std::fs::write(
            dir.join("experiment.csv"),
            "loss_rate,window_error_max,window_error_rms,blast_radius_agents,label\n\
             0.0,1e-4,2e-5,0,a\n0.01,3e-3,4e-4,12,b\n0.05,2e-2,3e-3,40,c\n0.1,8e-2,1e-2,71,d\n",
        )
        .unwrap_or_default();
        ok(&wavechain(&["report", s(&dir)]));
        check_png(&dir.join("experiment.png"), 1000, 900);
        check_svg(&dir.join("experiment.svg"), 1000, 900);
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap_or_default();
        assert!(md.contains("| loss_rate | window_error_max |"), "{md}");

        // A quoted field holds a comma (a failed run's message does): one field.
        std::fs::write(
            dir.join("experiment.csv"),
            "agents,status,window_max\n10,ok,1e-3\n20,\"failed: robot 3, then 4\",2e-3\n",
        )
        .unwrap_or_default();
        ok(&wavechain(&["report", s(&dir)]));
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap_or_default();
        assert!(md.contains("| 20 | failed: robot 3, then 4 | 2e-3 |"), "{md}");

        // A non-numeric first column (categories) and errors only: one panel.
        std::fs::write(dir.join("experiment.csv"), "method,window_error_max\none-sided,1e-3\ntwo-sided,4e-4\n")
            .unwrap_or_default();
        ok(&wavechain(&["report", s(&dir)]));
        check_png(&dir.join("experiment.png"), 1000, 560);

        std::fs::write(dir.join("experiment.csv"), "a,b\n1,2,3\n").unwrap_or_default();
        std::fs::remove_file(dir.join("report.md")).unwrap_or_default();
        fails_naming(&dir, "experiment.csv");
        let _ = std::fs::remove_dir_all(&dir);
    });
}

#[test]
fn paper_in_process_writes_the_side_by_side_figures_and_table() {
    watchdog(120, "paper", || {
        let dir = scratch("paper").join("paper");
        let out =
            wavechain(&["paper", "--in-process", "--sizes", "20,40", "--targets", "circle,knot", "--out", s(&dir)]);
        ok(&out);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("[4/4] knot, N = 40"), "no progress: {err}");
        for (stem, w, h) in [
            ("fig1_trajectories", 1280, 600),
            ("fig2_knot", 1500, 1040),
            ("fig3_circle_error", 1500, 600),
            ("fig3_circle_error_log", 1500, 600),
            ("max_error", 1100, 650),
        ] {
            check_png(&dir.join(format!("{stem}.png")), w, h);
            check_svg(&dir.join(format!("{stem}.svg")), w, h);
        }
        let md = std::fs::read_to_string(dir.join("paper.md")).unwrap_or_default();
        assert!(md.contains("| circle | 40 |"), "{md}");
        assert!(md.contains("| knot | 20 |"), "{md}");
        for run in ["circle-20", "circle-40", "knot-20", "knot-40"] {
            assert!(dir.join(run).join("summary.json").is_file(), "{run}");
            assert!(dir.join(run).join("error_log.png").is_file(), "{run}");
        }
        let _ = std::fs::remove_dir_all(dir.parent().unwrap_or(&dir));
    });
}

/// report.md's per-leg tables, in order: (target, "max error at T_i" cell, "window max
/// over [T_i, end]" cell).
fn report_legs(md: &str) -> Vec<(String, String, String)> {
    let legs =
        md.split("### Legs: each against its own target").nth(1).unwrap_or_else(|| panic!("no legs tables:\n{md}"));
    legs.split("#### Leg ")
        .skip(1)
        .map(|section| {
            let kind = section.lines().next().and_then(|l| l.split(": ").nth(1)).unwrap_or_default().to_string();
            let cell = |name: &str| {
                section
                    .lines()
                    .find(|l| l.starts_with(&format!("| {name}")))
                    .and_then(|l| l.split('|').nth(2))
                    .map(|c| c.trim().to_string())
                    .unwrap_or_else(|| panic!("no `{name}` row in leg {section}"))
            };
            (kind, cell("max error at T_"), cell("window max over [T_"))
        })
        .collect()
}

/// The last number of a table cell ("1.2e-5", or "empty: ...: 1.2e-5").
fn last_number(cell: &str) -> f64 {
    cell.split([' ', ':', '('])
        .filter_map(|w| w.trim_end_matches([')', ',', ';']).parse::<f64>().ok())
        .next_back()
        .unwrap_or_else(|| panic!("no number in `{cell}`"))
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().skip(1).map(|l| l.split(',').map(str::to_string).collect()).collect()
}

/// `[[legs]]`: the report measures each leg against its own target (the numbers equal
/// what the simulator accounted at every step, `summary.json`'s `legs`), and plan.csv
/// holds each leg's own plan (the leaders' planned positions are where they were).
/// `examples/reformation.toml` simulated (small N, every 5th step recorded, so the
/// recorded frames alone would miss leg 0's one-step window): report.md has a table per
/// leg whose window errors are summary.json's, leg 0's window (leg 1 takes over at its
/// arrival) shown as empty with the reason, no raw JSON; the snapshots are at each T_i
/// against that leg's target, and the error figures mark every T_i.
#[test]
fn report_of_the_reformation_example_has_a_table_per_leg_with_the_summarys_numbers() {
    watchdog(300, "reformation report", || {
        let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/reformation.toml");
        let dir = scratch("reformation").join("run");
        ok(&wavechain(&["simulate", s(&example), "--agents", "20", "--record-stride", "5", "--out", s(&dir)]));
        ok(&wavechain(&["report", s(&dir)]));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap_or_default())
                .unwrap_or_else(|e| panic!("summary.json: {e}"));
        let legs = summary["legs"].as_array().unwrap_or_else(|| panic!("no legs in {summary}"));
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap_or_default();
        assert!(!md.contains("[{") && !md.contains("{\""), "raw JSON in report.md:\n{md}");
        let reported = report_legs(&md);
        assert_eq!(reported.len(), legs.len(), "{md}");
        assert_eq!(reported.iter().map(|r| r.0.as_str()).collect::<Vec<_>>(), ["circle", "knot", "line"]);
        for (i, (r, l)) in reported.iter().zip(legs).enumerate() {
            let (at, window) = (l["at_arrival_max"].as_f64().unwrap_or(-1.0), l["window_max"].as_f64().unwrap_or(-1.0));
            assert_eq!(last_number(&r.1), format!("{at:.6e}").parse::<f64>().unwrap_or(f64::NAN), "leg {i}: {}", r.1);
            assert_eq!(
                last_number(&r.2),
                format!("{window:.6e}").parse::<f64>().unwrap_or(f64::NAN),
                "leg {i}: {}",
                r.2
            );
            assert!(window > 0.0, "leg {i}: summary window {window}");
        }
        // Legs 0 and 1 end where the next leg starts: at their arrival.
        for i in [0, 1] {
            assert!(
                reported[i].2.starts_with("empty: leg ") && reported[i].2.contains("takes over at"),
                "leg {i}'s window is not shown as empty with its reason: {}",
                reported[i].2
            );
        }
        assert!(!reported[2].2.starts_with("empty"), "{}", reported[2].2);
        assert!(!md.contains("0.000000e0"), "{md}");

        // Snapshots: 0.1 s and each T_i, titled with that leg's target.
        check_png(&dir.join("snapshots.png"), 2000, 540);
        let svg = std::fs::read_to_string(dir.join("snapshots.svg")).unwrap_or_default();
        for title in
            ["T_0 = 2 s: leg 0, circle target", "T_1 = 5 s: leg 1, knot target", "T_2 = 8 s: leg 2, line target"]
        {
            assert!(svg.contains(title), "snapshots.svg has no panel `{title}`");
        }
        for stem in ["error", "error_log"] {
            let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap_or_default();
            assert!(svg.contains("T_0 = 2 s, T_1 = 5 s, T_2 = 8 s"), "{stem}.svg does not mark every T_i");
        }
        let _ = std::fs::remove_dir_all(dir.parent().unwrap_or(&dir));
    });
}

/// `study` runs its simulations on all cores: its tables are those of one simulation at
/// a time (`--jobs 1`) but for the plan times, and no progress bar is drawn when stderr
/// is not a terminal.
#[test]
fn study_on_all_cores_prints_the_tables_of_the_sequential_study() {
    watchdog(400, "study", || {
        let args = ["study", "--sizes", "20,30", "--times", "0.8,1.5"];
        let study = |jobs: &str| {
            let mut a = args.to_vec();
            a.extend(["--jobs", jobs]);
            let out = wavechain(&a);
            ok(&out);
            let err = String::from_utf8_lossy(&out.stderr).into_owned();
            assert!(!err.contains(" runs ("), "a progress bar on a stderr that is no terminal: {err}");
            String::from_utf8_lossy(&out.stdout).into_owned()
        };
        // The refinement table's last column is the planning time: wall clock.
        let tables = |md: &str| -> Vec<String> {
            md.lines()
                .map(|l| match l.matches('|').count() {
                    9 => l.rsplitn(3, '|').nth(2).unwrap_or(l).to_string(),
                    _ => l.to_string(),
                })
                .collect()
        };
        let (one, all) = (study("1"), study("4"));
        assert!(one.contains("### Continuum plan vs plan refined") && one.matches("\n| 30 |").count() >= 2, "{one}");
        assert!(one.contains("refused (T <= T_min"), "{one}");
        assert_eq!(tables(&one), tables(&all), "the parallel study differs from the sequential one");
        let out = wavechain(&["study", "--sizes", "20", "--jobs", "0"]);
        assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    });
}

/// clap's own errors print once (`error: ...`), with exit code 2.
#[test]
fn a_bad_flag_is_one_error_line_and_exit_2() {
    watchdog(60, "clap error", || {
        let out = wavechain(&["report", "--no-such-flag"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.starts_with("error: unexpected argument '--no-such-flag'"), "{err}");
        assert_eq!(err.matches("error:").count(), 1, "{err}");
    });
}

#[test]
fn report_of_a_reformation_run_measures_each_leg_against_its_own_target() {
    watchdog(300, "re-formation report", || {
        let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/reformation.toml");
        let base = scratch("legs-report");
        let (run, sim) = (base.join("run"), base.join("sim"));
        let common = ["--agents", "20", "--record-stride", "1", "--robots", "self"];
        let mut args = vec!["run", s(&example), "--out", s(&run)];
        args.extend(common);
        ok(&wavechain(&args));
        let mut args = vec!["simulate", s(&example), "--out", s(&sim)];
        args.extend(&common[..4]);
        ok(&wavechain(&args));
        ok(&wavechain(&["report", s(&run)]));

        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(sim.join("summary.json")).unwrap_or_default())
                .unwrap_or_else(|e| panic!("summary.json: {e}"));
        let legs = summary["legs"].as_array().unwrap_or_else(|| panic!("no legs in {summary}"));
        let md = std::fs::read_to_string(run.join("report.md")).unwrap_or_default();
        let reported = report_legs(&md);
        assert_eq!(reported.len(), 3, "{md}");
        assert_eq!(legs.len(), 3, "{summary}");
        let kinds: Vec<&str> = reported.iter().map(|r| r.0.as_str()).collect();
        assert_eq!(kinds, ["circle", "knot", "line"]);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs().max(1e-300);
        for (i, (r, l)) in reported.iter().zip(legs).enumerate() {
            let (at, window) = (l["at_arrival_max"].as_f64().unwrap_or(-1.0), l["window_max"].as_f64().unwrap_or(-1.0));
            let (r_at, r_window) = (last_number(&r.1), last_number(&r.2));
            assert!(close(r_at, at), "leg {i}: report at arrival {r_at} vs summary {at}");
            assert!(close(r_window, window), "leg {i}: report window {r_window} vs summary {window}");
        }

        // plan.csv: the leaders' planned position at each recorded step is where they
        // were (they replay their plan exactly); the run's equals the simulator's.
        let plan = csv_rows(&run.join("plan.csv"));
        assert_eq!(plan, csv_rows(&sim.join("plan.csv")), "run and simulate wrote different plans");
        let traj = csv_rows(&run.join("trajectory.csv"));
        let n = 20;
        assert_eq!(traj.len(), plan.len() * n);
        for (f, row) in plan.iter().enumerate() {
            for (agent, col) in [(0usize, 2usize), (n - 1, 11)] {
                let at = &traj[f * n + agent];
                assert_eq!(at[0], row[0], "frame {f}: step");
                assert_eq!(&at[3..6], &row[col..col + 3], "frame {f}: leader {agent} is not where plan.csv says");
            }
        }
        let _ = std::fs::remove_dir_all(&base);
    });
}
