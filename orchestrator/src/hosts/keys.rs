//! Every zenoh key expression of wavechain, in one place. Each names what it carries:
//!
//! | key | what |
//! |---|---|
//! | `wc/host/<host>/ctl` | a host daemon's control queryable (orchestrator requests) |
//! | `wc/host/<host>/alive` | a host daemon's liveliness token |
//! | `wc/run/<run>/alive` | the orchestrator's liveliness token for one run |
//! | `wc/run/<run>/status/<host>` | a host's progress and status during a run |
//! | `wc/run/<run>/link/<from>/<to>` | robot `from`'s state, for its neighbour `to` on another host |
//!
//! Names are single key chunks of `[A-Za-z0-9_.-]` (no `/`, no wildcard), checked here, so
//! that no name can address or subscribe to another one's keys.

use super::HostError;

/// The prefix of every wavechain key.
pub const ROOT: &str = "wc";

/// Checks that `name` can be one key chunk.
pub fn check_name(name: &str) -> Result<(), HostError> {
    let bad = |reason: &str| HostError::BadName { name: name.to_string(), reason: reason.to_string() };
    if name.is_empty() {
        return Err(bad("empty"));
    }
    if name.len() > 128 {
        return Err(bad("longer than 128 characters"));
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))) {
        return Err(bad(&format!("character `{c}` not allowed (only A-Z a-z 0-9 _ - .)")));
    }
    Ok(())
}

/// A host name from one of its endpoints: `tcp/127.0.0.1:7450` -> `127.0.0.1_7450`.
pub fn name_of_endpoint(endpoint: &str) -> String {
    let addr = endpoint.split_once('/').map_or(endpoint, |(_, a)| a);
    addr.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '.') { c } else { '_' }).collect()
}

pub fn host_ctl(host: &str) -> String {
    format!("{ROOT}/host/{host}/ctl")
}

/// Every host's control queryable (discovery).
pub fn any_host_ctl() -> String {
    format!("{ROOT}/host/*/ctl")
}

pub fn host_alive(host: &str) -> String {
    format!("{ROOT}/host/{host}/alive")
}

pub fn run_alive(run: &str) -> String {
    format!("{ROOT}/run/{run}/alive")
}

pub fn run_status(run: &str, host: &str) -> String {
    format!("{ROOT}/run/{run}/status/{host}")
}

pub fn run_any_status(run: &str) -> String {
    format!("{ROOT}/run/{run}/status/*")
}

/// Robot `from`'s state for its neighbour `to` (the two robots of a cut).
pub fn link(run: &str, from: usize, to: usize) -> String {
    format!("{ROOT}/run/{run}/link/{from}/{to}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_single_chunks() {
        check_name("wcrun-12-3").expect("ok");
        check_name("127.0.0.1_7450").expect("ok");
        for bad in ["", "a/b", "a*", "a$b", "a?b", "a#b", "a b"] {
            assert!(check_name(bad).is_err(), "{bad:?} accepted");
        }
        assert_eq!(name_of_endpoint("tcp/127.0.0.1:7450"), "127.0.0.1_7450");
        assert_eq!(name_of_endpoint("tcp/[::1]:7450"), "___1__7450");
        check_name(&name_of_endpoint("tcp/[::1]:7450")).expect("endpoint names are valid names");
    }

    #[test]
    fn keys_are_valid_key_expressions() {
        for k in
            [host_ctl("h1"), any_host_ctl(), host_alive("h1"), run_alive("r"), run_status("r", "h"), link("r", 49, 50)]
        {
            zenoh::key_expr::KeyExpr::try_from(k.clone()).unwrap_or_else(|e| panic!("{k}: {e}"));
        }
        assert_eq!(link("r", 49, 50), "wc/run/r/link/49/50");
        assert_ne!(link("r", 49, 50), link("r", 50, 49));
    }
}
