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

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use wavechain_config::{Scenario, Source};

use crate::execute::Executed;
use crate::runtime::{RobotBin, RuntimeError};
use crate::setup::Setup;
use crate::summary::Summary;

pub const EXIT_FAILURE: i32 = 1;
pub const EXIT_BAD_INPUT: i32 = 2;
pub const EXIT_ABORTED: i32 = 3;
pub const EXIT_INTERRUPTED: i32 = 130;

/// An error with the exit code it maps to; printed once, by `main`.
#[derive(Debug)]
pub struct CliError {
    pub code: i32,
    pub error: anyhow::Error,
}

impl CliError {
    pub fn bad_input(error: impl Into<anyhow::Error>) -> CliError {
        CliError { code: EXIT_BAD_INPUT, error: error.into() }
    }
}

impl From<anyhow::Error> for CliError {
    fn from(error: anyhow::Error) -> CliError {
        CliError { code: EXIT_FAILURE, error }
    }
}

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
    /// Seconds to wait for a first Foxglove client before streaming.
    #[arg(long, value_name = "SECS", default_value_t = 60.0)]
    pub live_wait_secs: f64,
}

#[derive(Args, Debug, Clone, Default)]
pub struct HostArgs {
    /// Endpoint to listen on for the orchestrator and the neighbouring hosts, tcp/ADDR:PORT
    /// (repeatable or comma-separated).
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
    /// The host's name [default: from its first --listen endpoint].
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
}

/// A chain across hosts: the flags that override the scenario's `[hosts]` table.
#[derive(Args, Debug, Clone, Default)]
pub struct HostsArgs {
    /// Run the chain across hosts: each host's endpoint (tcp/ADDR:PORT of a running
    /// `wavechain host`), in chain order (overrides `hosts.endpoints`). For `bench`: a
    /// COUNT of host daemons the bench starts itself on 127.0.0.1 (`bench --hosts 2`).
    #[arg(long, value_delimiter = ',', value_name = "ENDPOINT,...")]
    pub hosts: Vec<String>,
    /// Slice sizes, one per host, adding up to the chain length [default: equal slices].
    #[arg(long, value_delimiter = ',', value_name = "N,...")]
    pub slices: Option<Vec<usize>>,
    /// Slice weights, one per host (sizes proportional to them).
    #[arg(long, value_delimiter = ',', value_name = "W,...")]
    pub slice_weights: Option<Vec<f64>>,
    /// A zenoh configuration file (JSON5) for the orchestrator's session, passed as is.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

impl HostsArgs {
    /// The hosts of a run: the scenario's `[hosts]` table, each key overridden by its flag
    /// when given (slice sizes and weights together: either flag replaces both keys).
    /// `None`: the chain runs on this host.
    pub fn request(&self, spec: &wavechain_config::HostsSpec) -> Option<crate::hosts::assign::HostsRequest> {
        let endpoints = if self.hosts.is_empty() { spec.endpoints.clone() } else { self.hosts.clone() };
        if endpoints.is_empty() {
            return None;
        }
        let (sizes, weights) = if self.slices.is_some() || self.slice_weights.is_some() {
            (self.slices.clone(), self.slice_weights.clone())
        } else {
            (spec.slices.clone(), spec.slice_weights.clone())
        };
        Some(crate::hosts::assign::HostsRequest {
            endpoints,
            sizes,
            weights,
            zenoh_config: self.zenoh_config.clone().or_else(|| spec.zenoh_config.clone()),
        })
    }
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

#[derive(Args, Debug, Clone, Default)]
#[command(after_help = nested_fields_help())]
pub struct ScenarioArgs {
    /// Scenario TOML file (an empty file is a valid scenario; see config/examples/full.toml).
    pub scenario: Option<PathBuf>,
    /// Built-in scenario to start from.
    #[arg(long, help = preset_help())]
    pub preset: Option<String>,
    /// Output directory [default: runs/<command>-<scenario name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Set any scenario key, nested ones too: --set target.radius=2 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// One flag per top-level scenario field (`--agents`, `--on-neighbor-loss`, ...).
    #[command(flatten)]
    pub fields: FieldFlags,
    /// Inject a fault: KIND:key=value,... e.g. crash:agent=37,at_secs=1 or
    /// drop:agent=[10,20],p=0.1 (repeatable; same keys as a [[fault]] table).
    #[arg(long = "fault", value_name = "KIND:KEY=VALUE,...")]
    pub fault: Vec<String>,
    /// Write the figures and report.md into the output directory at the end (`report`).
    #[arg(long)]
    pub plots: bool,
    /// Do not write trajectory.mcap (the run as Foxglove scene messages; on by default).
    #[arg(long)]
    pub no_mcap: bool,
    /// Serve the chain to the Foxglove app over WebSocket on ADDR:PORT while it runs
    /// (`run`) or once simulated (`simulate`) [default: 127.0.0.1:8765; port 0: any free].
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = crate::view::live::DEFAULT_ADDR)]
    pub live: Option<String>,
    /// Overrides gathered from dotted flags (`--target.radius 2`) before clap parsing.
    #[arg(skip)]
    pub dotted: Vec<(String, String)>,
}

/// The flags of the top-level scenario fields, made from the schema's own table
/// ([`wavechain_config::FIELDS`]): name, value, one-line description with unit and default.
/// Each value is handed to the scenario loader as text, which checks it with the rest.
#[derive(Debug, Clone, Default)]
pub struct FieldFlags {
    /// `(flag name, value)`: the key as the user typed it (`on-neighbor-loss`), so that a
    /// problem with it names the flag.
    pub values: Vec<(String, String)>,
}

impl FieldFlags {
    /// Set (or replace) a field's value; `key` in snake_case, as in the scenario.
    pub fn set(&mut self, key: &str, value: String) {
        let flag = key.replace('_', "-");
        self.values.retain(|(k, _)| *k != flag);
        self.values.push((flag, value));
    }
}

fn top_level_fields() -> impl Iterator<Item = &'static wavechain_config::Field> {
    wavechain_config::FIELDS.iter().filter(|f| f.is_top_level())
}

impl clap::FromArgMatches for FieldFlags {
    fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
        let mut flags = FieldFlags::default();
        flags.update_from_arg_matches(m)?;
        Ok(flags)
    }
    fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
        for f in top_level_fields() {
            if let Some(v) = m.get_one::<String>(f.key) {
                self.set(f.key, v.clone());
            }
        }
        Ok(())
    }
}

impl Args for FieldFlags {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        top_level_fields().fold(cmd, |cmd, f| {
            cmd.arg(
                clap::Arg::new(f.key)
                    .long(f.key.replace('_', "-"))
                    .value_name(f.value)
                    .help(f.help())
                    .action(clap::ArgAction::Set),
            )
        })
    }
    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

fn preset_help() -> String {
    format!(
        "Built-in scenario to start from: {} (line, circle, knot: the paper's settings)",
        wavechain_config::preset_names().join(", ")
    )
}

/// The nested fields, listed under the flags (clap knows no dotted flags).
fn nested_fields_help() -> String {
    let mut out = String::from("Nested fields take a dotted flag (or --set KEY=VALUE):\n");
    for f in wavechain_config::FIELDS.iter().filter(|f| !f.is_top_level()) {
        out.push_str(&format!("  {} <{}>\n          {}\n", f.flag(), f.value, f.help()));
    }
    out.push_str("  --target.KEY, --initial.KEY <VALUE>\n          The target and start formation's keys, by kind: see config/examples/full.toml");
    out
}

impl ScenarioArgs {
    pub fn source(&self) -> Result<Source, CliError> {
        let mut overrides = self.fields.values.clone();
        overrides.extend(self.dotted.iter().cloned());
        for spec in &self.fault {
            let table = wavechain_config::fault_flag_to_toml(spec)
                .map_err(|e| CliError::bad_input(anyhow::anyhow!("--fault {spec}: {e}")))?;
            overrides.push(("fault[]".to_string(), table));
        }
        for kv in &self.set {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| CliError::bad_input(anyhow::anyhow!("--set expects KEY=VALUE, got `{kv}`")))?;
            overrides.push((k.trim().to_string(), v.trim().to_string()));
        }
        Ok(Source { preset: self.preset.clone(), file: self.scenario.clone(), overrides })
    }

    /// Load and validate the scenario: bad input is reported whole, before anything runs.
    pub fn load(&self) -> Result<Scenario, CliError> {
        wavechain_config::load(&self.source()?).map_err(CliError::bad_input)
    }

    /// A short name for the scenario: the preset, the file stem, or "default".
    pub fn name(&self) -> String {
        match (&self.scenario, &self.preset) {
            (Some(f), _) => {
                f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scenario".into())
            }
            (None, Some(p)) => p.clone(),
            (None, None) => "default".into(),
        }
    }

    pub fn out_dir(&self, command: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| Path::new("runs").join(format!("{command}-{}", self.name())))
    }
}

/// Turn `--a.b VALUE` and `--a.b=VALUE` into overrides (clap has no dynamic flags).
/// Returns the remaining arguments and the overrides.
pub fn split_dotted_flags(args: Vec<String>) -> (Vec<String>, Vec<(String, String)>) {
    let mut rest = Vec::with_capacity(args.len());
    let mut dotted = Vec::new();
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        let is_dotted =
            a.starts_with("--") && a[2..].split('=').next().is_some_and(|k| k.contains('.') && !k.starts_with('.'));
        if !is_dotted {
            rest.push(a);
            continue;
        }
        let body = &a[2..];
        if let Some((k, v)) = body.split_once('=') {
            dotted.push((k.to_string(), v.to_string()));
        } else if let Some(v) = it.next() {
            dotted.push((body.to_string(), v));
        } else {
            // Leave it for clap, which will report the unknown flag.
            rest.push(a);
        }
    }
    (rest, dotted)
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
        std::process::exit(crate::pipes::node_main(args.get(2..).unwrap_or(&[])));
    }
    // zenoh warns at start-up about choices made on purpose (gossip off): errors only.
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn,zenoh=error".into()),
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
            cmd_plan(&a)
        }
        Command::Simulate(mut a) => {
            a.dotted = dotted;
            cmd_simulate(&a)
        }
        Command::Run(mut a) => {
            a.scenario.dotted = dotted;
            cmd_run(&a)
        }
        Command::Experiment(a) => cmd_experiment(&a),
        Command::Bench(mut a) => {
            a.run.scenario.dotted = dotted;
            cmd_bench(&a)
        }
        Command::Report(a) => cmd_report(&a.dir),
        Command::Conform(mut a) => {
            a.scenario.dotted = dotted;
            cmd_conform(&a)
        }
        Command::Replay(a) => cmd_replay(&a),
        Command::Host(a) => crate::hosts::cli::cmd_host(&a),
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

fn cmd_plan(args: &ScenarioArgs) -> Result<(), CliError> {
    let setup = setup_of(args)?;
    let dir = args.out_dir("plan");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let f = dir.join("plan.csv");
    crate::record::write_plan_csv(&setup, &f).with_context(|| format!("writing {}", f.display()))?;
    let plan = &setup.plan;
    let (mut vmax, mut amax) = (0.0f64, 0.0f64);
    for k in 0..=setup.steps {
        for end in [wavechain_leader::End::Left, wavechain_leader::End::Right] {
            let s = plan.leader(end, setup.t_of(k));
            vmax = vmax.max(wavechain_agent::metrics::norm(s.velocity));
            amax = amax.max(wavechain_agent::metrics::norm(s.acceleration));
        }
    }
    let s = &setup.scenario;
    outln!(
        "plan: {} target, {} method, N = {}, c = {}, T = {} s (T_min = {} s)",
        s.target.kind_name(),
        plan.spec().method.name(),
        s.agents,
        s.wave_speed,
        s.t_arrive_secs,
        s.t_min_secs()
    );
    outln!("  peak leader speed {vmax:.4} m/s, peak leader acceleration {amax:.4} m/s^2");
    outln!("  wrote {}", f.display());
    Ok(())
}

fn cmd_simulate(args: &ScenarioArgs) -> Result<(), CliError> {
    let setup = setup_of(args)?;
    crate::execute::check_simulate_support(&setup).map_err(|e| CliError::bad_input(anyhow::anyhow!(e)))?;
    let dir = args.out_dir("simulate");
    // Listen first: a port in use fails before anything runs.
    let live = args.live.as_deref().map(start_live).transpose()?;
    let bar = crate::progress::bar(&setup, "simulate");
    let views = crate::execute::Views { no_mcap: args.no_mcap, live: None };
    let crate::execute::Simulated { summary, fault_report, ended } =
        crate::execute::run_in_process_with(&setup, &dir, &mut |k| bar.set_position(k), views)?;
    bar.finish_and_clear();
    if let Some(report) = &fault_report {
        print_fault_summary(&summary, report);
    }
    print_summary(&summary, &dir);
    if args.plots {
        cmd_report(&dir)?;
    }
    if let Some(live) = live {
        stream_dir(&live, &dir, 60.0)?;
        live.stop();
    }
    match ended {
        crate::sim::Ended::Completed => Ok(()),
        // As `run` ends on the same crash: exit 3, what was recorded kept.
        crate::sim::Ended::Aborted { agent, step } => Err(ended_early(
            false,
            true,
            anyhow::anyhow!(
                "robot {agent} crashed after publishing step {step} (a crash fault; on_neighbor_loss = \"abort\")"
            ),
            &dir,
        )),
        crate::sim::Ended::Failed(e) => Err(ended_early(false, false, anyhow::Error::new(e), &dir)),
    }
}

fn start_live(addr: &str) -> Result<crate::view::live::LiveServer, CliError> {
    crate::view::live::LiveServer::start(addr).map_err(CliError::bad_input)
}

/// Stream a run directory to the live view's clients.
fn stream_dir(live: &crate::view::live::LiveServer, dir: &Path, wait_secs: f64) -> Result<(), CliError> {
    let run = crate::report::load_run(dir).map_err(CliError::bad_input)?;
    let setup = Setup::new(run.scenario.clone()).map_err(CliError::bad_input)?;
    let rec = crate::record::Recording {
        n_agents: run.n,
        dt_secs: setup.dt_secs,
        steps: run.steps.clone(),
        positions: run.positions.clone(),
        leaders: Vec::new(),
    };
    eprintln!("live view: streaming {} ({} frames) once a client is connected", dir.display(), rec.frames());
    live.stream(&setup, &rec, std::time::Duration::from_secs_f64(wait_secs.max(0.0)));
    Ok(())
}

fn cmd_replay(args: &ReplayArgs) -> Result<(), CliError> {
    // Check the directory before listening.
    crate::report::load_run(&args.dir).map_err(CliError::bad_input)?;
    let addr = args.live.as_deref().unwrap_or(crate::view::live::DEFAULT_ADDR);
    let live = start_live(addr)?;
    stream_dir(&live, &args.dir, args.live_wait_secs)?;
    live.stop();
    Ok(())
}

fn cmd_run(args: &RunArgs) -> Result<(), CliError> {
    let setup = setup_of(&args.scenario)?;
    crate::execute::check_runtime_support(&setup).map_err(|e| CliError::bad_input(anyhow::anyhow!(e)))?;
    if let Some(req) = args.across.request(&setup.scenario.hosts) {
        return crate::hosts::cli::cmd_run_hosts(&setup, args, &req);
    }
    let robot_bin = args.robot_bin()?;
    let dir = args.scenario.out_dir("run");
    let live = args.scenario.live.as_deref().map(start_live).transpose()?;
    let views = crate::execute::Views { no_mcap: args.scenario.no_mcap, live: live.as_ref() };
    let Executed { summary, fault_report, result } =
        crate::execute::run_multiprocess_with(&setup, &dir, robot_bin, true, views)?;
    if let Some(live) = live {
        // Let the last frame reach the clients, then close the socket.
        std::thread::sleep(std::time::Duration::from_millis(500));
        live.stop();
    }
    if let Some(report) = &fault_report {
        print_fault_summary(&summary, report);
    }
    print_summary(&summary, &dir);
    if args.scenario.plots {
        cmd_report(&dir)?;
    }
    match result {
        Ok(()) => Ok(()),
        Err(e) => {
            let (interrupted, aborted) = (matches!(e, RuntimeError::Interrupted { .. }), e.is_robot_failure());
            Err(ended_early(interrupted, aborted, anyhow::Error::new(e), &dir))
        }
    }
}

/// A run that ended early (its directory holds what was recorded), as its exit code: an
/// interruption, an abort by what happened to a robot or a host (exit 3), or a failure.
/// One rule for runs on one host and across hosts.
pub(crate) fn ended_early(interrupted: bool, aborted: bool, e: anyhow::Error, dir: &Path) -> CliError {
    let code = match (interrupted, aborted) {
        (true, _) => EXIT_INTERRUPTED,
        (false, true) => EXIT_ABORTED,
        (false, false) => EXIT_FAILURE,
    };
    CliError { code, error: e.context(format!("run aborted; recorded steps kept in {}", dir.display())) }
}

/// `wavechain conform`: short chains (N = 12 unless `--agents` says otherwise).
fn cmd_conform(args: &ConformArgs) -> Result<(), CliError> {
    let mut a = args.scenario.clone();
    if !a.fields.values.iter().any(|(k, _)| k == "agents") {
        a.fields.set("agents", "12".into());
    }
    let scenario = a.load()?;
    if scenario.agents < 8 {
        return Err(CliError::bad_input(anyhow::anyhow!("conform needs a chain of at least 8 robots")));
    }
    let robots = args.robots.clone().unwrap_or_else(crate::conform::default_robots);
    let work = a.out_dir("conform");
    outln!(
        "conform: robots {} on chains of {} (law `{}`)",
        robots.display(),
        scenario.agents,
        wavechain_agent::law::LawSpec::new(
            &scenario.law.kind,
            scenario.law.params.iter().map(|(k, v)| (k.clone(), *v)).collect()
        )
        .to_text()
    );
    let checks = crate::conform::conform(&scenario, &robots, &work);
    let _ = std::fs::remove_dir(&work);
    if crate::conform::print_table(&checks) {
        Ok(())
    } else {
        let first = checks.iter().find_map(|c| c.failure.as_ref().map(|f| format!("{} / {}: {f}", c.case, c.check)));
        Err(CliError::from(anyhow::anyhow!(
            "{} does not conform to the robot protocol: {}",
            robots.display(),
            first.unwrap_or_default()
        )))
    }
}

fn cmd_experiment(args: &ExperimentArgs) -> Result<(), CliError> {
    let robot_bin = args.robots.robot_bin()?;
    // Validate the whole sweep before anything runs or is written.
    crate::experiment::plan(&args.sweep).map_err(CliError::bad_input)?;
    let name = args.sweep.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "sweep".into());
    let out = args.out.clone().unwrap_or_else(|| Path::new("runs").join(format!("experiment-{name}")));
    crate::experiment::run(&args.sweep, &out, &robot_bin, &args.across)?;
    Ok(())
}

fn cmd_bench(args: &BenchArgs) -> Result<(), CliError> {
    if args.link {
        outln!("machine: {} cores; {}", available_cores(), crate::bench::machine_line());
        return crate::hosts::ping::print_link_bench(args.link_samples).map_err(CliError::from);
    }
    if !args.run.across.hosts.is_empty() {
        return cmd_bench_hosts(args);
    }
    if args.only == Some(BenchOnly::Sim) {
        outln!("machine: {} cores; {}", available_cores(), crate::bench::machine_line());
        let mut rows = Vec::new();
        for &n in &args.sizes {
            let setup = bench_setup(args, n)?;
            eprintln!("bench: N = {n}, {} steps, bare loop and simulator ...", setup.steps);
            rows.push(crate::bench::bench_sim(&setup));
        }
        crate::bench::print_sim_table(&rows);
        return Ok(());
    }
    let robot_bin = args.run.robot_bin()?;
    let mut rows = Vec::new();
    outln!("machine: {} cores; {}", available_cores(), crate::bench::machine_line());
    for &n in &args.sizes {
        let setup = bench_setup(args, n)?;
        eprintln!("bench: N = {n}, {} steps ...", setup.steps);
        let opts = crate::bench::BenchOptions { pinned: args.pinned };
        rows.push(crate::bench::bench_one(&setup, &robot_bin, opts)?);
    }
    crate::bench::print_table(&rows);
    match crate::bench::transport_costs::measure(100_000) {
        Ok(c) => crate::bench::transport_costs::print(&c),
        Err(e) => eprintln!("bench: transport costs not measured: {e}"),
    }
    Ok(())
}

/// The bench's scenario at `n` robots, its duration set for `--bench-steps` steps at
/// that N (dt shrinks with N, so the duration comes from a first setup's dt).
fn bench_setup(args: &BenchArgs, n: usize) -> Result<Setup, CliError> {
    let mut a = args.run.scenario.clone();
    a.fields.set("agents", n.to_string());
    let probe = setup_of(&a)?;
    a.fields.set("duration_secs", format!("{}", probe.dt_secs * args.bench_steps as f64));
    setup_of(&a)
}

/// The host daemons `bench --hosts COUNT` may start (each is a zenoh session and a relay
/// per cut on this one machine: more only measures the machine's overload).
const BENCH_HOSTS_MAX: usize = 8;

/// `wavechain bench --hosts COUNT`: one host against a chain cut across COUNT host daemons
/// the bench starts on 127.0.0.1, at each N; then the link's round trip.
fn cmd_bench_hosts(args: &BenchArgs) -> Result<(), CliError> {
    let count = match args.run.across.hosts.as_slice() {
        [one] => one.trim().parse::<usize>().ok(),
        _ => None,
    };
    let Some(count) = count.filter(|c| (2..=BENCH_HOSTS_MAX).contains(c)) else {
        return Err(CliError::bad_input(anyhow::anyhow!(
            "bench --hosts COUNT: the bench starts COUNT host daemons on 127.0.0.1 itself (2 to {BENCH_HOSTS_MAX}); got `{}`",
            args.run.across.hosts.join(",")
        )));
    };
    if args.pinned
        || args.only.is_some()
        || args.run.across.slices.is_some()
        || args.run.across.slice_weights.is_some()
        || args.run.across.zenoh_config.is_some()
    {
        return Err(CliError::bad_input(anyhow::anyhow!(
            "bench --hosts: --pinned, --only, --slices, --slice-weights and --zenoh-config do not apply (equal slices on 127.0.0.1)"
        )));
    }
    let mut setups = Vec::new();
    for &n in &args.sizes {
        let setup = bench_setup(args, n)?;
        if n < count {
            return Err(CliError::bad_input(anyhow::anyhow!(
                "bench --hosts {count}: N = {n} has fewer robots than hosts"
            )));
        }
        setups.push(setup);
    }
    // Ctrl-C and SIGTERM end the runs cleanly (the daemons are stopped on the way out).
    crate::signals::install_handlers(true);
    let dir = args.run.scenario.out_dir("bench");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let exe = std::env::current_exe().context("locating the wavechain binary")?;
    outln!("machine: {} cores; {}", available_cores(), crate::bench::machine_line());
    let hosts = crate::bench::hosts::LocalHosts::start(&exe, count, &dir).context("starting the host daemons")?;
    eprintln!("bench: {count} host daemons at {}", hosts.endpoints().join(", "));
    let mut rows = Vec::new();
    for (i, setup) in setups.iter().enumerate() {
        eprintln!("bench: N = {}, {} steps, 1 host then {count} hosts ...", setup.n_agents, setup.steps);
        let row = crate::bench::hosts::bench_hosts_one(setup, &hosts, i == 0);
        match row {
            Ok(r) => rows.push(r),
            Err(e) => {
                let code = if crate::signals::interrupted().is_some() { EXIT_INTERRUPTED } else { EXIT_FAILURE };
                drop(hosts);
                let _ = std::fs::remove_dir(&dir);
                return Err(CliError { code, error: e });
            }
        }
    }
    hosts.stop().map_err(CliError::from)?;
    crate::bench::hosts::print_table(&rows, count);
    outln!();
    crate::hosts::ping::print_link_bench(args.link_samples).map_err(CliError::from)?;
    let _ = std::fs::remove_dir(&dir);
    Ok(())
}

/// `wavechain report DIR` (and `--plots`): bad or missing files are bad input (exit 2).
pub(crate) fn cmd_report(dir: &Path) -> Result<(), CliError> {
    let written = crate::report::report(dir).map_err(|e| {
        if e.is_bad_input() {
            CliError::bad_input(e)
        } else {
            CliError::from(anyhow::Error::new(e))
        }
    })?;
    outln!("report: {} figures (PNG and SVG) in {}", written.figures.len() / 2, dir.display());
    if let Some(f) = written.report {
        outln!("  wrote {}", f.display());
    }
    Ok(())
}

fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

pub(crate) fn print_fault_summary(s: &Summary, r: &crate::faults::FaultReport) {
    let Some(f) = &s.faults else { return };
    outln!(
        "  faults: {} declared; window error faulty {:.3e} vs nominal {:.3e}; blast radius {} robots (extent {}, tolerance {})",
        r.faults.len(),
        f.faulty_window_max,
        f.nominal_window_max,
        f.blast_radius.robots,
        f.blast_radius.extent,
        f.blast_radius.tolerance
    );
    outln!(
        "  counters: dropped {}, rejected {}, stale {}; lost robots {:?}",
        r.counters.dropped,
        r.counters.rejected,
        r.counters.stale,
        f.lost
    );
    for e in r.faults.iter().filter(|e| !e.step_exact) {
        outln!("  {} fault #{}: {}", e.spec.kind.name(), e.index, e.takes_effect);
    }
    if r.trajectory_changed == Some(false) {
        outln!("  the faults had no effect: the recorded trajectory equals the fault-free run's, bit for bit");
    }
}

/// The short human summary printed at the end of a run.
pub fn print_summary(s: &Summary, dir: &Path) {
    outln!(
        "{}: {} agents, {} target, {} method, c = {}, T = {} s, dt = {:.3e} s, {} steps",
        s.mode,
        s.agents,
        s.target,
        s.method,
        s.c,
        s.t_arrive_secs,
        s.dt_secs,
        s.steps_done
    );
    outln!(
        "  error at T: max {:.3e}  rms {:.3e}   over [T, T+2/c]: max {:.3e}  rms {:.3e}",
        s.error.at_arrival_max,
        s.error.at_arrival_rms,
        s.error.window_max,
        s.error.window_rms
    );
    outln!(
        "  peak acceleration: followers {:.4}  leaders {:.4}",
        s.effort.follower_accel_max,
        s.effort.leader_accel_max
    );
    outln!(
        "  {:.3} s wall, {:.0} steps/s, {:.3e} agent-steps/s",
        s.perf.wall_secs,
        s.perf.steps_per_sec,
        s.perf.agent_steps_per_sec
    );
    outln!("  wrote {}", dir.display());
}
