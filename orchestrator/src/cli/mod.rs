//! The `wavechain` command line: one subcommand per job, each taking a scenario file
//! and/or `--preset`, flag overrides of scenario fields, and `--out DIR`.
//!
//! Every top-level scenario field has a flag of the same name (`--agents 1000`,
//! `--method two-sided`, `--courant 0.5`); nested fields take a dotted flag
//! (`--target.radius 2`, `--runtime.step-deadline-secs 3`), or `--set KEY=VALUE`.
//!
//! Exit codes: 0 success; 1 failure while running or writing (e.g. a leg with no plan
//! from the chain's state at its hand-over, in `run` and `simulate` alike); 2 bad input
//! known before anything runs (usage, scenario, plan, law parameters, a field the
//! command cannot honour: `kill`/`freeze` faults in `simulate`, RK4 with faults or
//! another law, RK4 in `run`); 3 the run was aborted (a robot died or hung; in
//! `simulate`, a crash fault under `on_neighbor_loss = "abort"`); 130 interrupted by
//! SIGINT/SIGTERM. A run that ends early still writes what was recorded, and
//! `summary.json`'s `recording` says how it ended and through which step.

mod bench;
mod conform;
mod experiment;
mod host;
mod keys;
mod plan;
mod print;
mod replay;
mod report;
mod run;
mod scenario;
mod serve;
mod simulate;

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};

use crate::hosts::assign::HostsArgs;
use crate::runtime::RobotBin;
use crate::setup::Setup;

pub use crate::error::{CliError, EXIT_ABORTED, EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_INTERRUPTED};
pub use print::print_summary;
pub use scenario::{split_dotted_flags, FieldFlags, ScenarioArgs};

#[derive(Parser, Debug)]
#[command(
    name = "wavechain",
    version,
    about = "Leader-follower formation control of robot chains, planned on the wave equation"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Compute the leaders' plan and write plan.csv (no simulation).
    Plan(ScenarioArgs),
    /// Simulate the chain in one process (the reference simulator).
    Simulate(ScenarioArgs),
    /// Run the chain as one OS process per robot over shared memory (the default).
    Run(RunArgs),
    /// Benchmark: simulator, runtime and a plain-pipes chain side by side, at each N
    /// (`--hosts COUNT`: one host against the chain cut across COUNT local host daemons).
    Bench(BenchArgs),
    /// Feedback-after-arrival and planning studies on the simulator (markdown tables).
    Study(crate::study::StudyArgs),
    /// Run a sweep over scenario and fault parameters (one multi-process run per row).
    Experiment(ExperimentArgs),
    /// Figures (PNG, SVG) and report.md from a run's or an experiment's output directory.
    Report(ReportArgs),
    /// Regenerate the paper's evidence: line, circle, knot at N = 100 and 1000, side by side.
    Paper(PaperArgs),
    /// Check robot binaries against the robot protocol (docs/robot-protocol.md): short
    /// chains with them at the ends, in the middle, next to a fault, everywhere; prints
    /// a pass/fail table (exit 1 if any check fails).
    Conform(ConformArgs),
    /// Stream a finished run directory to the Foxglove app (`--live`), at the pace of
    /// simulated time.
    Replay(ReplayArgs),
    /// The daemon of one machine in a chain across hosts (see docs/hosts.md).
    Host(HostArgs),
    /// The deployment's keys for chains across hosts: a CA, the orchestrator's and each
    /// host's certificate (see docs/hosts.md, "Keys").
    #[command(subcommand)]
    Keys(KeysCommand),
}

#[derive(Subcommand, Debug, Clone)]
pub enum KeysCommand {
    /// A new CA in DIR (new or empty), the orchestrator's bundle DIR/orchestrator and one
    /// bundle DIR/host-NAME per host.
    Init {
        /// The key directory (ca.key in it is the deployment's secret: keep it off the hosts).
        dir: PathBuf,
        /// The hosts' names (each host's identity is host-NAME; `wavechain host --keys
        /// DIR/host-NAME` answers as NAME).
        #[arg(long, value_delimiter = ',', value_name = "NAME,...")]
        hosts: Vec<String>,
    },
    /// One more host's bundle DIR/host-NAME, signed by the CA in DIR.
    Add { dir: PathBuf, name: String },
}

#[derive(Args, Debug, Clone)]
pub struct ConformArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The robots under test: a directory holding `wavechain-agent` and
    /// `wavechain-leader`, or one executable serving as both through `__robot`
    /// [default: the lean binaries next to this one, else this binary].
    #[arg(long)]
    pub robots: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
pub struct ReplayArgs {
    /// Output directory of `simulate` or `run`.
    pub dir: PathBuf,
    /// Serve the run to the Foxglove app over WebSocket on ADDR:PORT [default: 127.0.0.1:8765].
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = crate::view::live::DEFAULT_ADDR)]
    pub live: Option<String>,
    /// Seconds to wait for a first Foxglove client (or ROS 2 subscriber) before streaming.
    #[arg(long, value_name = "SECS", default_value_t = 60.0)]
    pub live_wait_secs: f64,
    /// Publish the run on ROS 2 as `simulate --ros2` does, with the run's own `[ros2]`
    /// table (namespace, qos, rate_hz; docs/ros2.md); alone, without the live view.
    #[arg(long)]
    pub ros2: bool,
}

#[derive(Args, Debug, Clone, Default)]
pub struct HostArgs {
    /// Endpoint to listen on for the orchestrator and the neighbouring hosts, tls/ADDR:PORT
    /// with --keys (tcp/ADDR:PORT on a loopback address only, unless
    /// --insecure-plain-tcp) (repeatable or comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub listen: Vec<String>,
    /// Endpoints of other hosts to connect to (the hosts of neighbouring slices must be
    /// connected to each other).
    #[arg(long, value_delimiter = ',')]
    pub connect: Vec<String>,
    /// A zenoh configuration file (JSON5), passed to zenoh as is (--listen/--connect are
    /// set on top of it).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// This host's key bundle (DIR/host-NAME made by `wavechain keys init`): mutual TLS
    /// with the deployment's CA; the host's name is its certificate's.
    #[arg(long, value_name = "DIR")]
    pub keys: Option<PathBuf>,
    /// INSECURE: allow plain TCP on a non-loopback address; anyone who reaches the port
    /// can then command this host.
    #[arg(long)]
    pub insecure_plain_tcp: bool,
    /// The host's name [default: its --keys identity, else from its first --listen
    /// endpoint].
    #[arg(long)]
    pub name: Option<String>,
    /// Tests only: pose as a host of another build.
    #[arg(long, hide = true)]
    pub pretend_build: Option<String>,
    /// Directory for named run boards of the slices this host runs (a tmpfs such as
    /// /dev/shm; each is removed when its run ends) [default: anonymous boards, which no
    /// file system shows and which go with their last process].
    #[arg(long, value_name = "DIR")]
    pub board_dir: Option<PathBuf>,
    /// The most robots one run may start on this host; an assignment of more is refused,
    /// naming the limit [default: what half the available memory (1 MB a robot) and half
    /// the user's process limit allow, at most 100000].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_robots: Option<u64>,
}

#[derive(Args, Debug, Clone)]
pub struct ReportArgs {
    /// Output directory of `simulate`, `run` or `experiment`.
    pub dir: PathBuf,
}

#[derive(Args, Debug, Clone)]
pub struct PaperArgs {
    /// Where the runs, figures and paper.md go.
    #[arg(long, default_value = "runs/paper")]
    pub out: PathBuf,
    /// Use the in-process simulator instead of the multi-process runtime.
    #[arg(long)]
    pub in_process: bool,
    /// Chain lengths.
    #[arg(long, value_delimiter = ',', default_value = "100,1000")]
    pub sizes: Vec<usize>,
    /// Target presets.
    #[arg(long, value_delimiter = ',', default_value = "line,circle,knot")]
    pub targets: Vec<String>,
    /// Which executable the robots run (as for `run`).
    #[arg(long, value_enum, default_value_t = Robots::Auto)]
    pub robots: Robots,
    /// Every run of the sweep across these hosts (as for `run`).
    #[command(flatten)]
    pub across: HostsArgs,
}

#[derive(Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// The sweep file (see `wavechain::experiment` and examples/experiments/).
    pub sweep: PathBuf,
    /// Output directory [default: runs/experiment-<sweep name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Which executable the robots run (as for `run`).
    #[arg(long, value_enum, default_value_t = Robots::Auto)]
    pub robots: Robots,
    /// Every run of the sweep across these hosts (as for `run`).
    #[command(flatten)]
    pub across: HostsArgs,
}

#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Chain lengths to measure.
    #[arg(long = "sizes", value_delimiter = ',', default_value = "100,1000")]
    pub sizes: Vec<usize>,
    /// Steps per measurement (the scenario's duration is set to match).
    #[arg(long, default_value_t = 2000)]
    pub bench_steps: u64,
    /// Also run the runtime and the pipe chain pinned in contiguous slices per CPU, even
    /// with `--runtime.pin false` (with the default `runtime.pin = true` they run anyway:
    /// the bench measures the runtime as `run` runs it).
    #[arg(long)]
    pub pinned: bool,
    /// Run only some of the chains: `sim` runs the bare loop and the simulator (no robot
    /// processes, no pipe chain).
    #[arg(long, value_enum, value_name = "PART")]
    pub only: Option<BenchOnly>,
    /// Measure only the cross-host link: zenoh round trips next to a raw TCP ping-pong on
    /// 127.0.0.1.
    #[arg(long)]
    pub link: bool,
    /// Round trips per link measurement.
    #[arg(long, default_value_t = 5000)]
    pub link_samples: usize,
}

/// `bench --only`: the part of the bench to run.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchOnly {
    /// The bare array loop and the simulator.
    Sim,
}

#[derive(Args, Debug, Clone, Default)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Which executable the robots run.
    #[arg(long, value_enum, default_value_t = Robots::Auto)]
    pub robots: Robots,
    #[command(flatten)]
    pub across: HostsArgs,
    /// Keep the chain alive, paced at real time, and start a new leg for each target
    /// received while it runs, until SIGINT (docs/serve.md). The targets are the ROS 2
    /// node's `nav_msgs/msg/Path` subscription `<ros2.namespace>/target`: needs `--ros2`
    /// (refused without it, and across hosts).
    #[arg(long)]
    pub serve: bool,
}

/// `--robots`: which executable the robot processes run.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Robots {
    /// The lean wavechain-agent / wavechain-leader next to this binary if they speak its
    /// protocol (layout version, law set: any build), else this binary.
    #[default]
    Auto,
    /// This binary (its hidden robot subcommand).
    #[value(name = "self")]
    SelfExe,
    /// The lean binaries next to this one (an error if missing or of another protocol).
    Dedicated,
}

impl Robots {
    /// The executable, resolved once: `auto` looks at the binaries next to this one.
    pub fn robot_bin(self) -> Result<RobotBin, CliError> {
        let here = std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from("."));
        match self {
            Robots::SelfExe => Ok(RobotBin::SelfExe),
            // The lean binaries when they are there and of this very build, else this one.
            Robots::Auto => Ok(if crate::runtime::robots_speak(&here).is_ok() {
                RobotBin::Dedicated(here)
            } else {
                RobotBin::SelfExe
            }),
            Robots::Dedicated => {
                for name in ["wavechain-agent", "wavechain-leader"] {
                    if !here.join(name).is_file() {
                        return Err(CliError::bad_input(anyhow::anyhow!(
                            "--robots dedicated: {name} not found in {} (build it with `cargo build --release --workspace`)",
                            here.display()
                        )));
                    }
                }
                if let Err(e) = crate::runtime::robots_speak(&here) {
                    return Err(CliError::bad_input(anyhow::anyhow!(
                        "--robots dedicated: {e}; rebuild them with `cargo build --release --workspace`"
                    )));
                }
                Ok(RobotBin::Dedicated(here))
            }
        }
    }
}

impl RunArgs {
    pub fn robot_bin(&self) -> Result<RobotBin, CliError> {
        self.robots.robot_bin()
    }
}

/// The whole `main` of a wavechain binary with these laws: a user crate registers its
/// own (`Registry::builtin().register("saturated", build)`) and calls this; the binary
/// then serves every subcommand with them, and as its own robot processes (the hidden
/// `__robot` subcommand the runtime spawns it with). Never returns.
pub fn main_with(laws: wavechain_agent::law::Registry) -> ! {
    wavechain_agent::law::install(laws);
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("__robot") {
        let kind = args.get(2).cloned().unwrap_or_else(|| "wavechain-agent".into());
        std::process::exit(wavechain_agent::process::main_with_args(&kind, args.get(3..).unwrap_or(&[])));
    }
    if args.get(1).map(String::as_str) == Some("__pipe-node") {
        std::process::exit(crate::bench::pipes::node_main(args.get(2..).unwrap_or(&[])));
    }
    // zenoh warns at start-up about choices made on purpose (gossip off), RustDDS about
    // every datagram over 1500 bytes (a frame of the chain is one) and ros2-client that
    // ROS_DISTRO is unset (no ROS install is needed): errors only.
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "warn,zenoh=error,rustdds=error,ros2_client=error".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(args) {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            eprintln!("error: {:#}", e.error);
            std::process::exit(e.code);
        }
    }
}

/// Run the CLI on these arguments (without the program name's dotted flags split yet).
pub fn run(args: Vec<String>) -> Result<(), CliError> {
    let (rest, dotted) = split_dotted_flags(args);
    let cli = match Cli::try_parse_from(rest) {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            // --help and --version
            out!("{e}");
            return Ok(());
        }
        Err(e) => {
            // clap's text starts with its own "error: ", and `main_with` prints one.
            let text = e.render().to_string();
            let text = text.strip_prefix("error: ").unwrap_or(&text).trim_end().to_string();
            return Err(CliError::bad_input(anyhow::anyhow!(text)));
        }
    };
    // No subcommand: the main job, the default scenario through the multi-process runtime.
    let command = cli.command.unwrap_or(Command::Run(RunArgs::default()));
    match command {
        Command::Plan(mut a) => {
            a.dotted = dotted;
            plan::cmd_plan(&a)
        }
        Command::Simulate(mut a) => {
            a.dotted = dotted;
            simulate::cmd_simulate(&a)
        }
        Command::Run(mut a) => {
            a.scenario.dotted = dotted;
            run::cmd_run(&a)
        }
        Command::Experiment(a) => experiment::cmd_experiment(&a),
        Command::Bench(mut a) => {
            a.run.scenario.dotted = dotted;
            bench::cmd_bench(&a)
        }
        Command::Report(a) => report::cmd_report(&a.dir),
        Command::Conform(mut a) => {
            a.scenario.dotted = dotted;
            conform::cmd_conform(&a)
        }
        Command::Replay(a) => replay::cmd_replay(&a),
        Command::Host(a) => host::cmd_host(&a),
        Command::Keys(k) => keys::cmd_keys(&k),
        Command::Study(a) => crate::study::cmd_study(&a),
        Command::Paper(a) => {
            let robot_bin = a.robots.robot_bin()?;
            let plan = crate::paper::PaperPlan {
                out: a.out,
                targets: a.targets,
                sizes: a.sizes,
                in_process: a.in_process,
                robot_bin,
            };
            crate::paper::paper(&plan).map(|_| ())
        }
    }
}

fn setup_of(args: &ScenarioArgs) -> Result<Setup, CliError> {
    let scenario = args.load()?;
    Setup::new(scenario).map_err(CliError::bad_input)
}
