//! `wavechain bench --hosts COUNT`: the same chain on one host and cut across COUNT host
//! daemons, side by side, on this machine.
//!
//! The bench starts the daemons itself ([`LocalHosts`]: `wavechain host` processes of this
//! very executable on free ports of 127.0.0.1, each `--connect`ing to the one before it,
//! each with its own work directory under the bench's output directory), then at each N
//! runs the scenario once through the one-host runtime and once across the daemons (the
//! same pre-flight and supervision as `run --hosts`: [`hosts::assign::assign`] and
//! [`hosts::run::run_to_end`], without writing a run directory). Both sides spawn the
//! robots as this executable (a host daemon always does), so the only difference is the
//! cut. Per N it prints steps/s, agent-steps/s, start-up, the ratio of the two, and the
//! cut robots' per-step wait at each cut as the hosts measured it (`hosts::relay`).
//!
//! Whatever happens (an error, a panic, SIGINT/SIGTERM), [`LocalHosts`]'s drop stops the
//! daemons (SIGTERM, a bounded wait, then SIGKILL), and each daemon was started with a
//! parent-death SIGTERM, so even a SIGKILLed bench takes them down; what their runs left
//! in `/dev/shm` or as boards is waited for (bounded) and removed.
//!
//! [`hosts::assign::assign`]: crate::hosts::assign::assign
//! [`hosts::run::run_to_end`]: crate::hosts::run::run_to_end

use std::fs::File;
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use rustix::process::{kill_process, Pid, Signal};

use super::RuntimeRun;
use crate::hosts::assign::{assign, HostsRequest};
use crate::hosts::protocol::LinkLatency;
use crate::hosts::run::run_to_end;
use crate::hosts::session::free_local_port;
use crate::hosts::tls::TempKeys;
use crate::hosts::HostError;
use crate::runtime::RobotBin;
use crate::setup::Setup;
use crate::summary::HostSummary;

/// How long a daemon may take to listen after it was spawned.
const LISTEN_WITHIN: Duration = Duration::from_secs(60);
/// How long the daemons may take to exit after SIGTERM (a daemon stops its slice first).
const STOP_WITHIN: Duration = Duration::from_secs(20);
/// How long their runs' robots may take to remove their files once the daemons are gone.
const CLEAN_WITHIN: Duration = Duration::from_secs(30);
/// How long the first assignment may retry while the daemons' sessions connect.
const CONNECTED_WITHIN: Duration = Duration::from_secs(15);

/// One `wavechain host` the bench started.
struct LocalDaemon {
    child: Child,
    endpoint: String,
    work_dir: PathBuf,
    log: PathBuf,
    /// Reaped already (its exit status taken).
    exited: bool,
}

/// Host daemons on 127.0.0.1, stopped and cleaned up on drop.
pub struct LocalHosts {
    daemons: Vec<LocalDaemon>,
    /// The orchestrator's bundle when the daemons speak mutual TLS.
    orchestrator_keys: Option<PathBuf>,
}

impl LocalHosts {
    /// Starts `count` daemons of `exe` (each connected to the previous one), work
    /// directories `dir/<tag><i>`; with `keys`, over mutual TLS as hosts `h<i>` of them;
    /// returns once each listens (bounded).
    pub fn start(exe: &Path, count: usize, dir: &Path, tag: &str, keys: Option<&TempKeys>) -> Result<LocalHosts> {
        let mut hosts = LocalHosts { daemons: Vec::new(), orchestrator_keys: keys.map(TempKeys::orchestrator_dir) };
        for i in 0..count {
            let port = free_local_port().context("choosing a free port on 127.0.0.1")?;
            let proto = if keys.is_some() { "tls" } else { "tcp" };
            let endpoint = format!("{proto}/127.0.0.1:{port}");
            let work_dir = dir.join(format!("{tag}{i}"));
            std::fs::create_dir_all(&work_dir).with_context(|| format!("creating {}", work_dir.display()))?;
            let log = work_dir.join("daemon.log");
            let err = File::create(&log).with_context(|| format!("creating {}", log.display()))?;
            let mut cmd = Command::new(exe);
            cmd.args(["host", "--listen", &endpoint]);
            if let Some(k) = keys {
                cmd.arg("--keys").arg(k.host_dir(i));
            }
            if let Some(prev) = hosts.daemons.last() {
                cmd.args(["--connect", &prev.endpoint]);
            }
            cmd.env("RUST_LOG", "warn").stdin(Stdio::null()).stdout(Stdio::null()).stderr(err);
            // SAFETY: one prctl between fork and exec (async-signal-safe, no allocation):
            // the daemon gets SIGTERM (a clean stop) if this process dies without stopping
            // it, even by SIGKILL.
            unsafe {
                cmd.pre_exec(|| {
                    rustix::process::set_parent_process_death_signal(Some(Signal::TERM)).map_err(std::io::Error::from)
                });
            }
            let child =
                cmd.spawn().with_context(|| format!("starting `{} host --listen {endpoint}`", exe.display()))?;
            hosts.daemons.push(LocalDaemon { child, endpoint, work_dir, log, exited: false });
            let d = hosts.daemons.last_mut().ok_or_else(|| anyhow!("no daemon"))?;
            d.wait_listening(port)?;
        }
        Ok(hosts)
    }

    pub fn endpoints(&self) -> Vec<String> {
        self.daemons.iter().map(|d| d.endpoint.clone()).collect()
    }

    /// Stops every daemon and checks that nothing of theirs is left; the error says what
    /// was (it was removed anyway).
    pub fn stop(mut self) -> Result<()> {
        let left = self.stop_all();
        if left.is_empty() {
            Ok(())
        } else {
            Err(anyhow!("the host daemons left {} (removed): {}", left.len(), left.join(", ")))
        }
    }

    /// SIGTERM every daemon, wait (bounded), SIGKILL what is left, reap; then wait
    /// (bounded) for their runs' files and remove what remains. Returns what had to be
    /// removed (or killed). Idempotent.
    fn stop_all(&mut self) -> Vec<String> {
        let mut left = Vec::new();
        for d in self.daemons.iter_mut().filter(|d| !d.exited) {
            // Our own child, not yet reaped: the pid cannot have been reused.
            if let Some(pid) = Pid::from_raw(d.child.id() as i32) {
                let _ = kill_process(pid, Signal::TERM);
            }
        }
        let until = Instant::now() + STOP_WITHIN;
        while self.daemons.iter_mut().any(|d| !d.reaped()) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(20));
        }
        for d in self.daemons.iter_mut().filter(|d| !d.exited) {
            left.push(format!("daemon {} (killed after {} s)", d.endpoint, STOP_WITHIN.as_secs()));
            let _ = d.child.kill();
            let _ = d.child.wait();
            d.exited = true;
        }
        // A daemon's domains are tagged with its pid; its robots remove their files as
        // they go (the last one out), also when the daemon was killed.
        let tags: Vec<String> =
            self.daemons.iter().map(|d| format!("{}{}-", crate::runtime::TAG_BASE, d.child.id())).collect();
        let until = Instant::now() + CLEAN_WITHIN;
        // The boards are in /dev/shm too (`wc_<tag>.board`).
        let mut files = shm_files_with(&tags);
        while !files.is_empty() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(100));
            files = shm_files_with(&tags);
        }
        for f in files {
            let removed = if f.is_dir() { std::fs::remove_dir_all(&f) } else { std::fs::remove_file(&f) };
            left.push(format!("{}{}", f.display(), if removed.is_err() { " (not removable)" } else { "" }));
        }
        for d in self.daemons.drain(..) {
            let _ = std::fs::remove_file(&d.log);
            let _ = std::fs::remove_dir(&d.work_dir);
        }
        left
    }
}

impl Drop for LocalHosts {
    fn drop(&mut self) {
        for what in self.stop_all() {
            eprintln!("bench: cleaned up after the host daemons: {what}");
        }
    }
}

impl LocalDaemon {
    /// Whether it has exited (reaping it if so).
    fn reaped(&mut self) -> bool {
        if !self.exited && matches!(self.child.try_wait(), Ok(Some(_)) | Err(_)) {
            self.exited = true;
        }
        self.exited
    }

    fn wait_listening(&mut self, port: u16) -> Result<()> {
        let until = Instant::now() + LISTEN_WITHIN;
        while TcpStream::connect_timeout(&([127, 0, 0, 1], port).into(), Duration::from_millis(200)).is_err() {
            if let Ok(Some(status)) = self.child.try_wait() {
                self.exited = true;
                bail!("`wavechain host --listen {}` exited ({status}): {}", self.endpoint, self.log_tail());
            }
            if crate::signals::interrupted().is_some() {
                bail!("interrupted while starting the host daemons");
            }
            if Instant::now() >= until {
                bail!(
                    "`wavechain host --listen {}` did not listen within {} s",
                    self.endpoint,
                    LISTEN_WITHIN.as_secs()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Ok(())
    }

    fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(5)..].join(" | ")
    }
}

/// Files and directories of iceoryx2 whose name holds one of `tags`.
fn shm_files_with(tags: &[String]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in ["/dev/shm", "/dev/shm/wc-iox2", "/dev/shm/wc-iox2/nodes", "/dev/shm/wc-iox2/services"] {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if tags.iter().any(|t| name.contains(t.as_str())) {
                    out.push(e.path());
                }
            }
        }
    }
    out
}

/// One chain across the daemons.
#[derive(Debug, Clone)]
pub struct AcrossRun {
    pub steps_per_sec: f64,
    /// The slowest host's start-up (assignment to every robot and relay connected).
    pub startup_secs: f64,
    /// The whole pre-flight: reach, check and assign every host.
    pub assign_secs: f64,
    pub hosts: Vec<HostSummary>,
}

impl AcrossRun {
    /// Every cut's wait, with the host that measured it.
    pub fn links(&self) -> impl Iterator<Item = (&str, &LinkLatency)> {
        self.hosts.iter().flat_map(|h| h.links.iter().map(move |l| (h.host.as_str(), l)))
    }

    /// The cut side with the longest median wait (the one that paces the chain).
    pub fn worst_link(&self) -> Option<&LinkLatency> {
        self.links().map(|(_, l)| l).max_by(|a, b| a.median_us.total_cmp(&b.median_us))
    }
}

/// One N, both ways.
#[derive(Debug, Clone)]
pub struct HostsRow {
    pub agents: usize,
    pub steps: u64,
    pub one_host: RuntimeRun,
    /// Across the daemons over plain TCP (loopback).
    pub across: AcrossRun,
    /// Across the daemons over mutual TLS.
    pub across_tls: AcrossRun,
}

impl HostsRow {
    pub fn ratio(&self) -> f64 {
        self.across.steps_per_sec / self.one_host.steps_per_sec.max(1e-12)
    }
}

/// The scenario at one N: once on one host (as `run` would, pinning as the scenario says),
/// once across the plain-TCP daemons, once across the TLS daemons.
pub fn bench_hosts_one(setup: &Setup, hosts: &LocalHosts, tls_hosts: &LocalHosts, first: bool) -> Result<HostsRow> {
    let one_host = super::run_runtime(setup, &RobotBin::SelfExe, None).context("the one-host run of the bench")?;
    let across = run_across(setup, hosts, first).context("the run across hosts of the bench")?;
    let across_tls = run_across(setup, tls_hosts, first).context("the run across hosts over TLS of the bench")?;
    Ok(HostsRow { agents: setup.n_agents, steps: setup.steps, one_host, across, across_tls })
}

fn run_across(setup: &Setup, hosts: &LocalHosts, first: bool) -> Result<AcrossRun> {
    let req =
        HostsRequest { endpoints: hosts.endpoints(), keys: hosts.orchestrator_keys.clone(), ..HostsRequest::default() };
    let run = format!("wcbench-{}-{}", std::process::id(), setup.n_agents);
    let t0 = Instant::now();
    // The daemons connect to each other in the background: the first assignment may find
    // them not connected yet (bounded retry, the first time only).
    let assigned = loop {
        match assign(setup, &req, &run) {
            Ok(a) => break a,
            Err(HostError::Discovery(e)) if first && e.contains("not connected") && t0.elapsed() < CONNECTED_WITHIN => {
                std::thread::sleep(Duration::from_millis(200));
            }
            Err(e) => return Err(anyhow!(e).context("assigning the slices")),
        }
    };
    let assign_secs = t0.elapsed().as_secs_f64();
    let outcome = run_to_end(setup, &assigned, &mut |_| {});
    // Every host's robots stop and its resources go, whatever happened.
    assigned.release_all();
    let c = outcome.finished().map_err(|e| anyhow!(e))?;
    Ok(AcrossRun {
        steps_per_sec: setup.steps as f64 / c.wall_secs.max(1e-12),
        startup_secs: c.hosts.iter().map(|h| h.startup_secs).fold(0.0, f64::max),
        assign_secs,
        hosts: c.hosts,
    })
}

pub fn print_table(rows: &[HostsRow], n_hosts: usize) {
    outln!();
    outln!(
        "== 1 host vs {n_hosts} host daemons on 127.0.0.1 (zenoh across each cut); st/s = steps/s of the whole chain =="
    );
    outln!(
        "{:>6} {:>6} | {:>9} {:>10} {:>7} | {:>9} {:>10} {:>7} {:>8} | {:>6} | {:>15}",
        "N",
        "steps",
        "1h st/s",
        "ag-st/s",
        "start s",
        format!("{n_hosts}h st/s"),
        "ag-st/s",
        "start s",
        "assign s",
        "ratio",
        "cut wait med/p99"
    );
    for r in rows {
        let n = r.agents as f64;
        let wait = r.across.worst_link().map_or("-".into(), |l| format!("{:.0} / {:.0} us", l.median_us, l.p99_us));
        outln!(
            "{:>6} {:>6} | {:>9.0} {:>10.3e} {:>7.2} | {:>9.0} {:>10.3e} {:>7.2} {:>8.2} | {:>5.0}% | {:>15}",
            r.agents,
            r.steps,
            r.one_host.steps_per_sec,
            r.one_host.steps_per_sec * n,
            r.one_host.startup_secs,
            r.across.steps_per_sec,
            r.across.steps_per_sec * n,
            r.across.startup_secs,
            r.across.assign_secs,
            100.0 * r.ratio(),
            wait,
        );
    }
    outln!("  ratio: {n_hosts}-host steps/s over 1-host steps/s (target: >= 80 % at N = 1000)");
    outln!("  start s: spawn to step 0 (across hosts: the slowest host's); assign s: the whole pre-flight");
    outln!("  cut wait: the slowest cut side's median / p99 per-step wait (below)");
    outln!();
    outln!("== per-step wait of each cut robot for its remote neighbour's state (as its host measured it) ==");
    outln!(
        "{:>6} {:<22} {:>15} | {:>9} {:>9} {:>9} {:>9} {:>8}",
        "N",
        "host",
        "robot <- remote",
        "median us",
        "p99 us",
        "max us",
        "mean us",
        "samples"
    );
    for r in rows {
        for (host, l) in r.across.links() {
            outln!(
                "{:>6} {:<22} {:>15} | {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8}",
                r.agents,
                host,
                format!("{} <- {}", l.to, l.from),
                l.median_us,
                l.p99_us,
                l.max_us,
                l.mean_us,
                l.samples
            );
        }
    }
    outln!("  from the relay forwarding the robot's step-k state to it handing the neighbour's step-k state");
    outln!("  back (one host's clock): the link's round trip plus the other side's step");
    outln!();
    outln!("== {n_hosts} host daemons: plain TCP (loopback) vs mutual TLS with the hosts' access control ==");
    outln!(
        "{:>6} | {:>10} {:>10} {:>8} | {:>17} {:>17}",
        "N",
        "TCP st/s",
        "TLS st/s",
        "TLS/TCP",
        "TCP cut wait med",
        "TLS cut wait med"
    );
    for r in rows {
        let med = |a: &AcrossRun| a.worst_link().map_or("-".into(), |l| format!("{:.0} us", l.median_us));
        outln!(
            "{:>6} | {:>10.0} {:>10.0} {:>7.0}% | {:>17} {:>17}",
            r.agents,
            r.across.steps_per_sec,
            r.across_tls.steps_per_sec,
            100.0 * r.across_tls.steps_per_sec / r.across.steps_per_sec.max(1e-12),
            med(&r.across),
            med(&r.across_tls)
        );
    }
    outln!("  same scenario, same daemons' build, in this invocation (target: TLS within 10 % of TCP at N = 1000)");
}
