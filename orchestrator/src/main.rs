//! `wavechain`: see `wavechain --help` and the README. Exit codes are documented in
//! `wavechain::cli`.

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match wavechain::cli::run(args) {
        Ok(()) => {}
        Err(e) => {
            eprintln!("error: {:#}", e.error);
            std::process::exit(e.code);
        }
    }
}
