//! Semantic checks on a deserialized scenario, in one pass: every problem is collected,
//! and a check that needs a sound value of another field (N, the timing) is skipped only
//! when that field is itself reported.

use crate::formation::{InitialSpec, TargetSpec};
use crate::types::Scenario;
use crate::Problem;

/// Smallest and largest number of agents.
pub const AGENTS_RANGE: (usize, usize) = (3, 100_000);
// A state file of the largest chain is within the state file's limit.
const _: () = assert!(crate::state_file::MAX_STATE_ROBOTS >= AGENTS_RANGE.1);
/// Largest number of integration steps of one run.
pub const MAX_STEPS: u64 = 50_000_000;
/// Largest agents x steps of one run.
pub const MAX_AGENT_STEPS: f64 = 2e10;
/// Largest number of recorded agent samples (frames x agents) of one run.
pub const MAX_RECORDED_SAMPLES: f64 = 1e9;
/// Largest number of rows (dimensions) of a sine series.
pub const MAX_SINE_ROWS: usize = 3;
/// Largest number of terms per sine-series row.
pub const MAX_SINE_TERMS: usize = 1000;
/// Smallest number of points of a `points` target.
pub const MIN_POINTS: usize = 4;

struct Checker {
    problems: Vec<Problem>,
}

impl Checker {
    fn push(&mut self, key: &str, message: String) {
        self.problems.push(Problem::new(key, message));
    }

    /// True if finite; otherwise records a problem.
    fn finite(&mut self, key: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.push(key, format!("must be a finite number, got {v}"));
            false
        }
    }

    fn finite3(&mut self, key: &str, v: &[f64; 3]) -> bool {
        let mut ok = true;
        for (i, x) in v.iter().enumerate() {
            ok &= self.finite(&format!("{key}[{i}]"), *x);
        }
        ok
    }

    fn positive(&mut self, key: &str, v: f64) -> bool {
        if !self.finite(key, v) {
            return false;
        }
        if v <= 0.0 {
            self.push(key, format!("must be > 0, got {v}"));
            return false;
        }
        true
    }

    fn non_negative(&mut self, key: &str, v: f64) -> bool {
        if !self.finite(key, v) {
            return false;
        }
        if v < 0.0 {
            self.push(key, format!("must be >= 0, got {v}"));
            return false;
        }
        true
    }

    fn curve(&mut self, prefix: &str, t: &TargetSpec) {
        let k = |name: &str| format!("{prefix}.{name}");
        match t {
            TargetSpec::Line { from, to } => {
                self.finite3(&k("from"), from);
                self.finite3(&k("to"), to);
            }
            TargetSpec::Circle { center, radius, start_angle_rad, .. } => {
                self.finite3(&k("center"), center);
                self.positive(&k("radius"), *radius);
                self.finite(&k("start_angle_rad"), *start_angle_rad);
            }
            TargetSpec::Knot { frequencies, phases, amplitude, center } => {
                self.finite3(&k("frequencies"), frequencies);
                self.finite3(&k("phases"), phases);
                self.finite3(&k("amplitude"), amplitude);
                self.finite3(&k("center"), center);
            }
            TargetSpec::SineSeries { coefficients, from, to } => {
                self.finite3(&k("from"), from);
                self.finite3(&k("to"), to);
                let key = k("coefficients");
                if coefficients.is_empty() || coefficients.len() > MAX_SINE_ROWS {
                    self.push(
                        &key,
                        format!("needs 1 to {MAX_SINE_ROWS} rows (one per dimension), got {}", coefficients.len()),
                    );
                }
                for (i, row) in coefficients.iter().enumerate().take(MAX_SINE_ROWS) {
                    if row.len() > MAX_SINE_TERMS {
                        self.push(
                            &format!("{key}[{i}]"),
                            format!("has {} terms; at most {MAX_SINE_TERMS} are allowed", row.len()),
                        );
                        continue;
                    }
                    for (n, c) in row.iter().enumerate() {
                        self.finite(&format!("{key}[{i}][{n}]"), *c);
                    }
                }
            }
            TargetSpec::Points { file, points, .. } => {
                if file.as_os_str().is_empty() {
                    self.push(&k("file"), "kind = \"points\" needs `file = \"path/to/points.csv\"`".to_string());
                } else if points.len() < MIN_POINTS {
                    self.push(
                        &k("file"),
                        format!("{} has {} points; at least {MIN_POINTS} are needed", file.display(), points.len()),
                    );
                }
                if let Some((i, _)) = points.iter().enumerate().find(|(_, p)| p.iter().any(|v| !v.is_finite())) {
                    self.push(&k("file"), format!("point {} is not finite", i + 1));
                }
            }
        }
    }
}

/// `[hosts]`: slices that fit the hosts and the chain (the endpoints themselves are
/// checked when the orchestrator reaches them).
fn hosts(c: &mut Checker, s: &Scenario) {
    let h = &s.hosts;
    let k = h.endpoints.len();
    if k == 0 {
        for (key, set) in [
            ("hosts.slices", h.slices.is_some()),
            ("hosts.slice_weights", h.slice_weights.is_some()),
            ("hosts.keys", h.keys.is_some()),
        ] {
            if set {
                c.push(key, "needs hosts.endpoints (the hosts it is for)".into());
            }
        }
        return;
    }
    if h.slices.is_some() && h.slice_weights.is_some() {
        c.push("hosts.slice_weights", "give hosts.slices or hosts.slice_weights, not both".into());
    }
    if let Some(sizes) = &h.slices {
        let sum: usize = sizes.iter().sum();
        if sizes.len() != k {
            c.push("hosts.slices", format!("{} sizes for {k} hosts", sizes.len()));
        } else if sizes.contains(&0) {
            c.push("hosts.slices", "every host's slice needs at least one robot".into());
        } else if sum != s.agents {
            c.push("hosts.slices", format!("the sizes add up to {sum}, the chain has {} robots", s.agents));
        }
    }
    if let Some(w) = &h.slice_weights {
        if w.len() != k {
            c.push("hosts.slice_weights", format!("{} weights for {k} hosts", w.len()));
        }
        for (i, x) in w.iter().enumerate() {
            c.positive(&format!("hosts.slice_weights[{i}]"), *x);
        }
    }
    if k > s.agents {
        c.push("hosts.endpoints", format!("{k} hosts for a chain of {} robots", s.agents));
    }
}

impl Scenario {
    /// The semantic checks (origin `scenario`, no line information).
    pub fn validate(&self) -> Vec<Problem> {
        validate(self)
    }
}

/// Validate a scenario; see [`Scenario::validate`].
pub fn validate(s: &Scenario) -> Vec<Problem> {
    let faults: Vec<(usize, &crate::Fault)> = s.fault.iter().enumerate().collect();
    validate_with(s, &faults)
}

/// Validate a scenario whose faults are `faults` (each with its index as written: the
/// loader passes the ones that parsed when others did not).
pub(crate) fn validate_with(s: &Scenario, faults: &[(usize, &crate::Fault)]) -> Vec<Problem> {
    let mut c = Checker { problems: Vec::new() };
    let agents_ok = agents(&mut c, s);
    c.problems.extend(crate::law::problems(&s.law));
    rk4_limits(&mut c, s, faults);
    hosts(&mut c, s);
    dims(&mut c, s);
    let (c_ok, t_ok) = arrival(&mut c, s);
    gevrey(&mut c, s);
    let dt_ok = time_step(&mut c, s, agents_ok, c_ok);
    let dur_ok = duration(&mut c, s, t_ok, c_ok);
    if agents_ok && c_ok && dt_ok && dur_ok {
        work(&mut c, s);
    }
    c.curve("target", &s.target);
    for (i, leg) in s.legs.iter().enumerate() {
        c.curve(&format!("legs[{i}].target"), &leg.target);
    }
    feedback(&mut c, s, agents_ok && c_ok && t_ok && dt_ok);
    if s.refine == Some(crate::Refine::Discrete) && s.integrator != crate::Integrator::Verlet {
        c.push(
            "refine",
            "refine = \"discrete\" models the chain's Verlet steps: it needs integrator = \"verlet\"".into(),
        );
    }
    initial(&mut c, s);
    runtime(&mut c, s);
    ros2(&mut c, &s.ros2);
    let timing_ok = agents_ok && c_ok && t_ok && dt_ok && dur_ok && s.duration_secs().is_finite();
    self::faults(&mut c, s, faults, agents_ok, timing_ok);
    c.problems
}

/// N within [`AGENTS_RANGE`]; whether it is.
fn agents(c: &mut Checker, s: &Scenario) -> bool {
    let agents_ok = (AGENTS_RANGE.0..=AGENTS_RANGE.1).contains(&s.agents);
    if !agents_ok {
        c.push(
            "agents",
            format!(
                "must be between {} and {} (it counts both leaders), got {}",
                AGENTS_RANGE.0, AGENTS_RANGE.1, s.agents
            ),
        );
    }
    agents_ok
}

/// What the RK4 chain cannot run: faults and laws other than the paper's.
fn rk4_limits(c: &mut Checker, s: &Scenario, faults: &[(usize, &crate::Fault)]) {
    if s.integrator == crate::Integrator::Rk4 {
        // The RK4 chain is the paper's law on whole-chain stages: no robot steps, so
        // nothing a fault or another law could act on.
        for (i, f) in faults {
            c.push(
                &format!("fault[{i}].kind"),
                format!(
                    "integrator = \"rk4\" runs no faults (a `{}` fault acts on the robots' Verlet steps); use integrator = \"verlet\"",
                    f.kind.name()
                ),
            );
        }
        if s.law.kind != crate::law::LawTable::default().kind {
            c.push(
                "law.kind",
                format!(
                    "integrator = \"rk4\" steps the paper's law only, not law `{}`; use integrator = \"verlet\"",
                    s.law.kind
                ),
            );
        }
    }
}

fn dims(c: &mut Checker, s: &Scenario) {
    if let Some(d) = s.dims {
        if !(1..=3).contains(&d) {
            c.push("dims", format!("must be 1, 2 or 3, got {d}"));
        }
    }
}

/// The wave speed and the arrival time, against the method's minimum; whether each is
/// sound: `(c_ok, t_ok)`.
fn arrival(c: &mut Checker, s: &Scenario) -> (bool, bool) {
    let c_ok = c.positive("wave_speed", s.wave_speed);
    let t_ok = c.finite("t_arrive_secs", s.t_arrive_secs);
    if c_ok && t_ok {
        let t_min = s.t_min_secs();
        if s.t_arrive_secs <= t_min {
            let formula = match s.method {
                crate::Method::OneSided => "2/c",
                crate::Method::TwoSided => "1/c",
            };
            c.push(
                "t_arrive_secs",
                format!(
                    "{} s is at or below the minimum arrival time T_min = {} s of method {} ({} with c = {})",
                    s.t_arrive_secs,
                    t_min,
                    s.method.name(),
                    formula,
                    s.wave_speed
                ),
            );
        }
    }
    (c_ok, t_ok)
}

fn gevrey(c: &mut Checker, s: &Scenario) {
    if c.finite("gevrey_sigma", s.gevrey_sigma) && s.gevrey_sigma <= 1.0 {
        c.push(
            "gevrey_sigma",
            format!(
                "must be > 1 (a Gevrey step of order 1 would be analytic and cannot be flat at both ends), got {}",
                s.gevrey_sigma
            ),
        );
    }
}

/// `courant` or `dt_secs` (not both), within the chain's stability; whether the time
/// step is sound. `agents_ok`, `c_ok`: N and c are sound (needed for h and nu).
fn time_step(c: &mut Checker, s: &Scenario, agents_ok: bool, c_ok: bool) -> bool {
    let mut dt_ok = true;
    if s.courant.is_some() && s.dt_secs.is_some() {
        c.push("dt_secs", "`courant` and `dt_secs` are both set; give one of them (dt = courant * h / c)".to_string());
        dt_ok = false;
    }
    if let Some(nu) = s.courant {
        if !c.finite("courant", nu) || nu <= 0.0 || nu > 1.0 {
            if nu.is_finite() {
                c.push(
                    "courant",
                    format!("Courant number must be in (0, 1]: the explicit chain is unstable above 1 (got {nu})"),
                );
            }
            dt_ok = false;
        }
    }
    if let Some(dt) = s.dt_secs {
        if !c.positive("dt_secs", dt) {
            dt_ok = false;
        } else if agents_ok && c_ok {
            let h = s.h();
            let nu = dt * s.wave_speed / h;
            if nu > 1.0 {
                let mut dt_max = h / s.wave_speed;
                while dt_max * s.wave_speed / h > 1.0 {
                    dt_max = dt_max.next_down();
                }
                c.push(
                    "dt_secs",
                    format!(
                        "{dt} s gives Courant number dt*c/h = {nu} > 1 and the explicit chain is unstable; \
                         the largest allowed dt_secs is h/c = {dt_max} s (N = {}, c = {})",
                        s.agents, s.wave_speed
                    ),
                );
                dt_ok = false;
            }
        }
    }
    dt_ok
}

/// The duration (sound if unset when c and T are) and the record stride; whether the
/// duration is sound.
fn duration(c: &mut Checker, s: &Scenario, t_ok: bool, c_ok: bool) -> bool {
    let mut dur_ok = t_ok && c_ok;
    if let Some(d) = s.duration_secs {
        dur_ok = c.positive("duration_secs", d);
    }
    if s.record_stride == Some(0) {
        c.push("record_stride", "must be >= 1, got 0".to_string());
    }
    dur_ok
}

/// Bounds on the amount of work: steps, agent-steps, recorded samples. Only for a
/// sound N, c, dt and duration.
fn work(c: &mut Checker, s: &Scenario) {
    let steps = s.steps();
    let (dt, dur) = (s.dt_secs(), s.duration_secs());
    if steps > MAX_STEPS {
        c.push(
            "duration_secs",
            format!(
                "the run needs {steps} steps (duration {dur} s / dt {dt} s), more than the limit of {MAX_STEPS}; \
                 shorten duration_secs, lower agents (dt scales with h = 1/(N-1)) or raise courant"
            ),
        );
    } else {
        let work = s.agents as f64 * steps as f64;
        if work > MAX_AGENT_STEPS {
            c.push(
                "agents",
                format!(
                    "agents x steps = {} x {steps} = {work:e} exceeds the limit of {MAX_AGENT_STEPS:e} agent-steps \
                     (the step count grows with N, so the work grows like N^2); lower agents or duration_secs",
                    s.agents
                ),
            );
        }
        let stride = s.record_stride();
        if stride >= 1 {
            let frames = (steps / stride + 1) as f64;
            let samples = frames * s.agents as f64;
            if samples > MAX_RECORDED_SAMPLES {
                c.push(
                    "record_stride",
                    format!(
                        "would record {frames} frames x {} agents = {samples:e} samples, more than the limit of \
                         {MAX_RECORDED_SAMPLES:e}; raise record_stride or leave it unset (auto)",
                        s.agents
                    ),
                );
            }
        }
    }
}

/// `post_arrival` and `legs` (`crate::feedback`), with the timing when N, c, T and dt are
/// sound.
fn feedback(c: &mut Checker, s: &Scenario, timing_ok: bool) {
    let cx = crate::feedback::Context {
        post_arrival: &s.post_arrival,
        legs: &s.legs,
        t_arrive_secs: s.t_arrive_secs,
        rk4: s.integrator == crate::Integrator::Rk4,
        timing: timing_ok.then(|| crate::feedback::Timing {
            agents: s.agents,
            h: s.h(),
            dt_secs: s.dt_secs(),
            courant: s.courant(),
            t_min_secs: s.t_min_secs(),
            method: s.method.name(),
            wave_speed: s.wave_speed,
        }),
    };
    crate::feedback::validate(&cx, &mut c.problems);
}

/// The start formation: a finite point, a sound curve, a state of N robots.
fn initial(c: &mut Checker, s: &Scenario) {
    match &s.initial {
        InitialSpec::Origin => {}
        InitialSpec::Point { at } => {
            c.finite3("initial.at", at);
        }
        InitialSpec::Curve { curve } => c.curve("initial.curve", curve),
        InitialSpec::State { state, .. } => {
            if !state.positions.is_empty() && state.positions.len() != s.agents {
                c.push(
                    "initial.file",
                    format!(
                        "the state file holds {} robots but the scenario has agents = {}",
                        state.positions.len(),
                        s.agents
                    ),
                );
            }
        }
    }
}

/// The runtime's knobs, the loss policy with legs, the blast tolerance.
fn runtime(c: &mut Checker, s: &Scenario) {
    let r = &s.runtime;
    c.positive("runtime.step_deadline_secs", r.step_deadline_secs);
    c.positive("runtime.startup_deadline_secs", r.startup_deadline_secs);
    c.non_negative("runtime.real_time_factor", r.real_time_factor);
    c.non_negative("runtime.shutdown_grace_secs", r.shutdown_grace_secs);

    if s.on_neighbor_loss == crate::NeighborLoss::Bridge && !s.legs.is_empty() {
        c.push(
            "on_neighbor_loss",
            "`bridge` does not combine with [[legs]] (the bridged forcing is for one target): use `hold`".into(),
        );
    }
    let tol = s.blast_tolerance;
    if !(tol.is_finite() && tol > 0.0) {
        c.push("blast_tolerance", format!("must be finite and > 0, got {tol}"));
    }
}

/// `[ros2]`: a namespace ROS 2 accepts (absolute, `/`-separated names of letters, digits
/// and `_`, each starting with a letter or `_`, no `__`), a bounded rate.
fn ros2(c: &mut Checker, r: &crate::Ros2Spec) {
    if let Err(why) = ros2_namespace(&r.namespace) {
        c.push("ros2.namespace", format!("`{}` is not a ROS 2 namespace: {why}", r.namespace));
    }
    if c.positive("ros2.rate_hz", r.rate_hz) && r.rate_hz > crate::MAX_ROS2_RATE_HZ {
        c.push("ros2.rate_hz", format!("must be at most {}, got {}", crate::MAX_ROS2_RATE_HZ, r.rate_hz));
    }
}

/// Why `ns` is not an absolute ROS 2 namespace (`/` alone is the root).
pub fn ros2_namespace(ns: &str) -> Result<(), String> {
    if !ns.starts_with('/') {
        return Err("it must start with `/`".into());
    }
    if ns == "/" {
        return Ok(());
    }
    if ns.ends_with('/') {
        return Err("it must not end with `/`".into());
    }
    if ns.len() > 200 {
        return Err("longer than 200 characters".into());
    }
    for seg in ns[1..].split('/') {
        let mut chars = seg.chars();
        match chars.next() {
            None => return Err("an empty name between two `/`".into()),
            Some(ch) if !(ch.is_ascii_alphabetic() || ch == '_') => {
                return Err(format!("the name `{seg}` must start with a letter or `_`"))
            }
            _ => {}
        }
        if !seg.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_') {
            return Err(format!("the name `{seg}` holds a character other than letters, digits and `_`"));
        }
        if seg.contains("__") {
            return Err(format!("the name `{seg}` holds `__`"));
        }
    }
    Ok(())
}

/// The faults are checked whatever else is wrong; what they need of N and of the timing
/// only when that is sound itself (`agents_ok`, `timing_ok`).
fn faults(c: &mut Checker, s: &Scenario, faults: &[(usize, &crate::Fault)], agents_ok: bool, timing_ok: bool) {
    let cx = crate::faults::Context {
        agents: agents_ok.then_some(s.agents),
        timing: timing_ok.then(|| (s.dt_secs(), s.steps(), s.duration_secs())),
    };
    crate::faults::validate(faults, &cx, &mut c.problems);
}
