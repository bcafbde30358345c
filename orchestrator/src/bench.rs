//! `wavechain bench`: the simulator, the multi-process runtime and the pipe baseline,
//! side by side in one invocation on the same machine, at each N asked for.

use std::path::Path;

use anyhow::{Context, Result};

use crate::runtime::{LaunchOptions, RobotBin, Swarm};
use crate::setup::Setup;
use crate::sim::simulate;

#[derive(Debug, Clone)]
pub struct BenchRow {
    pub agents: usize,
    pub steps: u64,
    /// The same Verlet chain as a bare array loop (no plan, accounting or recording).
    pub plain_steps_per_sec: f64,
    pub sim_steps_per_sec: f64,
    pub run_steps_per_sec: f64,
    pub run_startup_secs: f64,
    pub run_rss_bytes_per_agent: Option<u64>,
    pub pipe_steps_per_sec: f64,
}

/// Bench one scenario: the steps come from the scenario (set its duration to taste).
pub fn bench_one(setup: &Setup, robot_bin: &RobotBin, work_dir: &Path) -> Result<BenchRow> {
    let plain = plain_loop(setup);
    let sim = simulate(setup, &mut |_| {});
    let opts =
        LaunchOptions { robot_bin: robot_bin.clone(), work_dir: work_dir.to_path_buf(), handle_interrupts: true };
    let mut swarm = Swarm::launch(setup, &opts).context("starting the robots")?;
    let startup = swarm.startup_secs();
    swarm.run_to_end(&mut |_| {}).context("running the chain")?;
    let run_secs = swarm.running_secs();
    let rss = swarm.peak_rss_bytes_per_agent();
    swarm.shutdown();
    let exe = std::env::current_exe().context("locating the wavechain binary")?;
    let pipe = crate::pipes::run_chain(&exe, setup.n_agents, setup.steps).context("running the pipe baseline")?;
    Ok(BenchRow {
        agents: setup.n_agents,
        steps: setup.steps,
        plain_steps_per_sec: plain,
        sim_steps_per_sec: setup.steps as f64 / sim.wall_secs.max(1e-12),
        run_steps_per_sec: setup.steps as f64 / run_secs.max(1e-12),
        run_startup_secs: startup,
        run_rss_bytes_per_agent: rss,
        pipe_steps_per_sec: pipe,
    })
}

/// Steps per second of the bare chain: velocity Verlet over plain arrays, leaders fixed,
/// the same law function; the floor the simulator is compared with.
pub fn plain_loop(setup: &Setup) -> f64 {
    use wavechain_agent::law::paper;
    let n = setup.n_agents;
    let dt = setup.dt_secs;
    let mut x: Vec<[f64; 3]> = setup.start_position.clone();
    let mut v = vec![[0.0f64; 3]; n];
    let mut a = vec![[0.0f64; 3]; n];
    let t0 = std::time::Instant::now();
    for _ in 0..setup.steps {
        for j in 1..n - 1 {
            for i in 0..3 {
                v[j][i] += 0.5 * dt * a[j][i];
                x[j][i] += dt * v[j][i];
            }
        }
        for j in 1..n - 1 {
            a[j] = paper(setup.gain, x[j - 1].into(), x[j].into(), x[j + 1].into(), setup.forcing[j].into()).into();
            for i in 0..3 {
                v[j][i] += 0.5 * dt * a[j][i];
            }
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    std::hint::black_box(&x);
    setup.steps as f64 / secs.max(1e-12)
}

pub fn print_table(rows: &[BenchRow]) {
    println!(
        "{:>6} {:>6} | {:>12} {:>12} {:>6} | {:>9} {:>12} {:>8} {:>9} {:>9} | {:>9} {:>12}",
        "N",
        "steps",
        "plain ag-st/s",
        "sim ag-st/s",
        "plain/sim",
        "run st/s",
        "run ag-st/s",
        "vs pipes",
        "startup s",
        "RSS MB",
        "pipe st/s",
        "pipe ag-st/s"
    );
    for r in rows {
        let n = r.agents as f64;
        println!(
            "{:>6} {:>6} | {:>12.3e} {:>12.3e} {:>8.1}x | {:>9.0} {:>12.3e} {:>7.0}% {:>9.2} {:>9} | {:>9.0} {:>12.3e}",
            r.agents,
            r.steps,
            r.plain_steps_per_sec * n,
            r.sim_steps_per_sec * n,
            r.plain_steps_per_sec / r.sim_steps_per_sec,
            r.run_steps_per_sec,
            r.run_steps_per_sec * n,
            100.0 * r.run_steps_per_sec / r.pipe_steps_per_sec,
            r.run_startup_secs,
            r.run_rss_bytes_per_agent.map_or("-".into(), |b| format!("{:.2}", b as f64 / 1e6)),
            r.pipe_steps_per_sec,
            r.pipe_steps_per_sec * n,
        );
    }
}

/// The CPU model, from /proc/cpuinfo.
pub fn machine_line() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}
