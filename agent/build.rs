//! Embeds a fingerprint of the robot code (this crate's sources and the lock file) as
//! `WAVECHAIN_ROBOT_BUILD`: the orchestrator writes its own on the run board, and a robot
//! from another build (a stale `wavechain-agent` next to a rebuilt `wavechain`) refuses
//! to run instead of misreading the board.

use std::path::Path;

fn visit(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            visit(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    let mut files = Vec::new();
    visit(Path::new("src"), &mut files);
    files.push(Path::new("Cargo.toml").to_path_buf());
    files.push(Path::new("../Cargo.lock").to_path_buf());
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for f in &files {
        for b in f.to_string_lossy().bytes().chain(std::fs::read(f).unwrap_or_default()) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    println!("cargo:rustc-env=WAVECHAIN_ROBOT_BUILD={h:016x}");
    println!("cargo:rerun-if-changed=src");
    println!("cargo:rerun-if-changed=Cargo.toml");
    println!("cargo:rerun-if-changed=../Cargo.lock");
}
