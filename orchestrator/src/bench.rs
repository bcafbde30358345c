//! `wavechain bench`: the simulator, the multi-process runtime and the pipe baseline,
//! side by side in one invocation on the same machine, at each N asked for.
//!
//! Besides steps per second it prints where the time goes, per agent-step, for the
//! runtime and the pipe chain alike: counters read from outside the processes
//! ([`counters`]) over a steady-state window (10 % to 80 % of the steps), start-up
//! (spawn to step 0, with the CPU the robots and the orchestrator spent on it), memory
//! (RSS and PSS per process), and the cost of the transport's own operations measured
//! in-process ([`transport_costs`]). Both chains run unpinned and, as `run` pins the
//! robots by default (`runtime.pin`), pinned in contiguous slices per CPU too (`--pinned`
//! asks for the pinned pair with `runtime.pin = false`). `--hosts COUNT` instead
//! compares one host with a chain cut across COUNT host daemons the bench starts itself
//! ([`hosts`]). The pipe chain is [`pipes`].

pub mod counters;
pub mod hosts;
pub mod pipes;
mod table;
pub mod transport_costs;

use std::sync::atomic::Ordering;
use std::time::Instant;

use anyhow::{Context, Result};

use counters::{Counters, Memory, PerAgentStep};
pub use table::{machine_line, print_sim_table, print_table};

use crate::runtime::{LaunchOptions, RobotBin, Swarm};
use crate::setup::Setup;
use crate::sim::simulate;
use pipes::ChainRun;

/// Counters over a steady-state stretch of a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct Window {
    /// Chain steps inside the window: the slowest process's (the chain's rate).
    pub steps: f64,
    /// Every process's own steps inside the window, summed over those in `counters`.
    pub agent_steps: f64,
    pub secs: f64,
    /// Summed over the chain's processes.
    pub counters: Counters,
}

impl Window {
    pub fn steps_per_sec(&self) -> f64 {
        self.steps / self.secs.max(1e-12)
    }
    /// The counters over the steps the same processes made (see [`Probe::observe`]).
    pub fn per_agent_step(&self) -> PerAgentStep {
        PerAgentStep::of(&self.counters, self.agent_steps / self.counters.processes.max(1) as f64)
    }
}

/// The window's opening: when, every process's index in the chain, counters and steps
/// done, the observer's counters.
struct Opening {
    at: Instant,
    /// The slowest process's steps.
    step: f64,
    chain: Vec<(usize, Counters, f64)>,
    observer: Counters,
}

/// Takes the window's counters as a run goes: at the first look past 10 % of the steps
/// (the slowest process's), again at the first look past 80 % (before the end); and the
/// memory of a sample of the chain ([`Memory::of_sample`]) at one of the two,
/// [`Probe::memory_at_opening`].
pub struct Probe {
    pids: Vec<u32>,
    steps: f64,
    first: Option<Opening>,
    pub window: Option<Window>,
    /// The observer's own counters (orchestrator or pipe watcher) over the window, less
    /// its reading of the chain's counters and memory (the measurement's own cost).
    pub observer: Option<Counters>,
    /// Of a sample of the chain's processes ([`Memory::of_sample`]).
    pub memory: Option<Memory>,
    /// How long reading the memory took (it runs while the chain runs).
    pub memory_secs: f64,
}

impl Probe {
    pub fn new(pids: Vec<u32>, steps: u64) -> Probe {
        Probe { pids, steps: steps as f64, first: None, window: None, observer: None, memory: None, memory_secs: 0.0 }
    }

    /// [`memory_at_opening`] for this chain.
    pub fn memory_at_opening(&self) -> bool {
        memory_at_opening(self.pids.len(), self.steps)
    }

    fn read_memory(&mut self) {
        let t = Instant::now();
        self.memory = Some(Memory::of_sample(&self.pids));
        self.memory_secs = t.elapsed().as_secs_f64();
    }

    /// The chain's slowest process has completed `k` steps; `steps_of(j)` reads how many
    /// the chain's `j`-th process has completed now.
    ///
    /// Why each process's own steps: a process runs up to N - 1 steps ahead of the
    /// slowest (each step waits for both neighbours' previous one), and in a chain of
    /// 1000 pinned in two slices many do most of their steps before the window opens
    /// by the slowest's count (some use under 1 ms of CPU in it); counting the window's
    /// steps as N times the slowest's would put a small fraction of the true CPU on an
    /// agent-step. So the window counts, for every process present at both
    /// ends, its counters and its steps between its own two readings, and divides the
    /// one by the other; a process that ended in between drops out of both. The chain's
    /// rate over the window stays the slowest's steps over its time.
    pub fn observe(&mut self, k: f64, steps_of: &dyn Fn(usize) -> Option<f64>) {
        let me = std::process::id();
        let Some(first) = &self.first else {
            if k >= 0.1 * self.steps && k < 0.8 * self.steps {
                let at = Instant::now();
                let chain = (self.pids.iter().enumerate())
                    .filter_map(|(j, &pid)| Some((j, Counters::of_pid(pid)?, steps_of(j)?)))
                    .collect();
                if self.memory_at_opening() {
                    // A few reads' CPU, but a wait for a CPU among the robots of up to a
                    // second: the chain runs on meanwhile, the window's close comes later.
                    self.read_memory();
                }
                // After the readings: the observer's figure leaves them out.
                let observer = Counters::of_pid(me).unwrap_or_default();
                self.first = Some(Opening { at, step: k, chain, observer });
            }
            return;
        };
        if self.window.is_none() && k >= 0.8 * self.steps && k < self.steps {
            let secs = first.at.elapsed().as_secs_f64();
            // Before the chain's counters: the observer's figure leaves out reading them.
            self.observer = Counters::of_pid(me).map(|c| c - first.observer);
            let (mut counters, mut agent_steps) = (Counters::default(), 0.0);
            for &(j, before, steps_before) in &first.chain {
                if let (Some(now), Some(steps_now)) = (Counters::of_pid(self.pids[j]), steps_of(j)) {
                    counters = counters + (now - before);
                    agent_steps += steps_now - steps_before;
                }
            }
            self.window = Some(Window { steps: k - first.step, agent_steps, secs, counters });
            if !self.memory_at_opening() {
                self.read_memory();
            }
        }
    }
}

/// Whether a [`Probe`] reads the memory as the window opens rather than as it closes. A process
/// of the chain runs at most N - 1 steps ahead of the slowest (each step waits for
/// both neighbours' previous one), and the progress a probe sees is the slowest's, or
/// the middle one's: at the close (80 %) the leading ones of a chain of N >= 20 % of
/// the steps may have ended (1000 robots, 2000 steps: from a quarter to all of a sample
/// of 64), so such a chain is read at the opening (10 %),
/// inside the window; a shorter one after it, outside.
pub fn memory_at_opening(n_processes: usize, steps: f64) -> bool {
    n_processes as f64 >= 0.2 * steps
}

/// One chain run of the runtime with its measurements.
#[derive(Debug, Clone, Default)]
pub struct RuntimeRun {
    pub steps_per_sec: f64,
    pub startup_secs: f64,
    /// What the robots spent from their start (exec, or fork from the robot template) to
    /// ready (summed), and the orchestrator's CPU for the whole launch (services, board,
    /// spawning, the robot template's forking, the ready barrier).
    pub startup_robots: Counters,
    pub startup_orchestrator_cpu_secs: f64,
    /// Memory of the robots at step 0 (after launch, before the release).
    pub memory_at_start: Memory,
    pub window: Option<Window>,
    pub observer: Option<Counters>,
    pub memory: Option<Memory>,
    pub memory_secs: f64,
    /// Peak RSS a robot reported itself (VmHWM), bytes.
    pub peak_rss_per_robot: Option<u64>,
    /// Wait slices that ran out, summed over the robots (the board's `wait_timeouts`). In
    /// lockstep every one is a robot that slept a whole slice without being woken: a
    /// stall of the chain, so the expected count is 0.
    pub wait_slices_out: u64,
}

#[derive(Debug, Clone)]
pub struct BenchRow {
    pub agents: usize,
    pub steps: u64,
    /// The bare loop and the simulator ([`bench_sim`]).
    pub sim: SimRow,
    pub run: RuntimeRun,
    pub pipe: ChainRun,
    /// Both chains again, pinned in contiguous slices per CPU (with `runtime.pin`, the
    /// default, or `--pinned`).
    pub run_pinned: Option<RuntimeRun>,
    pub pipe_pinned: Option<ChainRun>,
    /// Whether `run` pins this scenario's robots (`runtime.pin`).
    pub run_pins: bool,
}

/// The bare loop and the simulator at one N (`bench --only sim`, and the first columns
/// of every bench row).
#[derive(Debug, Clone, Copy)]
pub struct SimRow {
    pub agents: usize,
    pub steps: u64,
    /// How many runs of each the figures are the best of.
    pub repeats: usize,
    /// The same Verlet chain as a bare array loop (no plan, accounting or recording).
    pub plain_steps_per_sec: f64,
    /// The simulator's stepping: its wall time less the plan tabulation.
    pub sim_steps_per_sec: f64,
    /// Seconds the simulator spent tabulating the leaders' plans (`sim::Outcome`).
    pub sim_table_secs: f64,
}

impl SimRow {
    /// The simulator's time an agent-step over the bare loop's.
    pub fn sim_over_plain(&self) -> f64 {
        self.plain_steps_per_sec / self.sim_steps_per_sec
    }

    /// The plan tabulation's share of the simulator's wall time, in percent.
    pub fn table_percent(&self) -> f64 {
        let stepping_secs = self.steps as f64 / self.sim_steps_per_sec;
        100.0 * self.sim_table_secs / (stepping_secs + self.sim_table_secs)
    }
}

/// How many times [`bench_sim`] runs the bare loop and the simulator, alternately: at
/// least [`SIM_REPEATS_MIN`] times, and on until both together have run
/// [`SIM_BUDGET_SECS`] (at most [`SIM_REPEATS_MAX`] times).
pub const SIM_REPEATS_MIN: usize = 5;
pub const SIM_REPEATS_MAX: usize = 200;
pub const SIM_BUDGET_SECS: f64 = 0.3;

/// The bare loop, then the simulator, then the plan's cost alone: each the best of
/// [`SIM_REPEATS_MIN`] or more runs, the two alternating. Why the best: at N = 100 a run is
/// a few milliseconds, so one preemption on a shared machine can double it; the fastest of
/// a few runs is the one least disturbed, and both sides get the same treatment. Why more
/// than five where runs are short: on a shared host the ratio of the best of five moves
/// by a quarter between invocations at N = 100; a budget of time gives small chains as
/// many tries as they need at a bounded cost (the counts are printed under the table).
pub fn bench_sim(setup: &Setup) -> SimRow {
    let (mut plain_steps_per_sec, mut sim_steps_per_sec, mut sim_table_secs) = (0.0f64, 0.0f64, f64::INFINITY);
    let started = std::time::Instant::now();
    let mut repeats = 0;
    while repeats < SIM_REPEATS_MIN || (repeats < SIM_REPEATS_MAX && started.elapsed().as_secs_f64() < SIM_BUDGET_SECS)
    {
        plain_steps_per_sec = plain_steps_per_sec.max(plain_loop(setup));
        let sim = simulate(setup, &mut |_| {});
        let stepping_secs = (sim.wall_secs - sim.plan_table_secs).max(1e-12);
        sim_steps_per_sec = sim_steps_per_sec.max(setup.steps as f64 / stepping_secs);
        sim_table_secs = sim_table_secs.min(sim.plan_table_secs);
        repeats += 1;
    }
    SimRow {
        agents: setup.n_agents,
        steps: setup.steps,
        repeats,
        plain_steps_per_sec,
        sim_steps_per_sec,
        sim_table_secs,
    }
}

/// What `bench_one` measures besides the defaults.
#[derive(Debug, Clone, Copy, Default)]
pub struct BenchOptions {
    /// Run the pinned pair even if `run` would not pin (`runtime.pin = false`).
    pub pinned: bool,
}

/// Bench one scenario: the steps come from the scenario (set its duration to taste).
pub fn bench_one(setup: &Setup, robot_bin: &RobotBin, opts: BenchOptions) -> Result<BenchRow> {
    let sim = bench_sim(setup);
    let exe = std::env::current_exe().context("locating the wavechain binary")?;
    let run = run_runtime(setup, robot_bin, Some(false))?;
    let pipe =
        pipes::run_chain_measured(&exe, setup.n_agents, setup.steps, false).context("running the pipe baseline")?;
    let (mut run_pinned, mut pipe_pinned) = (None, None);
    // The runtime as `run` runs it: pinned when the scenario says so (the default).
    let run_pins = setup.scenario.runtime.pin;
    if opts.pinned || run_pins {
        run_pinned = Some(run_runtime(setup, robot_bin, Some(true))?);
        pipe_pinned = Some(
            pipes::run_chain_measured(&exe, setup.n_agents, setup.steps, true)
                .context("running the pinned pipe baseline")?,
        );
    }
    Ok(BenchRow { agents: setup.n_agents, steps: setup.steps, sim, run, pipe, run_pinned, pipe_pinned, run_pins })
}

/// Launch, run and tear down the chain once, watching it from outside; `pin`: pinned in
/// contiguous slices per CPU or not at all, `None`: as the scenario's `runtime.pin` says
/// (what `run` does). The board is where `run` puts it.
fn run_runtime(setup: &Setup, robot_bin: &RobotBin, pin: Option<bool>) -> Result<RuntimeRun> {
    let opts = LaunchOptions { robot_bin: robot_bin.clone(), board_dir: None, handle_interrupts: true };
    let cpu0 = own_cpu_secs();
    let mut swarm = Swarm::launch(setup, &opts).context("starting the robots")?;
    let startup_orchestrator_cpu_secs = own_cpu_secs() - cpu0;
    let startup_secs = swarm.startup_secs();
    let pids = swarm.pids();
    let startup_robots = Counters::of_pids(&pids);
    let memory_at_start = Memory::of_pids(&pids);
    match pin {
        Some(true) => {
            crate::affinity::pin_chain(&pids);
        }
        Some(false) => {
            crate::affinity::unpin_chain(&pids);
        }
        None => {}
    }
    let mut probe = Probe::new(pids, setup.steps);
    // A second mapping of the run board, to read each robot's steps while `run_to_end`
    // holds the swarm (it stays readable after the last robot out removes the file).
    let board = wavechain_agent::board::Board::open(swarm.board_path()).context("opening the run board")?;
    let steps_of = |j: usize| (j < board.n_agents()).then(|| board.slot(j).progress.load(Ordering::Acquire) as f64);
    swarm.run_to_end(&mut |k| probe.observe(k as f64, &steps_of)).context("running the chain")?;
    let run_secs = swarm.running_secs();
    let peak_rss_per_robot = swarm.peak_rss_bytes_per_agent();
    let (_, _, wait_slices_out) = swarm.counters();
    swarm.shutdown();
    Ok(RuntimeRun {
        steps_per_sec: setup.steps as f64 / run_secs.max(1e-12),
        startup_secs,
        startup_robots,
        startup_orchestrator_cpu_secs,
        memory_at_start,
        window: probe.window,
        observer: probe.observer,
        memory: probe.memory,
        memory_secs: probe.memory_secs,
        peak_rss_per_robot,
        wait_slices_out,
    })
}

/// User + system CPU seconds of this process (all threads) and of its reaped children:
/// over a launch, the only child reaped is the robot template (the robots are reaped at
/// the end of the run), so a launch's difference counts the template's forking too.
fn own_cpu_secs() -> f64 {
    let of = |who| {
        // SAFETY: getrusage fills the struct for our own process or its reaped children.
        let ru = unsafe {
            let mut ru: libc::rusage = std::mem::zeroed();
            libc::getrusage(who, &mut ru);
            ru
        };
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        tv(ru.ru_utime) + tv(ru.ru_stime)
    };
    of(libc::RUSAGE_SELF) + of(libc::RUSAGE_CHILDREN)
}

/// Steps per second of the bare chain: velocity Verlet over plain arrays, leaders fixed,
/// the same law function; the floor the simulator is compared with. Compiled for AVX2
/// where the simulator's loops are ([`crate::sim::wide`]), so the two are compared in the
/// same instruction set.
pub fn plain_loop(setup: &Setup) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if crate::sim::wide::avx2() {
        // SAFETY: `wide::avx2` says the CPU has AVX2.
        return unsafe { plain_loop_avx2(setup) };
    }
    plain_loop_any(setup)
}

/// [`plain_loop_any`] compiled with AVX2.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn plain_loop_avx2(setup: &Setup) -> f64 {
    plain_loop_any(setup)
}

#[inline(always)]
fn plain_loop_any(setup: &Setup) -> f64 {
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
