//! Reading a run directory back: every file checked, every problem naming its file.

use std::fs;
use std::path::{Path, PathBuf};

use serde_json::Value;
use wavechain_config::{InitialSpec, Scenario, TargetSpec};

use wavechain_agent::metrics::norm;

use super::ReportError;
use crate::record::Recording;
use crate::setup::Setup;
use crate::sim::{max_error, LegWindows};

/// Samples of the dense target curve drawn under the agents.
const CURVE_SAMPLES: usize = 600;

/// One run directory, loaded and checked.
#[derive(Debug)]
pub struct RunData {
    pub dir: PathBuf,
    /// `summary.json` as read (kept generic: it grows new fields over time).
    pub summary: Value,
    pub scenario: Scenario,
    pub n: usize,
    pub dims: usize,
    pub t_arrive: f64,
    pub wave_speed: f64,
    /// Time of each recorded frame.
    pub times: Vec<f64>,
    /// The step of each recorded frame.
    pub steps: Vec<u64>,
    /// `positions[f * n + j]`.
    pub positions: Vec<[f64; 3]>,
    /// Each manoeuvre's target (leg 0 is `target`, then `[[legs]]`), when they could be
    /// rebuilt; empty otherwise.
    pub legs: Vec<LegTarget>,
    /// The leg in charge of each frame (`Setup::leg_at` of its step).
    pub frame_leg: Vec<usize>,
    /// `|z_j - p_j|` against the target of the leg in charge, frame-major like `positions`.
    pub errors: Option<Vec<f64>>,
    /// With `[[legs]]`: each leg's error against its own target.
    pub leg_errors: Vec<LegReport>,
    pub plan: PlanTable,
    /// Things the report could not show, said in `report.md`.
    pub notes: Vec<String>,
}

/// One manoeuvre's target as the report draws it.
#[derive(Debug, Clone)]
pub struct LegTarget {
    /// The target's kind ("circle", "knot", ...).
    pub kind: &'static str,
    pub t_arrive_secs: f64,
    /// `p_j`.
    pub targets: Vec<[f64; 3]>,
    /// The dense target curve.
    pub curve: Vec<[f64; 3]>,
}

/// One leg's error against its own target. The numbers are `summary.json`'s `legs`
/// (the simulator's accounting at every step) when it has them; otherwise (a `run`
/// directory) they are read from the recorded frames with the simulator's windows
/// (`sim::LegWindows`): equal to the simulator's when every step is recorded
/// (`record_stride = 1`), over the recorded steps only otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegReport {
    pub kind: &'static str,
    /// The leg's hand-over: when it takes charge (0 for leg 0).
    pub start_secs: f64,
    pub t_arrive_secs: f64,
    /// The error at the arrival step (`from_summary`), else at the recorded frame
    /// nearest it (`at_arrival_secs`).
    pub at_arrival_max: f64,
    pub at_arrival_secs: f64,
    /// Max over `[T_i, window_end_secs]`; `None` when no step (or, read from the frames,
    /// no recorded frame) falls in it.
    pub window_max: Option<f64>,
    pub window_end_secs: f64,
    /// The next leg's hand-over, when it cuts this leg's window `[T_i, T_i + 2/c]`
    /// short: at `T_i` itself no step after the arrival is this leg's.
    pub cut_by_next: Option<f64>,
    /// The numbers are `summary.json`'s (every step), not the recorded frames'.
    pub from_summary: bool,
}

/// `plan.csv`: a header and numeric rows.
#[derive(Debug, Clone)]
pub struct PlanTable {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl PlanTable {
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }
}

impl RunData {
    pub fn frames(&self) -> usize {
        self.times.len()
    }

    pub fn at(&self, frame: usize, agent: usize) -> [f64; 3] {
        self.positions[frame * self.n + agent]
    }

    pub fn error(&self, frame: usize, agent: usize) -> Option<f64> {
        self.errors.as_ref().map(|e| e[frame * self.n + agent])
    }

    /// The target of the leg in charge at `frame`, if the targets were rebuilt.
    pub fn leg_target(&self, frame: usize) -> Option<&LegTarget> {
        self.legs.get(self.frame_leg.get(frame).copied().unwrap_or(0))
    }

    /// Every point of every leg's target curve (for axis ranges).
    pub fn all_curve_points(&self) -> impl Iterator<Item = [f64; 3]> + '_ {
        self.legs.iter().flat_map(|l| l.curve.iter().copied())
    }

    /// Up to `k` evenly spaced agents, both ends included.
    pub fn sample_agents(&self, k: usize) -> Vec<usize> {
        sample_indices(self.n, k)
    }

    /// The frame whose time is nearest `t`.
    pub fn frame_near(&self, t: f64) -> usize {
        let mut best = 0;
        for (f, &tf) in self.times.iter().enumerate() {
            if (tf - t).abs() < (self.times[best] - t).abs() {
                best = f;
            }
        }
        best
    }

    /// Max over agents of the error, per frame.
    pub fn max_error_per_frame(&self) -> Option<Vec<f64>> {
        let e = self.errors.as_ref()?;
        Some(e.chunks(self.n).map(|c| c.iter().fold(0.0f64, |a, &b| a.max(b))).collect())
    }

    /// A short label: "circle, N = 100".
    pub fn label(&self) -> String {
        format!("{}, N = {}", self.scenario.target.kind_name(), self.n)
    }

    /// Every arrival time: T, or with `[[legs]]` each leg's T_i.
    pub fn arrivals(&self) -> Vec<f64> {
        if self.legs.len() > 1 {
            self.legs.iter().map(|l| l.t_arrive_secs).collect()
        } else {
            vec![self.t_arrive]
        }
    }

    /// The end of the last arrival's window, T + 2/c (with `[[legs]]`: the last leg's).
    pub fn window_end(&self) -> f64 {
        self.arrivals().last().copied().unwrap_or(self.t_arrive) + 2.0 / self.wave_speed
    }

    /// A number of summary.json by dotted path ("error.window_max").
    pub fn summary_f64(&self, path: &str) -> Option<f64> {
        path.split('.').try_fold(&self.summary, |v, k| v.get(k))?.as_f64()
    }
}

pub fn sample_indices(n: usize, k: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    let k = k.clamp(1, n);
    if k == 1 {
        return vec![0];
    }
    let mut v: Vec<usize> = (0..k).map(|i| ((i * (n - 1)) as f64 / (k - 1) as f64).round() as usize).collect();
    v.dedup();
    v
}

fn corrupt(file: &Path, reason: impl Into<String>) -> ReportError {
    ReportError::Corrupt { file: file.to_path_buf(), reason: reason.into() }
}

fn read_text(file: &Path) -> Result<String, ReportError> {
    match fs::read(file) {
        Ok(bytes) => String::from_utf8(bytes).map_err(|_| corrupt(file, "not UTF-8 text")),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(ReportError::Missing { file: file.to_path_buf() }),
        Err(e) => Err(ReportError::Read { file: file.to_path_buf(), source: e }),
    }
}

/// Whether `dir` looks like a run directory (has a summary.json).
pub fn is_run_dir(dir: &Path) -> bool {
    dir.join("summary.json").is_file()
}

/// Load and check a run directory.
/// Kept whole: it reads the directory's files one after another, each check and note
/// naming the file it is about.
pub fn load_run(dir: &Path) -> Result<RunData, ReportError> {
    let mut notes = Vec::new();

    let f = dir.join("summary.json");
    let summary: Value = serde_json::from_str(&read_text(&f)?).map_err(|e| corrupt(&f, e.to_string()))?;
    let summary_agents =
        summary.get("agents").and_then(Value::as_u64).ok_or_else(|| corrupt(&f, "no `agents` number"))? as usize;

    let f = dir.join("scenario.json");
    let mut scenario: Scenario = serde_json::from_str(&read_text(&f)?).map_err(|e| corrupt(&f, e.to_string()))?;
    if scenario.agents != summary_agents {
        return Err(corrupt(&f, format!("has {} agents, summary.json says {summary_agents}", scenario.agents)));
    }
    let points_ok = reload_points(&mut scenario, &mut notes);

    let f = dir.join("trajectory.npy");
    if !f.exists() {
        return Err(ReportError::Missing { file: f });
    }
    let (shape, values) = Recording::read_npy(&f).map_err(|e| match e.kind() {
        std::io::ErrorKind::InvalidData => corrupt(&f, strip_prefix(&e.to_string(), &f)),
        _ => ReportError::Read { file: f.clone(), source: e },
    })?;
    if shape.len() != 3 || shape[2] != 3 {
        return Err(corrupt(&f, format!("shape {shape:?}, expected (frames, N, 3)")));
    }
    let (frames, n) = (shape[0], shape[1]);
    if n != summary_agents {
        return Err(corrupt(&f, format!("has {n} agents, summary.json says {summary_agents}")));
    }
    if frames == 0 {
        return Err(corrupt(&f, "has no frames"));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(corrupt(&f, "holds non-finite positions"));
    }
    let positions: Vec<[f64; 3]> = values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();

    // Frame times: the recorded steps of the scenario; a cut-short run recorded fewer
    // frames (and its last one may be off the stride), so then trajectory.csv says.
    let dt = scenario.dt_secs();
    let stride = scenario.record_stride().max(1);
    let steps = scenario.steps();
    let recorded: Vec<u64> = (0..=steps).filter(|k| k % stride == 0 || *k == steps).collect();
    let times: Vec<f64> = if recorded.len() == frames {
        recorded.iter().map(|&k| k as f64 * dt).collect()
    } else {
        csv_times(&dir.join("trajectory.csv"), frames)?
    };

    let f = dir.join("plan.csv");
    let plan = read_plan(&f)?;

    let frame_steps: Vec<u64> =
        if recorded.len() == frames { recorded } else { times.iter().map(|t| (t / dt).round() as u64).collect() };
    let (mut legs, mut frame_leg, mut errors, mut leg_errors) = (Vec::new(), vec![0; frames], None, Vec::new());
    if points_ok {
        // The targets do not depend on the law: a run of a user's law (a name this binary
        // may not know) is rebuilt with the reference one.
        let reference = wavechain_config::Scenario { law: Default::default(), ..scenario.clone() };
        match Setup::new(reference) {
            Ok(setup) => {
                let kinds: Vec<&TargetSpec> =
                    std::iter::once(&scenario.target).chain(scenario.legs.iter().map(|l| &l.target)).collect();
                for (leg, spec) in setup.legs.iter().zip(kinds) {
                    let shaped = wavechain_leader::scenario::shaped(spec, &scenario);
                    legs.push(LegTarget {
                        kind: spec.kind_name(),
                        t_arrive_secs: leg.t_arrive_secs,
                        targets: leg.targets.clone(),
                        curve: (0..=CURVE_SAMPLES).map(|i| shaped.point(i as f64 / CURVE_SAMPLES as f64)).collect(),
                    });
                }
                frame_leg = frame_steps.iter().map(|&k| setup.leg_at(k)).collect();
                let frame = |f: usize| positions[f * n..(f + 1) * n].iter().copied();
                errors = Some(
                    (0..frames)
                        .flat_map(|f| {
                            let p = &setup.legs[frame_leg[f]].targets;
                            frame(f).zip(p).map(|(z, p)| norm(std::array::from_fn(|d| z[d] - p[d])))
                        })
                        .collect::<Vec<f64>>(),
                );
                if setup.legs.len() > 1 {
                    leg_errors = leg_reports(&setup, &summary, &frame_steps, &frame, &legs);
                }
            }
            Err(e) => notes.push(format!("the target could not be rebuilt from scenario.json ({e}): no error figures")),
        }
    }

    Ok(RunData {
        dir: dir.to_path_buf(),
        summary,
        n,
        dims: scenario.dims(),
        t_arrive: scenario.t_arrive_secs,
        wave_speed: scenario.wave_speed,
        scenario,
        times,
        steps: frame_steps,
        positions,
        legs,
        frame_leg,
        errors,
        leg_errors,
        plan,
        notes,
    })
}

/// Each leg against its own target: `summary.json`'s `legs` where it has them (every
/// step), else the recorded frames with the simulator's windows (the same rule,
/// `sim::LegWindows`).
fn leg_reports<I: Iterator<Item = [f64; 3]> + Clone>(
    setup: &Setup,
    summary: &Value,
    frame_steps: &[u64],
    frame: &dyn Fn(usize) -> I,
    legs: &[LegTarget],
) -> Vec<LegReport> {
    let windows = LegWindows::new(setup);
    let accounted = summary.get("legs").and_then(Value::as_array).filter(|l| l.len() == setup.legs.len());
    (0..setup.legs.len())
        .map(|i| {
            let targets = &setup.legs[i].targets;
            let [lo, hi] = windows.bounds[i];
            let t_arrive_secs = setup.legs[i].t_arrive_secs;
            let next = setup.legs.get(i + 1).map(|l| l.handover_step);
            let cut_by_next = next.filter(|&k| k <= hi).map(|k| setup.t_of(k));
            let start_secs = if i == 0 { 0.0 } else { setup.t_of(setup.legs[i].handover_step) };
            let from = |l: &Value, key: &str| l.get(key).and_then(Value::as_f64);
            if let Some(l) = accounted.map(|a| &a[i]) {
                if let (Some(at), Some(window), Some(end)) =
                    (from(l, "at_arrival_max"), from(l, "window_max"), from(l, "window_end_secs"))
                {
                    return LegReport {
                        kind: legs[i].kind,
                        start_secs,
                        t_arrive_secs,
                        at_arrival_max: at,
                        at_arrival_secs: setup.t_of(windows.arrive[i]),
                        window_max: (lo <= hi).then_some(window),
                        window_end_secs: end,
                        cut_by_next,
                        from_summary: true,
                    };
                }
            }
            let in_window: Vec<usize> =
                (0..frame_steps.len()).filter(|&f| windows.in_window(i, frame_steps[f])).collect();
            let window_max = (!in_window.is_empty())
                .then(|| in_window.iter().map(|&f| max_error(frame(f), targets)).fold(0.0f64, f64::max));
            let arrive = windows.arrive[i];
            let nearest = (0..frame_steps.len()).min_by_key(|&f| frame_steps[f].abs_diff(arrive)).unwrap_or(0);
            LegReport {
                kind: legs[i].kind,
                start_secs,
                t_arrive_secs,
                at_arrival_max: max_error(frame(nearest), targets),
                at_arrival_secs: setup.t_of(frame_steps[nearest]),
                window_max,
                window_end_secs: windows.errors[i].window_end_secs,
                cut_by_next,
                from_summary: false,
            }
        })
        .collect()
}

fn strip_prefix(msg: &str, file: &Path) -> String {
    msg.strip_prefix(&format!("{}: ", file.display())).unwrap_or(msg).to_string()
}

/// Points targets keep their points out of scenario.json: read them again from the file.
fn reload_points(scenario: &mut Scenario, notes: &mut Vec<String>) -> bool {
    let mut ok = true;
    let mut fill = |spec: &mut TargetSpec, key: &str| {
        if let TargetSpec::Points { file, points, .. } = spec {
            let read = fs::read_to_string(&*file).map_err(|e| e.to_string()).and_then(|t| {
                wavechain_config::parse_points(&t, &file.display().to_string(), key)
                    .map_err(|p| p.iter().map(|p| p.message.clone()).collect::<Vec<_>>().join("; "))
            });
            match read {
                Ok((p, _)) => *points = p,
                Err(e) => {
                    notes.push(format!(
                        "the points file {} of `{key}` could not be read again ({e}): no target overlay or error figures",
                        file.display()
                    ));
                    ok = false;
                }
            }
        }
    };
    fill(&mut scenario.target, "target");
    if let InitialSpec::Curve { curve } = &mut scenario.initial {
        fill(curve, "initial.curve");
    }
    ok
}

/// The distinct frame times of trajectory.csv (`step,t_secs,agent,x,y,z`).
fn csv_times(f: &Path, frames: usize) -> Result<Vec<f64>, ReportError> {
    let text = read_text(f)?;
    let mut times = Vec::with_capacity(frames);
    for (i, line) in text.lines().enumerate().skip(1) {
        let mut it = line.split(',');
        let (_, t, agent) = (it.next(), it.next(), it.next());
        if agent.map(str::trim) == Some("0") {
            let t: f64 = t
                .and_then(|t| t.trim().parse().ok())
                .ok_or_else(|| corrupt(f, format!("line {}: bad t_secs", i + 1)))?;
            times.push(t);
        }
    }
    if times.len() != frames {
        return Err(corrupt(f, format!("has {} frames, trajectory.npy has {frames}", times.len())));
    }
    Ok(times)
}

/// `plan.csv`: a header of names, then rows of numbers, all the same width.
pub fn read_plan(f: &Path) -> Result<PlanTable, ReportError> {
    let table = read_numeric_csv(f)?;
    for need in ["t_secs", "left_x", "left_vx", "left_ax"] {
        if !table.columns.iter().any(|c| c == need) {
            return Err(corrupt(f, format!("no `{need}` column")));
        }
    }
    let rows = table
        .rows
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.into_iter()
                .map(|v| v.ok_or_else(|| corrupt(f, format!("line {}: a value is not a number", i + 2))))
                .collect::<Result<Vec<f64>, _>>()
        })
        .collect::<Result<Vec<_>, _>>()?;
    if rows.is_empty() {
        return Err(corrupt(f, "has no rows"));
    }
    Ok(PlanTable { columns: table.columns, rows })
}

/// A CSV with a header; each cell parsed as a number where it is one.
#[derive(Debug, Clone)]
pub struct CsvTable {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<Option<f64>>>,
    pub raw: Vec<Vec<String>>,
}

pub fn read_numeric_csv(f: &Path) -> Result<CsvTable, ReportError> {
    let text = read_text(f)?;
    let mut records = parse_csv(&text)
        .map_err(|(line, reason)| corrupt(f, format!("line {line}: {reason}")))?
        .into_iter()
        .filter(|(_, r)| !(r.len() == 1 && r[0].trim().is_empty()));
    let (_, header) = records.next().ok_or_else(|| corrupt(f, "is empty"))?;
    let columns: Vec<String> = header.iter().map(|c| c.trim().to_string()).collect();
    let (mut rows, mut raw) = (Vec::new(), Vec::new());
    for (line, record) in records {
        let cells: Vec<String> = record.iter().map(|c| c.trim().to_string()).collect();
        if cells.len() != columns.len() {
            return Err(corrupt(f, format!("line {line}: {} fields, the header has {}", cells.len(), columns.len())));
        }
        rows.push(cells.iter().map(|c| c.parse::<f64>().ok().filter(|v| v.is_finite())).collect());
        raw.push(cells);
    }
    Ok(CsvTable { columns, rows, raw })
}

/// A CSV record's fields, with the line the record starts on.
pub type CsvRecord = (usize, Vec<String>);

/// CSV records (RFC 4180) with the line each starts on: fields separated by commas,
/// records by LF or CRLF; a field in double quotes may hold commas, line breaks and
/// doubled quotes (`""` for one `"`). An unclosed quote, or text after a closing quote
/// before the next separator, is an error at its line.
pub fn parse_csv(text: &str) -> Result<Vec<CsvRecord>, (usize, String)> {
    let mut records = Vec::new();
    let (mut record, mut field) = (Vec::new(), String::new());
    let (mut line, mut start) = (1usize, 1usize);
    let mut chars = text.chars().peekable();
    // Whether the current field was quoted (and its closing quote seen).
    let mut quoted_done = false;
    while let Some(c) = chars.next() {
        match c {
            '"' if field.is_empty() && !quoted_done => {
                let opened = line;
                loop {
                    match chars.next() {
                        Some('"') if chars.peek() == Some(&'"') => {
                            chars.next();
                            field.push('"');
                        }
                        Some('"') => break,
                        Some(ch) => {
                            if ch == '\n' {
                                line += 1;
                            }
                            field.push(ch);
                        }
                        None => return Err((opened, "a quoted field is not closed".into())),
                    }
                }
                quoted_done = true;
            }
            ',' => {
                record.push(std::mem::take(&mut field));
                quoted_done = false;
            }
            '\r' if chars.peek() == Some(&'\n') => {}
            '\n' => {
                record.push(std::mem::take(&mut field));
                records.push((start, std::mem::take(&mut record)));
                quoted_done = false;
                line += 1;
                start = line;
            }
            _ if quoted_done => return Err((line, format!("`{c}` after a closing quote"))),
            _ => field.push(c),
        }
    }
    if !field.is_empty() || !record.is_empty() || quoted_done {
        record.push(field);
        records.push((start, record));
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use super::parse_csv;

    fn fields(text: &str) -> Vec<Vec<String>> {
        parse_csv(text).unwrap_or_else(|e| panic!("{e:?}")).into_iter().map(|(_, r)| r).collect()
    }

    #[test]
    fn quoted_fields_keep_their_commas_quotes_and_line_breaks() {
        let rows = fields("run,status,x\r\n0,\"failed: a, b\",1.5\n1,\"say \"\"hi\"\"\",2\n2,\"two\nlines\",3");
        assert_eq!(rows[0], ["run", "status", "x"]);
        assert_eq!(rows[1], ["0", "failed: a, b", "1.5"]);
        assert_eq!(rows[2], ["1", "say \"hi\"", "2"]);
        assert_eq!(rows[3], ["2", "two\nlines", "3"]);
        assert_eq!(rows.len(), 4);
        let lines: Vec<usize> = parse_csv("a\n\"b\nc\"\nd\n").unwrap_or_default().iter().map(|r| r.0).collect();
        assert_eq!(lines, [1, 2, 4]);
        assert_eq!(fields("a,,\"\"\n"), [["a", "", ""]]);
    }

    #[test]
    fn broken_quotes_are_errors_at_their_line() {
        assert_eq!(parse_csv("a\n\"open,1\n2").map(|_| ()), Err((2, "a quoted field is not closed".into())));
        assert!(parse_csv("a\n\"x\"y,1").is_err_and(|e| e.0 == 2));
    }
}
