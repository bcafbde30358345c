//! Scenario files for wavechain.
//!
//! A scenario is a TOML file describing one leader-follower manoeuvre of a chain of
//! N double-integrator robots: the chain, the target curve, the start formation, the
//! plan's method and timing, the integrator and the runtime's knobs. Every field has
//! a default, so an empty file is a valid scenario (the paper's setting).
//!
//! [`load`] layers a built-in preset, then a file, then command-line overrides
//! (dotted keys), deserializes with unknown keys refused, reads `points` files, and
//! validates. Every problem is reported at once, each naming its origin (file path,
//! `preset NAME` or `command line: --KEY`), line and column where known, and the
//! dotted key.
//!
//! ```
//! let s = wavechain_config::from_toml_str("agents = 200\n[target]\nkind = \"line\"", "example").unwrap();
//! assert_eq!(s.agents, 200);
//! assert_eq!(s.dims(), 2);
//! ```

// No unsafe code here: the crates that need it (agent, orchestrator) document each block.
#![forbid(unsafe_code)]

mod error;
mod faults;
mod feedback;
mod formation;
mod law;
mod layer;
mod points;
mod presets;
mod schema;
mod state_file;
mod types;
mod validate;

use std::path::PathBuf;

pub use error::{ConfigError, Problem};
pub use faults::{
    fault_flag_to_toml, AgentSel, At, CorruptValue, Fault, FaultKind, NeighborLoss, Noise, Window, FAULT_KINDS,
    MAX_DELAY_STEPS, MAX_FAULTS,
};
pub use feedback::{auto_substeps, first_step_at, max_stable_damping, LegSpec, PostArrivalSpec, MAX_DAMPING_SUBSTEPS};
pub use formation::{InitialSpec, Plane, TargetSpec, INITIAL_KINDS, TARGET_KINDS};
pub use law::LawTable;
pub use points::parse_points;
pub use presets::{preset_names, preset_toml};
pub use schema::{Field, FIELDS};
pub use state_file::{
    decode as decode_state, encode as encode_state, read as read_state, write as write_state, ChainState,
    MAX_STATE_FILE_BYTES,
};
pub use types::{
    ClosedCurve, HostsSpec, Integrator, Method, Refine, Ros2Qos, Ros2Spec, RuntimeSpec, Scenario, SmoothStep,
    DEFAULT_COURANT, DEFAULT_ROS2_RATE_HZ, MAX_ROS2_RATE_HZ,
};
pub use validate::{
    ros2_namespace, AGENTS_RANGE, MAX_AGENT_STEPS, MAX_RECORDED_SAMPLES, MAX_SINE_ROWS, MAX_SINE_TERMS, MAX_STEPS,
    MIN_POINTS,
};

/// Where a scenario comes from; the layers are applied in this order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Source {
    /// A built-in preset (see [`preset_names`]) used as the base.
    pub preset: Option<String>,
    /// A scenario file merged on top of the preset (nested tables key by key).
    pub file: Option<PathBuf>,
    /// `(dotted key, value text)` pairs set last, e.g. `("target.radius", "2")`.
    /// The key may be kebab-case; the value is read as a TOML value, else as a string.
    pub overrides: Vec<(String, String)>,
}

/// Load a scenario: preset, then file, then overrides; then validate.
///
/// A tagged table (`target`, `initial`, `initial.curve`) whose `kind` is changed by a
/// later layer is replaced as a whole rather than merged. Relative `points` paths
/// written in the file are resolved against the file's directory (others against the
/// current directory).
pub fn load(source: &Source) -> Result<Scenario, ConfigError> {
    layer::load(source)
}

/// Parse and validate one TOML text (no preset, no overrides). `origin` names it in
/// problems. Relative `points` paths are resolved against the current directory.
pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ConfigError> {
    layer::from_toml_str(text, origin)
}
