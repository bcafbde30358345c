//! The bench's tables: speed, where the time goes per agent-step, start-up and memory.

use super::counters::{self, Counters, MEMORY_SAMPLE};
use super::{memory_at_opening, BenchRow, SimRow, Window};

fn mb(b: u64, n: u64) -> f64 {
    b as f64 / n.max(1) as f64 / 1e6
}

/// The three tables of a bench invocation, one row (or a pinned pair) per N.
pub fn print_table(rows: &[BenchRow]) {
    print_speed(rows);
    print_per_agent_step(rows);
    print_startup_and_memory(rows);
}

/// Steps per second: the bare loop, the simulator, the runtime and the pipe chain.
fn print_speed(rows: &[BenchRow]) {
    outln!();
    outln!("== speed (steps/s of the whole chain; ag-st/s = agent-steps/s) ==");
    outln!(
        "{:>6} {:>6} | {:>12} {:>12} {:>9} {:>8} | {:>9} {:>8} {:>9} {:>8} | {:>9} {:>9}",
        "N",
        "steps",
        "plain ag-st/s",
        "sim ag-st/s",
        "sim/plain",
        "table %",
        "run st/s",
        "vs pipes",
        "steady",
        "vs pipes",
        "pipe st/s",
        "steady"
    );
    for r in rows {
        let n = r.agents as f64;
        let steady = |w: &Option<Window>| w.map(|w| w.steps_per_sec());
        let (rs, ps) = (steady(&r.run.window), steady(&r.pipe.window));
        let fmt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.0}"));
        let pct =
            |a: Option<f64>, b: Option<f64>| a.zip(b).map_or("-".into(), |(a, b)| format!("{:.0}%", 100.0 * a / b));
        outln!(
            "{:>6} {:>6} | {:>12.3e} {:>12.3e} {:>8.2}x {:>7.0}% | {:>9.0} {:>7.0}% {:>9} {:>8} | {:>9.0} {:>9}",
            r.agents,
            r.steps,
            r.sim.plain_steps_per_sec * n,
            r.sim.sim_steps_per_sec * n,
            r.sim.sim_over_plain(),
            r.sim.table_percent(),
            r.run.steps_per_sec,
            100.0 * r.run.steps_per_sec / r.pipe.steps_per_sec,
            fmt(rs),
            pct(rs, ps),
            r.pipe.steps_per_sec,
            fmt(ps),
        );
        if let (Some(rp), Some(pp)) = (&r.run_pinned, &r.pipe_pinned) {
            let (rs, ps) = (steady(&rp.window), steady(&pp.window));
            outln!(
                "{:>6} {:>6} | {:>12} {:>12} {:>9} {:>8} | {:>9.0} {:>7.0}% {:>9} {:>8} | {:>9.0} {:>9}   (pinned)",
                r.agents,
                r.steps,
                "",
                "",
                "",
                "",
                rp.steps_per_sec,
                100.0 * rp.steps_per_sec / pp.steps_per_sec,
                fmt(rs),
                pct(rs, ps),
                pp.steps_per_sec,
                fmt(ps),
            );
        }
    }
    print_sim_notes(rows.iter().map(|r| (r.agents, r.sim.repeats)));
    outln!("  steady: steps/s between 10 % and 80 % of the steps (no start wave, no tail)");
    print_as_run(rows);
}

/// Where the time goes per agent-step over the steady window (the processes' counters).
fn print_per_agent_step(rows: &[BenchRow]) {
    outln!();
    outln!("== per agent-step, steady window (summed over the chain's processes) ==");
    outln!(
        "{:>6} {:>8} | {:>8} {:>8} {:>6} | {:>7} {:>7} {:>7} {:>7} | {:>11}",
        "N",
        "chain",
        "CPU us",
        "runq us",
        "sys %",
        "vol cs",
        "invol",
        "migr",
        "minflt",
        "observer us"
    );
    for r in rows {
        let mut lines: Vec<(&str, Option<Window>, Option<Counters>)> =
            vec![("runtime", r.run.window, r.run.observer), ("pipes", r.pipe.window, None)];
        if let (Some(rp), Some(pp)) = (&r.run_pinned, &r.pipe_pinned) {
            lines.push(("run pin", rp.window, rp.observer));
            lines.push(("pipe pin", pp.window, None));
        }
        for (name, w, obs) in lines {
            let Some(w) = w else {
                outln!("{:>6} {:>8} | (run too short for a window)", r.agents, name);
                continue;
            };
            let p = w.per_agent_step();
            let obs = obs.map_or("-".into(), |o| format!("{:.2}", o.cpu_ns as f64 / 1e3 / w.steps.max(1.0)));
            outln!(
                "{:>6} {:>8} | {:>8.2} {:>8.2} {:>5.0}% | {:>7.3} {:>7.3} {:>7} {:>7.3} | {:>11}",
                r.agents,
                name,
                p.cpu_us,
                p.runqueue_us,
                100.0 * p.system_share,
                p.voluntary,
                p.involuntary,
                p.migrations.map_or("-".into(), |m| format!("{m:.3}")),
                p.minor_faults,
                obs,
            );
        }
    }
    outln!("  CPU: on-CPU time (schedstat); runq: time runnable but waiting for a CPU; sys: kernel share");
    outln!(
        "  vol/invol: context switches (sleeps / preemptions); observer: orchestrator CPU per chain step (its \
         reading of these counters and the memory left out)"
    );
    let slices: Vec<String> = rows
        .iter()
        .map(|r| {
            let pinned = r.run_pinned.as_ref().map_or(String::new(), |p| format!(", pinned {}", p.wait_slices_out));
            format!("N = {}: {}{pinned}", r.agents, r.run.wait_slices_out)
        })
        .collect();
    outln!("  robots' wait slices that ran out (each a robot asleep a whole slice, unwoken): {}", slices.join("; "));
}

/// Start-up (spawn to step 0) and memory per robot.
fn print_startup_and_memory(rows: &[BenchRow]) {
    outln!();
    outln!("== start-up (spawn to step 0) and memory per robot (MB) ==");
    outln!(
        "{:>6} | {:>9} {:>11} {:>10} {:>8} | {:>6} {:>6} {:>6} {:>6} {:>6} {:>7} | {:>9} {:>6} {:>6}",
        "N",
        "startup s",
        "robot CPU ms",
        "orch CPU s",
        "faults",
        "RSS",
        "PSS",
        "anon",
        "file",
        "shmem",
        "PSS@0",
        "pipe st s",
        "RSS",
        "PSS"
    );
    let mut missed = Vec::new();
    for r in rows {
        let su = &r.run.startup_robots;
        let np = su.processes.max(1) as f64;
        let (m0, mem) = (&r.run.memory_at_start, r.run.memory.unwrap_or_default());
        let pm = r.pipe.memory.unwrap_or_default();
        let m = mem.per_process_mb();
        let pmp = pm.per_process_mb();
        // A reading that found no live process (the watcher was late and the chain had
        // ended) is no figure: "-", not 0.
        let (mem_read, pipe_read) = (mem.processes > 0, pm.processes > 0);
        let f = |v: f64, read: bool| if read { format!("{v:.2}") } else { "-".to_owned() };
        if !mem_read || !pipe_read {
            missed.push(r.agents);
        }
        outln!(
            "{:>6} | {:>9.2} {:>11.1} {:>10.2} {:>8.0} | {:>6} {:>6} {:>6} {:>6} {:>6} {:>7} | {:>9.2} {:>6} {:>6}",
            r.agents,
            r.run.startup_secs,
            su.cpu_ns as f64 / 1e6 / np,
            r.run.startup_orchestrator_cpu_secs,
            su.minor_faults as f64 / np,
            f(m.rss, mem_read),
            f(m.pss, mem_read),
            f(m.pss_anon, mem_read),
            f(m.pss_file, mem_read),
            f(m.pss_shmem, mem_read),
            f(mb(m0.pss, m0.processes), m0.processes > 0),
            r.pipe.startup_secs,
            f(pmp.rss, pipe_read),
            f(pmp.pss, pipe_read),
        );
    }
    // Each launch is a sample of start-up (the robots are pinned only once all are ready,
    // so the pinned launch starts as the unpinned one does): on a shared host one launch
    // moves by a tenth, so the row's figure (the unpinned launch) is not the only one.
    let launches: Vec<String> = rows
        .iter()
        .map(|r| match &r.run_pinned {
            Some(p) => format!("N = {}: {:.2}, {:.2} s", r.agents, r.run.startup_secs, p.startup_secs),
            None => format!("N = {}: {:.2} s", r.agents, r.run.startup_secs),
        })
        .collect();
    outln!("  start-up of each launch of the robots (unpinned, pinned): {}", launches.join("; "));
    if !missed.is_empty() {
        outln!(
            "  -: not read (N = {missed:?}): when the watcher read the memory, no process of its sample was \
             running any more (it came late); PSS@0 is read before the release"
        );
    }
    outln!(
        "  robot CPU / faults: per robot from its start (exec, or fork from the robot template) to ready; \
         orch CPU: the orchestrator's whole launch (the template's forking included)"
    );
    outln!(
        "  RSS, PSS (= anon + file + shmem): per robot, read while the chain runs from up to {MEMORY_SAMPLE} robots \
         spread along the chain (all of a chain of up to {}), as the window closes, or as it opens for a chain of N >= \
         20 % of the steps (whose leading robots may have ended by the close); PSS@0: all of them at step 0",
        2 * MEMORY_SAMPLE
    );
    if let Some(r) = rows.iter().max_by_key(|r| r.agents) {
        if let Some(m) = r.run.memory {
            outln!(
                "  (at N = {}: {} of the {} sampled robots were running as the window {}, read in {:.3} s)",
                r.agents,
                m.processes,
                counters::spread_indices(r.agents, MEMORY_SAMPLE).len(),
                if memory_at_opening(r.agents, r.steps as f64) { "opened" } else { "closed" },
                r.run.memory_secs
            );
        }
    }
}

/// The runtime as `run` runs it (pinned when `runtime.pin`, the default) against the
/// pipe chain unpinned, as a chain of processes runs unless someone pins it: the
/// comparison the speed table's rows, one pair of the same pinning each, leave to the
/// reader.
fn print_as_run(rows: &[BenchRow]) {
    let ratios: Vec<String> = rows
        .iter()
        .map(|r| {
            let (how, run) = match &r.run_pinned {
                Some(p) if r.run_pins => ("pinned", p),
                _ => ("unpinned", &r.run),
            };
            format!("N = {}: {:.0} % ({how})", r.agents, 100.0 * run.steps_per_sec / r.pipe.steps_per_sec)
        })
        .collect();
    outln!("  the runtime as `run` runs it against the unpinned pipe chain: {}", ratios.join(", "));
}

/// `bench --only sim`: the speed table's first columns.
pub fn print_sim_table(rows: &[SimRow]) {
    outln!();
    outln!("== speed (ag-st/s = agent-steps/s; ns = per agent-step) ==");
    outln!(
        "{:>6} {:>6} | {:>13} {:>8} | {:>12} {:>8} | {:>9} {:>8}",
        "N",
        "steps",
        "plain ag-st/s",
        "ns",
        "sim ag-st/s",
        "ns",
        "sim/plain",
        "table %"
    );
    for r in rows {
        let n = r.agents as f64;
        outln!(
            "{:>6} {:>6} | {:>13.3e} {:>8.1} | {:>12.3e} {:>8.1} | {:>8.2}x {:>7.0}%",
            r.agents,
            r.steps,
            r.plain_steps_per_sec * n,
            1e9 / (r.plain_steps_per_sec * n),
            r.sim_steps_per_sec * n,
            1e9 / (r.sim_steps_per_sec * n),
            r.sim_over_plain(),
            r.table_percent(),
        );
    }
    print_sim_notes(rows.iter().map(|r| (r.agents, r.repeats)));
}

/// The notes under a speed table; `repeats`: per N, how many runs the figures are the
/// best of.
fn print_sim_notes(repeats: impl Iterator<Item = (usize, usize)>) {
    let repeats: Vec<String> = repeats.map(|(n, r)| format!("{r} at N = {n}")).collect();
    outln!("  plain and sim: each the best of several runs, the two alternating ({})", repeats.join(", "));
    outln!("  plain: the same Verlet chain and law over bare arrays, leaders held fixed; it skips what the");
    outln!("    simulator does per agent-step: the robot kernel's messages and receiver checks, held states,");
    outln!("    leader replay, fault and damping hooks, error windows and effort, recording every stride");
    outln!("  sim: the simulator's stepping, its wall time less the tabulation of the leaders' plans (which the");
    outln!(
        "    runtime does in its launch, before step 0); table %: that tabulation's share of the simulator's wall time"
    );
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
