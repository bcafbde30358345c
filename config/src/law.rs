//! The follower law of a run (`[law]`): a registered name and its numeric parameters.
//!
//! ```toml
//! [law]
//! kind = "saturated"   # "paper" (default) or a law a user crate registered
//! a_max = 40.0         # the law's own parameters, all numbers
//! ```
//!
//! Which names exist is up to the binary (`wavechain_agent::law::Registry`): the loader
//! checks the form here, the orchestrator checks the name against its registry.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// `[law]`: `kind` and the law's parameters (every other key).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LawTable {
    pub kind: String,
    #[serde(flatten)]
    pub params: BTreeMap<String, f64>,
}

impl Default for LawTable {
    fn default() -> Self {
        LawTable { kind: "paper".into(), params: BTreeMap::new() }
    }
}

fn is_name(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// Problems of `[law]`: a name that is not a plain identifier, a parameter that is not
/// a finite number.
pub(crate) fn problems(law: &LawTable) -> Vec<crate::Problem> {
    let mut out = Vec::new();
    if !is_name(&law.kind) {
        out.push(crate::Problem::new(
            "law.kind",
            format!("a law's name is letters, digits, `_` and `-`, got `{}`", law.kind),
        ));
    }
    for (k, v) in &law.params {
        if !is_name(k) {
            out.push(crate::Problem::new(format!("law.{k}"), "a law parameter's name is letters, digits, `_` and `-`"));
        } else if !v.is_finite() {
            out.push(crate::Problem::new(format!("law.{k}"), format!("must be a finite number, got {v}")));
        }
    }
    out
}
