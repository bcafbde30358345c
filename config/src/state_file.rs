//! Chain-state files (`final_state.bin`): the positions and velocities of every robot at
//! one step, written at the end of every run and readable as a start formation
//! (`[initial] kind = "state"`), so a manoeuvre can start where a previous one ended.
//!
//! This is the one module that uses bincode (pinned to 2.0.1: 3.0.0 is an empty release
//! that fails to compile on purpose).

use std::path::Path;

use serde::{Deserialize, Serialize};

const MAGIC: [u8; 8] = *b"wcstate1";

/// The state of a chain at one step (agent order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ChainState {
    pub step: u64,
    pub t_secs: f64,
    pub positions: Vec<[f64; 3]>,
    pub velocities: Vec<[f64; 3]>,
}

#[derive(Serialize, Deserialize)]
struct Envelope {
    magic: [u8; 8],
    state: ChainState,
}

/// Write `state` to `path`.
pub fn write(path: &Path, state: &ChainState) -> std::io::Result<()> {
    std::fs::write(path, encode(state).map_err(std::io::Error::other)?)
}

/// A state file's bytes.
pub fn encode(state: &ChainState) -> Result<Vec<u8>, String> {
    let env = Envelope { magic: MAGIC, state: state.clone() };
    bincode::serde::encode_to_vec(&env, bincode::config::standard()).map_err(|e| format!("encoding chain state: {e}"))
}

/// The most robots a state file holds: the largest chain (`AGENTS_RANGE`, which
/// `validate` asserts at compile time is no larger; named here, below it).
pub const MAX_STATE_ROBOTS: usize = 100_000;

/// The largest state file: the magic, step and time, and two f64 triples (48 bytes) per
/// robot of the largest chain, with room to spare. A longer file is refused before it is
/// read, and no length inside a file can make the decoder claim more.
pub const MAX_STATE_FILE_BYTES: usize = 64 + 2 * 48 * MAX_STATE_ROBOTS + 4096;

/// Read a chain state; the error says what is wrong with the file.
pub fn read(path: &Path) -> Result<ChainState, String> {
    let len = std::fs::metadata(path).map_err(|e| format!("cannot read state file: {e}"))?.len();
    if len > MAX_STATE_FILE_BYTES as u64 {
        return Err(format!("the state file is {len} bytes, more than the limit of {MAX_STATE_FILE_BYTES}"));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read state file: {e}"))?;
    decode(&bytes)
}

/// A chain state from a state file's bytes; the error says what is wrong with them.
pub fn decode(bytes: &[u8]) -> Result<ChainState, String> {
    if bytes.len() > MAX_STATE_FILE_BYTES {
        return Err(format!("the state file is {} bytes, more than the limit of {MAX_STATE_FILE_BYTES}", bytes.len()));
    }
    let config = bincode::config::standard().with_limit::<MAX_STATE_FILE_BYTES>();
    let (env, used): (Envelope, usize) =
        bincode::serde::decode_from_slice(bytes, config).map_err(|e| format!("not a wavechain state file ({e})"))?;
    if used != bytes.len() {
        return Err(format!("not a wavechain state file ({} bytes after the state)", bytes.len() - used));
    }
    if env.magic != MAGIC {
        return Err("not a wavechain state file (bad magic)".into());
    }
    let s = env.state;
    if s.positions.len() != s.velocities.len() || s.positions.len() < 3 {
        return Err(format!("malformed state: {} positions, {} velocities", s.positions.len(), s.velocities.len()));
    }
    if !s.positions.iter().chain(&s.velocities).flatten().all(|v| v.is_finite()) {
        return Err("the state holds non-finite numbers".into());
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let dir = std::env::temp_dir().join(format!("wc-state-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let p = dir.join("s.bin");
        let s = ChainState {
            step: 7,
            t_secs: 0.5,
            positions: vec![[1.0, 2.0, 3.0]; 4],
            velocities: vec![[0.5, 0.0, -1.0]; 4],
        };
        write(&p, &s).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(read(&p), Ok(s));
        std::fs::write(&p, b"garbage").unwrap_or_else(|e| panic!("{e}"));
        assert!(read(&p).is_err_and(|e| e.contains("not a wavechain state file")));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
