//! The formations a scenario names: the target curve (`[target]`, `[[legs]].target`,
//! `[initial] kind = "curve"`) and the start formation (`[initial]`), with their serde
//! mapping. Below the scenario type: the leg and initial schemas use these without it.

use std::path::PathBuf;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize};

/// Plane of a circle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Plane {
    /// The x-y plane.
    #[default]
    Xy,
    /// The x-z plane.
    Xz,
    /// The y-z plane.
    Yz,
}

/// A curve `p : [0,1] -> R^n`. In TOML, tagged by `kind` (default `circle`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum TargetSpec {
    /// Straight segment from `from` to `to`.
    Line {
        /// p(0).
        from: [f64; 3],
        /// p(1).
        to: [f64; 3],
    },
    /// Circle, p(s) = center + radius (cos(a + 2 pi s), sin(a + 2 pi s)) in `plane`.
    Circle {
        /// Centre.
        center: [f64; 3],
        /// Radius (> 0).
        radius: f64,
        /// Plane of the circle.
        plane: Plane,
        /// Angle a of p(0).
        start_angle_rad: f64,
    },
    /// Lissajous knot p_i(s) = center_i + amplitude_i cos(2 pi frequencies_i s + phases_i).
    Knot {
        /// Frequencies (integers make a closed curve).
        frequencies: [f64; 3],
        /// Phases in radians.
        phases: [f64; 3],
        /// Amplitudes.
        amplitude: [f64; 3],
        /// Centre.
        center: [f64; 3],
    },
    /// `p_i(x) = from_i + (to_i - from_i) x + sum_n coefficients[i][n-1] sin(n pi x)`.
    SineSeries {
        /// One row per dimension (1 to 3 rows, each at most 1000 terms).
        coefficients: Vec<Vec<f64>>,
        /// p(0).
        from: [f64; 3],
        /// p(1).
        to: [f64; 3],
    },
    /// Sampled curve from a CSV file of 1-3 numeric columns.
    Points {
        /// The CSV file (relative paths: against the scenario file's directory).
        file: PathBuf,
        /// Whether the first and last point are meant to coincide.
        closed: bool,
        /// The points, filled in by `load()` / `from_toml_str()` (missing columns = 0).
        #[serde(skip)]
        points: Vec<[f64; 3]>,
    },
}

/// Names of the target kinds, as written in TOML.
pub const TARGET_KINDS: &[&str] = &["line", "circle", "knot", "sine-series", "points"];

impl Default for TargetSpec {
    fn default() -> Self {
        TargetSpec::Circle { center: [0.0; 3], radius: 1.0, plane: Plane::Xy, start_angle_rad: 0.0 }
    }
}

impl TargetSpec {
    /// The TOML name of the kind, e.g. `sine-series`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            TargetSpec::Line { .. } => "line",
            TargetSpec::Circle { .. } => "circle",
            TargetSpec::Knot { .. } => "knot",
            TargetSpec::SineSeries { .. } => "sine-series",
            TargetSpec::Points { .. } => "points",
        }
    }

    /// The curve's natural number of dimensions (1..=3).
    ///
    /// For `points` this is the highest column holding a nonzero value (at least 1);
    /// before the file is loaded it is 1.
    pub fn natural_dims(&self) -> usize {
        match self {
            TargetSpec::Line { from, to } => {
                if from[2] != 0.0 || to[2] != 0.0 {
                    3
                } else {
                    2
                }
            }
            TargetSpec::Circle { center, plane, .. } => {
                if *plane != Plane::Xy || center[2] != 0.0 {
                    3
                } else {
                    2
                }
            }
            TargetSpec::Knot { .. } => 3,
            TargetSpec::SineSeries { coefficients, .. } => coefficients.len().clamp(1, 3),
            TargetSpec::Points { points, .. } => {
                let mut dims = 1;
                for p in points {
                    for (i, v) in p.iter().enumerate() {
                        if *v != 0.0 {
                            dims = dims.max(i + 1);
                        }
                    }
                }
                dims
            }
        }
    }

    /// Whether p(0) = p(1) by construction: circle, knot with integer frequencies,
    /// points with `closed = true`.
    pub fn is_closed(&self) -> bool {
        match self {
            TargetSpec::Circle { .. } => true,
            TargetSpec::Knot { frequencies, .. } => frequencies.iter().all(|f| f.is_finite() && f.fract() == 0.0),
            TargetSpec::Points { closed, .. } => *closed,
            TargetSpec::Line { .. } | TargetSpec::SineSeries { .. } => false,
        }
    }
}

/// Where the robots start; all at rest. In TOML, tagged by `kind` (default `origin`).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum InitialSpec {
    /// Everyone at the origin (the paper's start).
    #[default]
    Origin,
    /// Everyone at one point.
    Point {
        /// The point.
        at: [f64; 3],
    },
    /// Spread along a curve, agent j at curve(x_j).
    Curve {
        /// The curve.
        curve: TargetSpec,
    },
    /// Where a previous run ended: its `final_state.bin` (positions and velocities of
    /// every robot; the chain must have the same number of robots). Not at rest in
    /// general: the plan takes the velocities into account.
    State {
        file: std::path::PathBuf,
        /// Read from `file` when the scenario is loaded.
        #[serde(skip)]
        state: crate::ChainState,
    },
}

/// Names of the initial kinds, as written in TOML.
pub const INITIAL_KINDS: &[&str] = &["origin", "point", "curve", "state"];

// ---------------------------------------------------------------------------
// Deserialization of the tagged enums: `kind` may be omitted (it has a default),
// and vectors may be written with 1 to 3 components (missing ones are 0).

fn vec3<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    if v.is_empty() || v.len() > 3 {
        return Err(D::Error::custom(format!("expected an array of 1 to 3 numbers, got {} elements", v.len())));
    }
    let mut out = [0.0; 3];
    out[..v.len()].copy_from_slice(&v);
    Ok(out)
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct LineDe {
    #[serde(deserialize_with = "vec3")]
    from: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    to: [f64; 3],
}

impl Default for LineDe {
    fn default() -> Self {
        LineDe { from: [0.0, 0.0, 0.0], to: [1.0, 1.0, 0.0] }
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct CircleDe {
    #[serde(deserialize_with = "vec3")]
    center: [f64; 3],
    radius: f64,
    plane: Plane,
    start_angle_rad: f64,
}

impl Default for CircleDe {
    fn default() -> Self {
        CircleDe { center: [0.0; 3], radius: 1.0, plane: Plane::Xy, start_angle_rad: 0.0 }
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct KnotDe {
    #[serde(deserialize_with = "vec3")]
    frequencies: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    phases: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    amplitude: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    center: [f64; 3],
}

impl Default for KnotDe {
    fn default() -> Self {
        KnotDe {
            frequencies: [3.0, 2.0, 7.0],
            phases: [0.7, 0.2, 0.0],
            amplitude: [1.0, 1.0, 1.0],
            center: [0.0, 0.0, 0.0],
        }
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SineSeriesDe {
    coefficients: Vec<Vec<f64>>,
    #[serde(deserialize_with = "vec3")]
    from: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    to: [f64; 3],
}

impl Default for SineSeriesDe {
    fn default() -> Self {
        SineSeriesDe { coefficients: vec![vec![0.0, 1.0, 0.0, 0.0, 0.0, 1.0]], from: [0.0; 3], to: [0.0; 3] }
    }
}

#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct PointsDe {
    file: PathBuf,
    closed: bool,
}

#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct OriginDe {}

#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct PointDe {
    #[serde(deserialize_with = "vec3")]
    at: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StateDe {
    file: std::path::PathBuf,
}

#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct CurveDe {
    curve: TargetSpec,
}

/// Split a tagged table into its kind (or `default`) and the remaining fields.
fn split_kind<E: serde::de::Error>(
    mut table: toml::Table,
    default: &str,
    kinds: &[&str],
) -> Result<(String, toml::Value), E> {
    let kind = match table.remove("kind") {
        None => default.to_string(),
        Some(toml::Value::String(s)) => s,
        Some(other) => {
            return Err(E::custom(format!(
                "`kind` must be a string, one of {}; got a value of type {}",
                kinds.join(", "),
                other.type_str()
            )))
        }
    };
    Ok((kind, toml::Value::Table(table)))
}

fn sub<'a, T: Deserialize<'a>, E: serde::de::Error>(v: toml::Value) -> Result<T, E> {
    T::deserialize(v).map_err(|e| E::custom(e.message().trim()))
}

impl<'de> Deserialize<'de> for TargetSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let table = toml::Table::deserialize(d)?;
        let (kind, rest) = split_kind::<D::Error>(table, "circle", TARGET_KINDS)?;
        Ok(match kind.as_str() {
            "line" => {
                let l: LineDe = sub(rest)?;
                TargetSpec::Line { from: l.from, to: l.to }
            }
            "circle" => {
                let c: CircleDe = sub(rest)?;
                TargetSpec::Circle {
                    center: c.center,
                    radius: c.radius,
                    plane: c.plane,
                    start_angle_rad: c.start_angle_rad,
                }
            }
            "knot" => {
                let k: KnotDe = sub(rest)?;
                TargetSpec::Knot {
                    frequencies: k.frequencies,
                    phases: k.phases,
                    amplitude: k.amplitude,
                    center: k.center,
                }
            }
            "sine-series" => {
                let s: SineSeriesDe = sub(rest)?;
                TargetSpec::SineSeries { coefficients: s.coefficients, from: s.from, to: s.to }
            }
            "points" => {
                let p: PointsDe = sub(rest)?;
                TargetSpec::Points { file: p.file, closed: p.closed, points: Vec::new() }
            }
            other => {
                return Err(D::Error::custom(format!(
                    "unknown kind `{other}`, expected one of {}",
                    TARGET_KINDS.join(", ")
                )))
            }
        })
    }
}

impl<'de> Deserialize<'de> for InitialSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let table = toml::Table::deserialize(d)?;
        let (kind, rest) = split_kind::<D::Error>(table, "origin", INITIAL_KINDS)?;
        Ok(match kind.as_str() {
            "origin" => {
                let _: OriginDe = sub(rest)?;
                InitialSpec::Origin
            }
            "point" => {
                let p: PointDe = sub(rest)?;
                InitialSpec::Point { at: p.at }
            }
            "curve" => {
                let c: CurveDe = sub(rest)?;
                InitialSpec::Curve { curve: c.curve }
            }
            "state" => {
                let st: StateDe = sub(rest)?;
                InitialSpec::State { file: st.file, state: crate::ChainState::default() }
            }
            other => {
                return Err(D::Error::custom(format!(
                    "unknown kind `{other}`, expected one of {}",
                    INITIAL_KINDS.join(", ")
                )))
            }
        })
    }
}
