//! `wavechain-agent`: one follower robot process, started by the orchestrator.

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    std::process::exit(wavechain_agent::process::main_with_args("wavechain-agent", &args));
}
