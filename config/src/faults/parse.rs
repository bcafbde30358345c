//! Parsing: a `[[fault]]` table into a [`Fault`], every problem at its own key, and the
//! serde mapping of a fault as it is written (so a serialized fault parses back to itself).

use serde::de::Error as _;
use serde::ser::SerializeMap as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use toml::{Table, Value};

use super::{AgentSel, At, CorruptValue, Fault, FaultKind, Noise, Window, FAULT_KINDS, MAX_DELAY_STEPS, MAX_FAULTS};

/// A problem found while parsing: `(key, message)`.
pub(crate) type Complaint = (String, String);

/// The keys each kind takes besides `kind` and `agent`.
fn kind_keys(kind: &str) -> Option<&'static [&'static str]> {
    const LASTING: [&str; 4] = ["at_step", "at_secs", "until_step", "until_secs"];
    Some(match kind {
        "crash" => &["at_step", "at_secs"],
        "kill" => &["at_secs"],
        "freeze" => &["at_secs", "duration_secs"],
        "drop" => &["p", LASTING[0], LASTING[1], LASTING[2], LASTING[3]],
        "delay" => &["steps", LASTING[0], LASTING[1], LASTING[2], LASTING[3]],
        "sensor-noise" | "actuator-noise" => &["sigma", "bias", LASTING[0], LASTING[1], LASTING[2], LASTING[3]],
        "corrupt" => &["at_step", "at_secs", "value"],
        _ => return None,
    })
}

/// Typed reads of a table's keys; a wrong value is recorded as a problem at its key.
struct Fields<'a> {
    table: &'a Table,
    problems: Vec<Complaint>,
}

impl Fields<'_> {
    fn bad(&mut self, key: &str, message: String) {
        self.problems.push((key.to_string(), message));
    }

    fn f64(&mut self, key: &str) -> Option<f64> {
        match self.table.get(key)? {
            Value::Float(x) => Some(*x),
            Value::Integer(i) => Some(*i as f64),
            other => {
                self.bad(key, format!("must be a number, got a {}", other.type_str()));
                None
            }
        }
    }

    fn u64(&mut self, key: &str) -> Option<u64> {
        match self.table.get(key)? {
            Value::Integer(i) if *i >= 0 => Some(*i as u64),
            other => {
                self.bad(key, format!("must be an integer >= 0, got {other}"));
                None
            }
        }
    }

    /// A finite time >= 0.
    fn secs(&mut self, key: &str) -> Option<f64> {
        let t = self.f64(key)?;
        if t.is_finite() && t >= 0.0 {
            Some(t)
        } else {
            self.bad(key, format!("must be a finite time >= 0, got {t}"));
            None
        }
    }

    /// `{prefix}_step` or `{prefix}_secs`, not both.
    fn at(&mut self, prefix: &str) -> Option<At> {
        let (sk, tk) = (format!("{prefix}_step"), format!("{prefix}_secs"));
        let step = self.u64(&sk).map(At::Step);
        let secs = self.secs(&tk).map(At::Secs);
        if step.is_some() && secs.is_some() {
            self.bad(&sk, format!("give {sk} or {tk}, not both"));
            return None;
        }
        step.or(secs)
    }

    fn window(&mut self) -> Window {
        Window { from: self.at("at"), until: self.at("until") }
    }

    /// A required instant: `at_step` or `at_secs`.
    fn instant(&mut self, kind: &str) -> Option<At> {
        let present = self.table.contains_key("at_step") || self.table.contains_key("at_secs");
        let at = self.at("at");
        if !present {
            self.bad("at_step", format!("{kind} needs a time: at_step or at_secs"));
        }
        at
    }

    /// A required wall-clock `at_secs` (seconds after release).
    fn wall_clock(&mut self, kind: &str) -> Option<f64> {
        // A given at_step is refused on its own key (see `parse`).
        if !self.table.contains_key("at_secs") && !self.table.contains_key("at_step") {
            self.bad("at_secs", format!("{kind} needs at_secs (wall-clock seconds after release)"));
        }
        self.secs("at_secs")
    }

    fn required<T>(&mut self, key: &str, value: Option<T>, what: &str) -> Option<T> {
        if value.is_none() && !self.table.contains_key(key) {
            self.bad(key, what.to_string());
        }
        value
    }

    /// `sigma` and/or `bias`; the result only counts when no problem was recorded.
    fn noise(&mut self, kind: &str) -> Option<Noise> {
        let sigma = self.f64("sigma");
        if let Some(s) = sigma.filter(|s| !(s.is_finite() && *s >= 0.0)) {
            self.bad("sigma", format!("must be finite and >= 0, got {s}"));
        }
        let bias = self.bias();
        if !self.table.contains_key("sigma") && !self.table.contains_key("bias") {
            self.bad("sigma", format!("{kind} needs sigma and/or bias"));
        }
        Some(Noise { sigma: sigma.unwrap_or(0.0), bias: bias.unwrap_or([0.0; 3]) })
    }

    /// 1 to 3 finite numbers (missing components are 0).
    fn bias(&mut self) -> Option<[f64; 3]> {
        let v = self.table.get("bias")?;
        let items = match v {
            Value::Array(items) if (1..=3).contains(&items.len()) => items,
            other => {
                self.bad("bias", format!("must be an array of 1 to 3 numbers, got {other}"));
                return None;
            }
        };
        let mut out = [0.0; 3];
        for (o, item) in out.iter_mut().zip(items) {
            *o = match item {
                Value::Float(x) if x.is_finite() => *x,
                Value::Integer(i) => *i as f64,
                other => {
                    self.bad("bias", format!("must be finite numbers, got {other}"));
                    return None;
                }
            };
        }
        Some(out)
    }

    fn agent(&mut self) -> Option<AgentSel> {
        const HOW: &str = "give an index, a range [first, last], or leaders / left-leader / right-leader";
        let index = |v: &Value| match v {
            Value::Integer(i) if *i >= 0 => Some(*i as usize),
            _ => None,
        };
        let Some(v) = self.table.get("agent") else {
            self.bad("agent", format!("a fault needs `agent`: {HOW}"));
            return None;
        };
        let sel = match v {
            Value::Integer(_) => index(v).map(AgentSel::One),
            Value::Array(items) if items.len() == 2 => match (index(&items[0]), index(&items[1])) {
                (Some(first), Some(last)) if first <= last => Some(AgentSel::Range { first, last }),
                (Some(first), Some(last)) => {
                    self.bad("agent", format!("range [{first}, {last}] is empty (first > last)"));
                    return None;
                }
                _ => None,
            },
            Value::String(s) => match s.as_str() {
                "leaders" => Some(AgentSel::Leaders),
                "left-leader" => Some(AgentSel::LeftLeader),
                "right-leader" => Some(AgentSel::RightLeader),
                _ => None,
            },
            _ => None,
        };
        if sel.is_none() {
            self.bad("agent", format!("`{v}` is not a robot: {HOW}"));
        }
        sel
    }

    fn corrupt_value(&mut self) -> Option<CorruptValue> {
        match self.table.get("value") {
            None => Some(CorruptValue::default()),
            Some(Value::String(s)) if s == "nan" => Some(CorruptValue::Nan),
            Some(Value::String(s)) if s == "inf" => Some(CorruptValue::Inf),
            Some(Value::String(s)) if s == "absurd" => Some(CorruptValue::Absurd),
            Some(other) => {
                self.bad("value", format!("must be \"nan\", \"inf\" or \"absurd\", got {other}"));
                None
            }
        }
    }
}

/// Parse one fault table. Problems are `(key within the table, message)`, all at once.
pub(crate) fn parse(table: &Table) -> Result<Fault, Vec<Complaint>> {
    let mut f = Fields { table, problems: Vec::new() };
    let agent = f.agent();
    let kind = match table.get("kind") {
        Some(Value::String(k)) if kind_keys(k).is_some() => Some(k.as_str()),
        Some(Value::String(k)) => {
            f.bad("kind", format!("unknown fault kind `{k}`, expected one of {}", FAULT_KINDS.join(", ")));
            None
        }
        Some(other) => {
            f.bad("kind", format!("must be a string, one of {}; got {other}", FAULT_KINDS.join(", ")));
            None
        }
        None => {
            f.bad("kind", format!("a fault needs `kind`, one of {}", FAULT_KINDS.join(", ")));
            None
        }
    };
    let Some(kind) = kind else {
        return Err(f.problems);
    };
    let keys = kind_keys(kind).unwrap_or_default();
    for key in table.keys().filter(|k| !matches!(k.as_str(), "kind" | "agent")) {
        if keys.contains(&key.as_str()) {
            continue;
        }
        let message = if key == "at_step" && keys.contains(&"at_secs") {
            format!("{kind} is sent at a wall-clock time: give at_secs (seconds after release)")
        } else {
            format!("`{key}` does not apply to a {kind} fault (its keys: agent, {})", keys.join(", "))
        };
        f.bad(key, message);
    }
    let parsed = match kind {
        "crash" => f.instant(kind).map(|at| FaultKind::Crash { at }),
        "kill" => f.wall_clock(kind).map(|at_secs| FaultKind::Kill { at_secs }),
        "freeze" => {
            let at_secs = f.wall_clock(kind);
            let d = f.f64("duration_secs");
            let d = match d {
                Some(d) if !(d.is_finite() && d > 0.0) => {
                    f.bad("duration_secs", format!("must be > 0, got {d}"));
                    None
                }
                d => f.required("duration_secs", d, "freeze needs duration_secs"),
            };
            at_secs.zip(d).map(|(at_secs, duration_secs)| FaultKind::Freeze { at_secs, duration_secs })
        }
        "drop" => {
            let p = match f.f64("p") {
                Some(p) if !(0.0..=1.0).contains(&p) => {
                    f.bad("p", format!("a probability must be in [0, 1], got {p}"));
                    None
                }
                p => f.required("p", p, "drop needs p, the loss probability"),
            };
            let window = f.window();
            p.map(|p| FaultKind::Drop { p, window })
        }
        "delay" => {
            let steps = match f.u64("steps") {
                Some(d) if !(1..=MAX_DELAY_STEPS).contains(&d) => {
                    f.bad("steps", format!("must be 1..={MAX_DELAY_STEPS}, got {d}"));
                    None
                }
                d => f.required("steps", d, "delay needs steps, how many steps late"),
            };
            let window = f.window();
            steps.map(|steps| FaultKind::Delay { steps, window })
        }
        "sensor-noise" | "actuator-noise" => {
            let noise = f.noise(kind);
            let window = f.window();
            noise.map(|noise| {
                if kind == "sensor-noise" {
                    FaultKind::SensorNoise { noise, window }
                } else {
                    FaultKind::ActuatorNoise { noise, window }
                }
            })
        }
        _ => {
            let at = f.instant(kind);
            let value = f.corrupt_value();
            at.zip(value).map(|(at, value)| FaultKind::Corrupt { at, value })
        }
    };
    match (agent, parsed) {
        (Some(agent), Some(kind)) if f.problems.is_empty() => Ok(Fault { agent, kind }),
        _ => Err(f.problems),
    }
}

impl<'de> Deserialize<'de> for Fault {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let table = Table::deserialize(d)?;
        parse(&table).map_err(|problems| {
            let text: Vec<String> = problems.iter().map(|(k, m)| format!("key `{k}`: {m}")).collect();
            D::Error::custom(text.join("; "))
        })
    }
}

// Serialized as it is written: `kind`, `agent` and the kind's keys (scenario.json,
// faults.json), so a serialized fault parses back to itself.
impl Serialize for Fault {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("kind", self.kind.name())?;
        m.serialize_entry("agent", &self.agent)?;
        let at = |m: &mut S::SerializeMap, prefix: &str, a: Option<At>| match a {
            Some(At::Step(k)) => m.serialize_entry(&format!("{prefix}_step"), &k),
            Some(At::Secs(t)) => m.serialize_entry(&format!("{prefix}_secs"), &t),
            None => Ok(()),
        };
        match &self.kind {
            FaultKind::Crash { at: a } => at(&mut m, "at", Some(*a))?,
            FaultKind::Kill { at_secs } => m.serialize_entry("at_secs", at_secs)?,
            FaultKind::Freeze { at_secs, duration_secs } => {
                m.serialize_entry("at_secs", at_secs)?;
                m.serialize_entry("duration_secs", duration_secs)?;
            }
            FaultKind::Drop { p, .. } => m.serialize_entry("p", p)?,
            FaultKind::Delay { steps, .. } => m.serialize_entry("steps", steps)?,
            FaultKind::SensorNoise { noise, .. } | FaultKind::ActuatorNoise { noise, .. } => {
                m.serialize_entry("sigma", &noise.sigma)?;
                m.serialize_entry("bias", &noise.bias)?;
            }
            FaultKind::Corrupt { at: a, value } => {
                at(&mut m, "at", Some(*a))?;
                m.serialize_entry("value", value.name())?;
            }
        }
        if let Some(w) = self.kind.window() {
            at(&mut m, "at", w.from)?;
            at(&mut m, "until", w.until)?;
        }
        m.end()
    }
}

impl Serialize for AgentSel {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AgentSel::One(j) => s.serialize_u64(*j as u64),
            AgentSel::Range { first, last } => [*first as u64, *last as u64].serialize(s),
            AgentSel::Leaders => s.serialize_str("leaders"),
            AgentSel::LeftLeader => s.serialize_str("left-leader"),
            AgentSel::RightLeader => s.serialize_str("right-leader"),
        }
    }
}

/// Parse a scenario's `fault` array (as merged from the layers). Returns the faults that
/// parsed, each with its index, and the problems as `(dotted key, message)`.
pub(crate) fn parse_all(value: &Value) -> (Vec<(usize, Fault)>, Vec<Complaint>) {
    let Value::Array(items) = value else {
        return (Vec::new(), vec![("fault".into(), "must be an array of [[fault]] tables".into())]);
    };
    if items.len() > MAX_FAULTS {
        return (
            Vec::new(),
            vec![("fault".into(), format!("{} faults; at most {MAX_FAULTS} are accepted", items.len()))],
        );
    }
    let mut faults = Vec::new();
    let mut problems = Vec::new();
    for (i, item) in items.iter().enumerate() {
        let Value::Table(t) = item else {
            problems.push((format!("fault[{i}]"), format!("must be a table, got {item}")));
            continue;
        };
        match parse(t) {
            Ok(f) => faults.push((i, f)),
            Err(e) => problems.extend(e.into_iter().map(|(k, m)| (format!("fault[{i}].{k}"), m))),
        }
    }
    (faults, problems)
}
