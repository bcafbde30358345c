//! The scenario's scalar fields as one table: each field's dotted key, the value it
//! takes, and a one-line description with its unit and range. The command line builds
//! its flags and their `--help` from this table (a flag `--KEY` for every top-level
//! field, the nested ones listed as dotted flags), and the default it shows is read
//! from [`Scenario::default`] itself, so neither can drift from the schema. A test checks
//! that every scalar field of the schema has exactly one entry, and that the choices
//! listed for an enum field are exactly the ones it accepts.
//!
//! The tables (`target`, `initial`, `legs`, `fault`) are not in it: their keys depend
//! on their `kind` (see `config/examples/full.toml` and `--fault`).

use crate::Scenario;

/// One scalar field of the scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// Dotted key in snake_case: `agents`, `runtime.step_deadline_secs`.
    pub key: &'static str,
    /// What the value is: a placeholder (`N`, `SECS`) or the choices (`abort|hold|bridge`).
    pub value: &'static str,
    /// One line: what it is, its unit and its range.
    pub doc: &'static str,
    /// What leaving an optional field unset means (`T + 2/c`); `None` when the field
    /// has a value by default (then that value is shown).
    pub unset: Option<&'static str>,
}

/// Every scalar field, in the order of `config/examples/full.toml`.
pub const FIELDS: &[Field] = &[
    Field { key: "agents", value: "N", doc: "Number of robots N, counting both leaders (3 to 100000); h = 1/(N-1)", unset: None },
    Field { key: "dims", value: "1|2|3", doc: "Space dimensions; fewer than the curve's project it", unset: Some("the target's natural dimensions") },
    Field { key: "wave_speed", value: "C", doc: "Wave speed c of the chain's continuum limit, in chain lengths per s (> 0)", unset: None },
    Field { key: "t_arrive_secs", value: "SECS", doc: "Arrival time T, in s; above T_min = 2/c (one-sided) or 1/c (two-sided)", unset: None },
    Field { key: "method", value: "one-sided|two-sided", doc: "Which leaders steer: the right one (the paper's) or both", unset: None },
    Field { key: "smooth_step", value: "poly7|gevrey", doc: "Smooth step of the plan: C^3 polynomial or C^infinity Gevrey", unset: None },
    Field { key: "gevrey_sigma", value: "SIGMA", doc: "Gevrey order sigma (> 1), with smooth_step = gevrey", unset: None },
    Field { key: "courant", value: "NU", doc: "Courant number nu = dt c / h, in (0, 1]; give it or dt_secs", unset: Some("0.5, unless dt_secs is given") },
    Field { key: "dt_secs", value: "SECS", doc: "Time step, in s; give it or courant", unset: Some("courant h / c") },
    Field { key: "duration_secs", value: "SECS", doc: "Simulated time, in s", unset: Some("T + 2/c, T the last arrival") },
    Field { key: "integrator", value: "verlet|rk4", doc: "Chain integrator (rk4: simulate only)", unset: None },
    Field { key: "record_stride", value: "K", doc: "Record every K-th step and the last (>= 1)", unset: Some("about 400 frames") },
    Field { key: "seed", value: "SEED", doc: "Seed of all randomness (fault draws), split per robot and per fault", unset: None },
    Field { key: "closed_curve", value: "coincide|spaced", doc: "Closed targets: both leaders on p(0) = p(1), or sampled to end one spacing apart", unset: None },
    Field { key: "refine", value: "none|discrete", doc: "Leaders' plans: the paper's continuum plan, or corrected so the discrete chain arrives at rest on the target (Verlet only)", unset: Some("discrete with integrator = verlet, none with rk4") },
    Field { key: "on_neighbor_loss", value: "abort|hold|bridge", doc: "When a robot loses a neighbour: end the run, hold the lost robot fixed, or link the robots around it", unset: None },
    Field { key: "blast_tolerance", value: "LENGTH", doc: "A robot is in a fault's blast radius when its window error exceeds the fault-free run's by more than this, in length units (> 0)", unset: None },
    Field { key: "runtime.step_deadline_secs", value: "SECS", doc: "A chain making no progress this long, in s, is hung (> 0)", unset: None },
    Field { key: "runtime.startup_deadline_secs", value: "SECS", doc: "Time for all robot processes to start, in s (> 0)", unset: None },
    Field { key: "runtime.real_time_factor", value: "X", doc: "0: as fast as possible (lockstep); > 0: steps paced against the wall clock at this factor", unset: None },
    Field { key: "runtime.shutdown_grace_secs", value: "SECS", doc: "Time between TERM and KILL at shutdown, in s (>= 0)", unset: None },
    Field { key: "runtime.pin", value: "BOOL", doc: "Pin the robots to the CPUs in contiguous slices of the chain (neighbours share a core)", unset: None },
    Field { key: "runtime.template", value: "BOOL", doc: "Fork the robots from one template process instead of an exec each (faster start-up)", unset: None },
    Field { key: "post_arrival.damping", value: "BETA", doc: "Relative-velocity damping beta of the followers after the last arrival (>= 0; 0 = off)", unset: None },
    Field { key: "post_arrival.damping_substeps", value: "S", doc: "Damping relaxation sub-steps a step (1 to 1000; each after the first costs an exchange)", unset: Some("ceil(64 beta dt / h^2)") },
    Field { key: "ros2.enabled", value: "BOOL", doc: "Publish the chain as the ROS 2 node `wavechain` and write trajectory.ros2.mcap (run, simulate; --ros2 sets it)", unset: None },
    Field { key: "ros2.namespace", value: "NS", doc: "ROS 2 namespace of the topics (/NAME[/NAME...]): NS/chain, NS/markers, NS/error", unset: None },
    Field { key: "ros2.qos", value: "reliable|best_effort", doc: "Reliability of the published ROS 2 topics", unset: None },
    Field { key: "ros2.rate_hz", value: "HZ", doc: "At most this many ROS 2 frames a second of wall clock (> 0, at most 1000)", unset: None },
    Field { key: "post_arrival.absorbing_leader", value: "BOOL", doc: "The right leader becomes impedance-matched after the last arrival (absorbs outgoing waves)", unset: None },
];

impl Field {
    /// The command-line flag: `--agents`, `--runtime.step-deadline-secs`.
    pub fn flag(&self) -> String {
        format!("--{}", self.key.replace('_', "-"))
    }

    /// Whether it is a field of the scenario's top level (a flag of its own name).
    pub fn is_top_level(&self) -> bool {
        !self.key.contains('.')
    }

    /// The default as written in TOML (strings bare), read from [`Scenario::default`];
    /// for an optional field, what leaving it unset means.
    pub fn default_text(&self) -> String {
        match default_value(self.key) {
            Some(toml::Value::String(s)) => s,
            Some(v) => v.to_string(),
            None => self.unset.unwrap_or("unset").to_string(),
        }
    }

    /// The one-line help: the description and the default.
    pub fn help(&self) -> String {
        format!("{} [default: {}]", self.doc, self.default_text())
    }

    /// The entry of a dotted key.
    pub fn get(key: &str) -> Option<&'static Field> {
        FIELDS.iter().find(|f| f.key == key)
    }
}

/// The value of a dotted key in the serialized default scenario.
fn default_value(key: &str) -> Option<toml::Value> {
    let text = toml::to_string(&Scenario::default()).ok()?;
    let mut table: toml::Table = toml::from_str(&text).ok()?;
    let mut segments = key.split('.').peekable();
    while let Some(seg) = segments.next() {
        let v = table.remove(seg)?;
        if segments.peek().is_none() {
            return Some(v);
        }
        table = match v {
            toml::Value::Table(t) => t,
            _ => return None,
        };
    }
    None
}
