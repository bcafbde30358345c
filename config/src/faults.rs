//! Fault injection declared in a scenario: `[[fault]]` tables (or `--fault` flags), and
//! what a robot does when it loses a neighbour (`on_neighbor_loss`).
//!
//! ```toml
//! on_neighbor_loss = "hold"      # abort (default) | hold | bridge
//! [[fault]]
//! kind = "crash"                 # the robot SIGKILLs itself right after publishing this step
//! agent = 37
//! at_secs = 1.0                  # or at_step = 400
//! [[fault]]
//! kind = "drop"                  # each message on the robot's links lost with probability p
//! agent = [10, 20]               # an inclusive range; or "leaders", "left-leader", "right-leader"
//! p = 0.1
//! ```
//!
//! Step-exact kinds (`crash`, `drop`, `delay`, `sensor-noise`, `actuator-noise`,
//! `corrupt`) act inside the robot at a step, with randomness from the scenario seed split
//! per robot and per fault, so the same scenario and seed give the same trajectory bit for
//! bit. Wall-clock kinds (`kill`, `freeze`) are sent by the orchestrator at a time after
//! step 0 is released: chaos mode, not step-exact.

use serde::{Deserialize, Serialize};

use crate::{Problem, Scenario};

/// What a robot does when a neighbour is lost (crashed, killed, or frozen past the deadline).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NeighborLoss {
    /// End the run with a report naming the robot, its pid and step.
    #[default]
    Abort,
    /// The lost robot becomes a fixed point at its last valid position.
    Hold,
    /// The two robots around the gap link to each other (spacing and gain adjusted).
    Bridge,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    Crash,
    Kill,
    Freeze,
    Drop,
    Delay,
    SensorNoise,
    ActuatorNoise,
    Corrupt,
}

pub const FAULT_KINDS: &[&str] =
    &["crash", "kill", "freeze", "drop", "delay", "sensor-noise", "actuator-noise", "corrupt"];

impl FaultKind {
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Crash => "crash",
            FaultKind::Kill => "kill",
            FaultKind::Freeze => "freeze",
            FaultKind::Drop => "drop",
            FaultKind::Delay => "delay",
            FaultKind::SensorNoise => "sensor-noise",
            FaultKind::ActuatorNoise => "actuator-noise",
            FaultKind::Corrupt => "corrupt",
        }
    }
    /// Sent by the orchestrator at a wall-clock time (not step-exact).
    pub fn is_wall_clock(self) -> bool {
        matches!(self, FaultKind::Kill | FaultKind::Freeze)
    }
    /// Happens once at a step (vs. lasting over a window of steps).
    pub fn is_instant(self) -> bool {
        matches!(self, FaultKind::Crash | FaultKind::Kill | FaultKind::Freeze | FaultKind::Corrupt)
    }
}

/// Which robots a fault hits.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AgentSel {
    One(usize),
    /// Inclusive range `[first, last]`.
    Range([usize; 2]),
    /// `leaders`, `left-leader`, `right-leader`.
    Named(String),
}

impl AgentSel {
    /// The robot indices, or an error message.
    pub fn resolve(&self, n: usize) -> Result<Vec<usize>, String> {
        let check = |j: usize| {
            if j < n {
                Ok(j)
            } else {
                Err(format!("robot {j} is out of range: the chain has robots 0..={}", n.saturating_sub(1)))
            }
        };
        match self {
            AgentSel::One(j) => Ok(vec![check(*j)?]),
            AgentSel::Range([a, b]) => {
                if a > b {
                    return Err(format!("range [{a}, {b}] is empty (first > last)"));
                }
                check(*b)?;
                Ok((*a..=*b).collect())
            }
            AgentSel::Named(s) => match s.as_str() {
                "leaders" => Ok(vec![0, n.saturating_sub(1)]),
                "left-leader" => Ok(vec![0]),
                "right-leader" => Ok(vec![n.saturating_sub(1)]),
                other => Err(format!(
                    "`{other}` is not a robot: give an index, a range [first, last], or leaders / left-leader / right-leader"
                )),
            },
        }
    }
}

/// What a corrupt robot publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CorruptValue {
    #[default]
    Nan,
    Inf,
    /// Finite but absurd (1e300): the receive boundary's plausibility bound rejects it.
    Absurd,
}

/// One `[[fault]]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    pub kind: FaultKind,
    pub agent: AgentSel,
    /// When it starts, as a step or a time (one of them; default: step 0). Wall-clock
    /// kinds take `at_secs` only: seconds of wall time after step 0 is released.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_step: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_secs: Option<f64>,
    /// When a lasting fault (drop, delay, noise) ends (default: the end of the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until_step: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until_secs: Option<f64>,
    /// freeze: how long the robot stays stopped (wall clock).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_secs: Option<f64>,
    /// drop: loss probability per message, in [0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p: Option<f64>,
    /// delay: how many steps late the neighbours see the robot's state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<u64>,
    /// sensor-noise / actuator-noise: standard deviation of the Gaussian noise (>= 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// sensor-noise / actuator-noise: a constant bias added to each component.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias: Option<[f64; 3]>,
    /// corrupt: what is published.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<CorruptValue>,
}

/// Longest `delay` accepted, in steps.
pub const MAX_DELAY_STEPS: u64 = 10_000;
/// Most faults one scenario may declare.
pub const MAX_FAULTS: usize = 10_000;

impl FaultSpec {
    /// First step the fault acts on (step-exact kinds).
    pub fn start_step(&self, dt_secs: f64) -> u64 {
        match (self.at_step, self.at_secs) {
            (Some(k), _) => k,
            (None, Some(t)) => (t / dt_secs - 1e-9).ceil().max(0.0) as u64,
            (None, None) => 0,
        }
    }
    /// Last step (inclusive) a lasting fault acts on.
    pub fn end_step(&self, dt_secs: f64, steps: u64) -> u64 {
        match (self.until_step, self.until_secs) {
            (Some(k), _) => k.min(steps),
            (None, Some(t)) => ((t / dt_secs + 1e-9).floor().max(0.0) as u64).min(steps),
            (None, None) => steps,
        }
    }
}

/// Problems of the faults and the loss policy; keys `fault[i].field`.
pub(crate) fn validate(s: &Scenario, out: &mut Vec<Problem>) {
    let push = |out: &mut Vec<Problem>, key: String, msg: String| out.push(Problem::new(key, msg));
    if s.fault.len() > MAX_FAULTS {
        push(out, "fault".into(), format!("{} faults; at most {MAX_FAULTS} are accepted", s.fault.len()));
        return;
    }
    let steps = s.steps();
    let duration = s.duration_secs();
    for (i, f) in s.fault.iter().enumerate() {
        let key = |field: &str| format!("fault[{i}].{field}");
        let kind = f.kind.name();
        if let Err(m) = f.agent.resolve(s.agents) {
            push(out, key("agent"), m);
        }
        if f.at_step.is_some() && f.at_secs.is_some() {
            push(out, key("at_step"), "give at_step or at_secs, not both".into());
        }
        if f.kind.is_wall_clock() && f.at_step.is_some() {
            push(
                out,
                key("at_step"),
                format!("{kind} is sent at a wall-clock time: give at_secs (seconds after release)"),
            );
        }
        if let Some(t) = f.at_secs {
            if !t.is_finite() || t < 0.0 {
                push(out, key("at_secs"), format!("must be a finite time >= 0, got {t}"));
            } else if !f.kind.is_wall_clock() && t > duration {
                push(out, key("at_secs"), format!("{t} s is past the run's duration of {duration} s"));
            }
        }
        if let Some(k) = f.at_step {
            if k > steps {
                push(out, key("at_step"), format!("step {k} is past the run's last step {steps}"));
            }
        }
        if f.kind.is_instant() && f.kind != FaultKind::Freeze && f.at_step.is_none() && f.at_secs.is_none() {
            push(out, key("at_step"), format!("{kind} needs a time: at_step or at_secs"));
        }
        if f.kind == FaultKind::Freeze && f.at_secs.is_none() {
            push(out, key("at_secs"), "freeze needs at_secs (wall-clock seconds after release)".into());
        }
        if let Some(t) = f.until_secs {
            if !t.is_finite() || t < 0.0 {
                push(out, key("until_secs"), format!("must be a finite time >= 0, got {t}"));
            }
        }
        let allowed: &[&str] = match f.kind {
            FaultKind::Crash | FaultKind::Kill => &[],
            FaultKind::Freeze => &["duration_secs"],
            FaultKind::Drop => &["p", "until"],
            FaultKind::Delay => &["steps", "until"],
            FaultKind::SensorNoise | FaultKind::ActuatorNoise => &["sigma", "bias", "until"],
            FaultKind::Corrupt => &["value"],
        };
        let present = [
            ("duration_secs", f.duration_secs.is_some()),
            ("p", f.p.is_some()),
            ("steps", f.steps.is_some()),
            ("sigma", f.sigma.is_some()),
            ("bias", f.bias.is_some()),
            ("value", f.value.is_some()),
            ("until_step", f.until_step.is_some()),
            ("until_secs", f.until_secs.is_some()),
        ];
        for (name, is) in present {
            let ok = allowed.contains(&name) || (name.starts_with("until") && allowed.contains(&"until"));
            if is && !ok {
                push(out, key(name), format!("`{name}` does not apply to a {kind} fault"));
            }
        }
        match f.kind {
            FaultKind::Freeze => match f.duration_secs {
                Some(d) if d.is_finite() && d > 0.0 => {}
                Some(d) => push(out, key("duration_secs"), format!("must be > 0, got {d}")),
                None => push(out, key("duration_secs"), "freeze needs duration_secs".into()),
            },
            FaultKind::Drop => match f.p {
                Some(p) if (0.0..=1.0).contains(&p) => {}
                Some(p) => push(out, key("p"), format!("a probability must be in [0, 1], got {p}")),
                None => push(out, key("p"), "drop needs p, the loss probability".into()),
            },
            FaultKind::Delay => match f.steps {
                Some(d) if (1..=MAX_DELAY_STEPS).contains(&d) => {}
                Some(d) => push(out, key("steps"), format!("must be 1..={MAX_DELAY_STEPS}, got {d}")),
                None => push(out, key("steps"), "delay needs steps, how many steps late".into()),
            },
            FaultKind::SensorNoise | FaultKind::ActuatorNoise => {
                match f.sigma {
                    Some(sg) if sg.is_finite() && sg >= 0.0 => {}
                    Some(sg) => push(out, key("sigma"), format!("must be finite and >= 0, got {sg}")),
                    None if f.bias.is_none() => {
                        push(out, key("sigma"), format!("{kind} needs sigma and/or bias"));
                    }
                    None => {}
                }
                if let Some(b) = f.bias {
                    if !b.iter().all(|v| v.is_finite()) {
                        push(out, key("bias"), format!("must be finite, got {b:?}"));
                    }
                }
            }
            _ => {}
        }
    }
    if s.on_neighbor_loss == NeighborLoss::Bridge && !s.legs.is_empty() {
        push(
            out,
            "on_neighbor_loss".into(),
            "`bridge` does not combine with [[legs]] (the bridged forcing is for one target): use `hold`".into(),
        );
    }
    let tol = s.blast_tolerance;
    if !(tol.is_finite() && tol > 0.0) {
        push(out, "blast_tolerance".into(), format!("must be finite and > 0, got {tol}"));
    }
}

/// The checks that need no resolved timing (used when the rest of the scenario is bad).
pub(crate) fn validate_shape(s: &Scenario, out: &mut Vec<Problem>) {
    for (i, f) in s.fault.iter().enumerate() {
        if let Err(m) = f.agent.resolve(s.agents.max(1)) {
            out.push(Problem::new(format!("fault[{i}].agent"), m));
        }
    }
}

/// Turn a command-line fault `kind:key=value,key=value` into a TOML inline table.
/// Values are TOML values (numbers, arrays like `[1,2,3]`, quoted strings) or bare words.
pub fn fault_flag_to_toml(spec: &str) -> Result<String, String> {
    let (kind, rest) = spec.split_once(':').unwrap_or((spec, ""));
    let kind = kind.trim();
    if kind.is_empty() {
        return Err("expected kind:key=value,... (e.g. crash:agent=37,at_secs=1)".into());
    }
    let mut items = vec![format!("kind = {}", quote(kind))];
    // Split on commas outside brackets, so bias=[0,0.1,0] stays whole.
    let mut depth = 0i32;
    let mut cur = String::new();
    let mut parts = Vec::new();
    for ch in rest.chars() {
        match ch {
            '[' => depth += 1,
            ']' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    parts.push(cur);
    for part in parts.iter().map(|p| p.trim()).filter(|p| !p.is_empty()) {
        let (k, v) = part.split_once('=').ok_or_else(|| format!("`{part}` is not key=value"))?;
        let k = k.trim().replace('-', "_");
        let v = v.trim();
        // `value=nan` names a corrupt value, not the float NaN; a named robot is a string.
        let word = matches!(k.as_str(), "value" | "kind") || (k == "agent" && v.starts_with(char::is_alphabetic));
        let is_toml = !word && toml::from_str::<toml::Table>(&format!("v = {v}")).is_ok();
        items.push(format!("{k} = {}", if is_toml { v.to_string() } else { quote(v) }));
    }
    Ok(format!("{{ {} }}", items.join(", ")))
}

fn quote(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}
