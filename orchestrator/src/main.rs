//! `wavechain`: see `wavechain --help` and the README. Exit codes are documented in
//! `wavechain::cli`.
//!
//! The same binary also serves as a robot process (`wavechain __robot wavechain-agent
//! --board .. --index .. --domain ..`), so that `cargo run` needs to build nothing else;
//! that path skips the CLI entirely and starts no runtime of any kind.

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("__robot") {
        let kind = args.get(2).cloned().unwrap_or_else(|| "wavechain-agent".into());
        std::process::exit(wavechain_agent::process::main_with_args(&kind, args.get(3..).unwrap_or(&[])));
    }
    if args.get(1).map(String::as_str) == Some("__pipe-node") {
        std::process::exit(wavechain::pipes::node_main(args.get(2..).unwrap_or(&[])));
    }
    // zenoh warns at start-up about choices made on purpose (gossip off): errors only.
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn,zenoh=error".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match wavechain::cli::run(args) {
        Ok(()) => {}
        Err(e) => {
            eprintln!("error: {:#}", e.error);
            std::process::exit(e.code);
        }
    }
}
