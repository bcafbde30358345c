//! The scenario every command starts from: a file and/or a preset, one flag per
//! top-level field, dotted flags for nested ones, `--set`, `--fault`, and where the
//! output goes.

use std::path::{Path, PathBuf};

use clap::Args;
use wavechain_config::{Scenario, Source};

use crate::error::CliError;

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
    /// Publish the chain as the ROS 2 node `wavechain` (`run`, `simulate`; the same as
    /// `--ros2.enabled true`; the `[ros2]` table and `--ros2.*` flags set the rest; see
    /// docs/ros2.md) and write trajectory.ros2.mcap.
    #[arg(long)]
    pub ros2: bool,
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
        let mut overrides = Vec::new();
        if self.ros2 {
            overrides.push(("ros2.enabled".to_string(), "true".to_string()));
        }
        overrides.extend(self.fields.values.iter().cloned());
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

    /// Load and validate the scenario of a command that does not publish on ROS 2: one
    /// with `ros2.enabled` (`--ros2`, `[ros2] enabled = true`) is refused.
    pub fn load_without_ros2(&self, command: &str) -> Result<Scenario, CliError> {
        let s = self.load()?;
        refuse_ros2(&s, command)?;
        Ok(s)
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

/// `ros2.enabled` in a command that does not publish on ROS 2: exit 2, naming those that do.
pub fn refuse_ros2(s: &Scenario, command: &str) -> Result<(), CliError> {
    if s.ros2.enabled {
        return Err(CliError::bad_input(anyhow::anyhow!(
            "ros2.enabled (--ros2): `{command}` does not publish on ROS 2; `run`, `simulate` and `replay --ros2` do"
        )));
    }
    Ok(())
}
