//! `wavechain`: see `wavechain --help` and the README. Exit codes are documented in
//! `wavechain::cli`.
//!
//! The same binary also serves as a robot process (`wavechain __robot wavechain-agent
//! --board .. --index .. --domain ..`), so that `cargo run` needs to build nothing else;
//! that path skips the CLI entirely and starts no runtime of any kind. A user crate with
//! its own laws has the same `main`, with its registry (`examples/custom-law`).

fn main() {
    wavechain::cli::main_with(wavechain_agent::law::Registry::builtin())
}
