//! `wavechain-leader`: one leader robot process, started by the orchestrator. It replays
//! its planned boundary trajectory step by step (the plan is on the run board). It lives
//! with the robot code, not in the planner crate (`wavechain-leader` the library), so that
//! the planner depends on nothing of the runtime.

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    std::process::exit(wavechain_agent::process::main_with_args("wavechain-leader", &args));
}
