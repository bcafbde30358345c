//! `wavechain bench`: the simulator, the runtime and a plain-pipes chain side by side,
//! the link alone (`--link`), or a chain across local host daemons (`--hosts COUNT`).

use anyhow::Context;

use super::{setup_of, BenchArgs, BenchOnly};
use crate::error::{CliError, EXIT_FAILURE, EXIT_INTERRUPTED};
use crate::setup::Setup;

pub(super) fn cmd_bench(args: &BenchArgs) -> Result<(), CliError> {
    // Every form of the bench, `--link` and `--hosts` too (a scenario's own
    // `ros2.enabled` is refused where the scenario is loaded).
    if args.run.scenario.ros2 {
        return Err(CliError::bad_input(anyhow::anyhow!(
            "--ros2: `bench` does not publish on ROS 2; `run`, `simulate` and `replay --ros2` do"
        )));
    }
    if args.link {
        outln!("machine: {} cores; {}", available_cores(), crate::bench::machine_line());
        return crate::hosts::ping::print_link_bench(args.link_samples, &std::env::temp_dir()).map_err(CliError::from);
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
    let probe = Setup::new(a.load_without_ros2("bench")?).map_err(CliError::bad_input)?;
    a.fields.set("duration_secs", format!("{}", probe.dt_secs * args.bench_steps as f64));
    setup_of(&a)
}

/// The host daemons `bench --hosts COUNT` may start (each is a zenoh session and a relay
/// per cut on this one machine: more only measures the machine's overload).
const BENCH_HOSTS_MAX: usize = 8;

/// `wavechain bench --hosts COUNT`: one host against a chain cut across COUNT host daemons
/// the bench starts on 127.0.0.1, at each N; then the link's round trip.
pub(super) fn cmd_bench_hosts(args: &BenchArgs) -> Result<(), CliError> {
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
        || args.run.across.keys.is_some()
        || args.run.across.insecure_plain_tcp
    {
        return Err(CliError::bad_input(anyhow::anyhow!(
            "bench --hosts: --pinned, --only, --slices, --slice-weights, --zenoh-config, --keys and --insecure-plain-tcp do not apply (equal slices on 127.0.0.1, keys of its own)"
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
    let keys = crate::hosts::tls::TempKeys::make(&dir, count).context("making the bench's keys")?;
    let hosts =
        crate::bench::hosts::LocalHosts::start(&exe, count, &dir, "host", None).context("starting the host daemons")?;
    let tls_hosts = crate::bench::hosts::LocalHosts::start(&exe, count, &dir, "tls-host", Some(&keys))
        .context("starting the TLS host daemons")?;
    eprintln!(
        "bench: {count} host daemons at {}, and over TLS at {}",
        hosts.endpoints().join(", "),
        tls_hosts.endpoints().join(", ")
    );
    let mut rows = Vec::new();
    for (i, setup) in setups.iter().enumerate() {
        eprintln!("bench: N = {}, {} steps, 1 host then {count} hosts ...", setup.n_agents, setup.steps);
        let row = crate::bench::hosts::bench_hosts_one(setup, &hosts, &tls_hosts, i == 0);
        match row {
            Ok(r) => rows.push(r),
            Err(e) => {
                let code = if crate::signals::interrupted().is_some() { EXIT_INTERRUPTED } else { EXIT_FAILURE };
                drop(hosts);
                drop(tls_hosts);
                drop(keys);
                let _ = std::fs::remove_dir(&dir);
                return Err(CliError { code, error: e });
            }
        }
    }
    hosts.stop().map_err(CliError::from)?;
    tls_hosts.stop().map_err(CliError::from)?;
    drop(keys);
    crate::bench::hosts::print_table(&rows, count);
    outln!();
    crate::hosts::ping::print_link_bench(args.link_samples, &dir).map_err(CliError::from)?;
    let _ = std::fs::remove_dir(&dir);
    Ok(())
}

fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
