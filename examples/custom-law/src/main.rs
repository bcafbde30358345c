//! `custom-law`: the wavechain CLI with two more laws (`saturated`, `damped`). Every
//! subcommand works with them (`simulate`, `run`, `experiment`, `report`, `conform`),
//! and this binary is its own robot processes.

fn main() {
    wavechain::cli::main_with(wavechain_custom_law::registry())
}
