//! `wavechain host`: the daemon of one machine. It opens the machine's one zenoh session,
//! declares itself alive (`wc/host/<name>/alive`), serves control requests on
//! `wc/host/<name>/ctl`, and checks every assignment before it would start a robot:
//! same build and protocol, a valid scenario, a slice that fits the chain, and a plan it
//! computes itself from the scenario with the same fingerprint as the orchestrator's.

use std::time::Duration;

use zenoh::{Session, Wait};

use super::control::{refuse_other_build, Server};
use super::protocol::{
    build_fingerprint, plan_fingerprint, Assignment, ErrorKind, HostHello, HostStatus, Phase, Reply, Request,
    PROTOCOL_VERSION,
};
use super::session::SessionSpec;
use super::slice::SliceRun;
use super::{alive, files, keys, HostError};
use crate::setup::Setup;
use wavechain_config::Scenario;

/// How to start a host daemon.
#[derive(Debug, Clone, Default)]
pub struct DaemonOptions {
    pub session: SessionSpec,
    /// The host's name (a key chunk) [default: from its first listen endpoint].
    pub name: Option<String>,
    /// Tests only: answer as a host of this build fingerprint.
    pub pretend_build: Option<String>,
    /// Where slices' run boards go [default: anonymous boards, see `runtime::LaunchOptions`].
    pub board_dir: Option<std::path::PathBuf>,
    /// The most robots one assignment may start here [default: [`default_max_robots`]].
    pub max_robots: Option<usize>,
}

/// Memory a robot process is budgeted on a host, for the default `--max-robots`: its
/// proportional share is under 0.4 MB (`docs/performance.md`), its resident set about
/// 4 MB, most of it pages every robot shares; 1 MB leaves room for a robot that shares
/// less without refusing the chains a machine runs well.
const ROBOT_BUDGET_BYTES: u64 = 1 << 20;

/// The most robots a host starts by default: as many as half its available memory holds
/// at [`ROBOT_BUDGET_BYTES`] each, and half the processes its user may still start
/// (`RLIMIT_NPROC`), whichever is fewer; never above the scenario's own bound on N.
pub fn default_max_robots() -> usize {
    let by_memory = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find_map(|l| l.strip_prefix("MemAvailable:")?.trim().strip_suffix("kB")?.trim().parse::<u64>().ok())
        })
        .map_or(usize::MAX, |kb| usize::try_from(kb * 1024 / 2 / ROBOT_BUDGET_BYTES).unwrap_or(usize::MAX));
    let by_processes = rustix::process::getrlimit(rustix::process::Resource::Nproc)
        .current
        .map_or(usize::MAX, |n| usize::try_from(n / 2).unwrap_or(usize::MAX));
    by_memory.min(by_processes).min(wavechain_config::AGENTS_RANGE.1)
}

impl DaemonOptions {
    /// The name the daemon answers to.
    pub fn host_name(&self) -> Result<String, HostError> {
        if let Some(id) = &self.session.keys {
            // The certificate says who the host is: its name is its identity's.
            let Some(own) = id.host_name() else {
                return Err(HostError::Keys {
                    path: id.key.display().to_string(),
                    reason: format!("`{}` is not a host's identity (give a host's bundle, DIR/host-NAME)", id.name),
                });
            };
            if let Some(n) = self.name.as_ref().filter(|n| *n != own) {
                return Err(HostError::BadName {
                    name: n.clone(),
                    reason: format!("the --keys bundle is host `{own}`'s (a host's name is its certificate's)"),
                });
            }
            keys::check_name(own)?;
            return Ok(own.to_string());
        }
        let name = match (&self.name, self.session.listen.first()) {
            (Some(n), _) => n.clone(),
            (None, Some(ep)) => keys::name_of_endpoint(ep),
            (None, None) => {
                return Err(HostError::BadName {
                    name: String::new(),
                    reason: "a host needs --listen tcp/ADDR:PORT (or --name with a --zenoh-config that listens)".into(),
                })
            }
        };
        keys::check_name(&name)?;
        Ok(name)
    }
}

/// How long a host waits, when assigned, to see the orchestrator's run token (it was
/// declared before the assignment was sent, on a session connected to this host).
const ORCHESTRATOR_SEEN_WITHIN: Duration = Duration::from_secs(10);

/// A run this host accepted.
struct Hosted {
    assignment: Assignment,
    /// The orchestrator's `wc/run/<run>/alive`: when it vanishes (the orchestrator was
    /// killed or lost its network), no one will ever stop or collect the run, so the host
    /// stops it itself and is free for the next one.
    orchestrator: alive::Watch,
    phase: Phase,
    /// `None` once stopped (or if it failed to start).
    slice: Option<SliceRun>,
    error: Option<String>,
}

/// The checks of an assignment that need no plan, in the order a user would fix them:
/// the build, the run's name, the slice against `--max-robots` (before the scenario is
/// parsed: parsing costs in proportion to N), the scenario (it names no path: its files'
/// values come with it), its validity, the slice against the chain. What a host of build
/// `build` named `host` answers an assignment it refuses; the scenario it would plan.
#[allow(clippy::result_large_err)]
pub fn admissible(a: &Assignment, build: &str, host: &str, max_robots: usize) -> Result<Scenario, Reply> {
    if a.build != build {
        return Err(error(ErrorKind::OtherBuild, format!("this host is `{build}`, the orchestrator `{}`", a.build)));
    }
    keys::check_name(&a.run).map_err(|e| error(ErrorKind::BadRequest, e.to_string()))?;
    if a.slice.len() > max_robots {
        return Err(error(
            ErrorKind::BadSlice,
            format!(
                "{} asks host {host} for {} robots; it runs at most {max_robots} (--max-robots)",
                a.slice,
                a.slice.len(),
            ),
        ));
    }
    let mut scenario: Scenario = serde_json::from_value(a.scenario.clone())
        .map_err(|e| error(ErrorKind::BadScenario, format!("the scenario does not parse here: {e}")))?;
    files::attach(&mut scenario, a.files.clone())
        .map_err(|e| error(ErrorKind::BadScenario, format!("host {host} refuses the scenario: {e}")))?;
    let problems = scenario.validate();
    if !problems.is_empty() {
        let list: Vec<String> = problems.iter().map(|p| format!("{p:?}")).collect();
        return Err(error(ErrorKind::BadScenario, format!("the scenario is invalid here: {}", list.join("; "))));
    }
    let n = scenario.agents;
    if a.slice.is_empty() || a.slice.last >= n {
        return Err(error(ErrorKind::BadSlice, format!("{} does not fit a chain of {n} robots", a.slice)));
    }
    Ok(scenario)
}

/// The daemon's state between requests.
pub struct Daemon {
    session: Session,
    name: String,
    listen: Vec<String>,
    build: String,
    server: Server,
    _token: zenoh::liveliness::LivelinessToken,
    run: Option<Hosted>,
    board_dir: Option<std::path::PathBuf>,
    max_robots: usize,
}

fn error(kind: ErrorKind, message: impl Into<String>) -> Reply {
    Reply::Error { kind, message: message.into() }
}

impl Daemon {
    /// Opens the session (a port in use fails here), declares the host alive and starts
    /// serving.
    pub fn start(opts: &DaemonOptions) -> Result<Daemon, HostError> {
        let name = opts.host_name()?;
        let session = opts.session.open()?;
        let token = alive::declare(&session, &keys::host_alive(&name))?;
        let server = Server::new(&session, &name)?;
        let build = opts.pretend_build.clone().unwrap_or_else(build_fingerprint);
        let board_dir = opts.board_dir.clone();
        Ok(Daemon {
            session,
            name,
            listen: opts.session.listen.clone(),
            build,
            server,
            _token: token,
            run: None,
            board_dir,
            max_robots: opts.max_robots.unwrap_or_else(default_max_robots),
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    fn hello(&self) -> HostHello {
        let info = self.session.info();
        HostHello {
            name: self.name.clone(),
            build: self.build.clone(),
            protocol: PROTOCOL_VERSION,
            zid: info.zid().wait().to_string(),
            peers: info.peers_zid().wait().map(|z| z.to_string()).collect(),
            listen: self.listen.clone(),
            busy_with: self.run.as_ref().map(|r| r.assignment.run.clone()),
        }
    }

    /// Every check of an assignment, in the order a user would fix them, then the plan.
    // The error is the reply itself, serialised straight back once per request: boxing it
    // would buy nothing.
    #[allow(clippy::result_large_err)]
    fn accept(&self, a: &Assignment) -> Result<(String, Setup), Reply> {
        if let Some(r) = &self.run {
            return Err(error(ErrorKind::Busy, format!("host {} is running {}", self.name, r.assignment.run)));
        }
        let scenario = admissible(a, &self.build, &self.name, self.max_robots)?;
        let setup = Setup::new(scenario).map_err(|e| error(ErrorKind::BadScenario, format!("planning here: {e}")))?;
        let mine = plan_fingerprint(&setup);
        if mine != a.plan_fingerprint {
            return Err(error(
                ErrorKind::PlanMismatch,
                format!(
                    "host {} computed plan {mine}, the orchestrator {}: the same scenario gave different numbers",
                    self.name, a.plan_fingerprint
                ),
            ));
        }
        Ok((mine, setup))
    }

    /// One reply per request: kept as one match, one arm per `Request`, so that the
    /// host's side of the protocol reads in one place.
    fn handle(&mut self, request: Result<Request, String>) -> Reply {
        let request = match request {
            Ok(r) => r,
            Err(e) => return error(ErrorKind::BadRequest, format!("host {}: the request is refused: {e}", self.name)),
        };
        let unknown = |run: &str| error(ErrorKind::UnknownRun, format!("no run {run} here"));
        let failed = |m: String| error(ErrorKind::Failed, m);
        match request {
            Request::Hello { build, protocol } => {
                refuse_other_build(&self.build, &build, protocol).unwrap_or_else(|| Reply::Hello(self.hello()))
            }
            Request::Assign(a) => {
                let (fp, setup) = match self.accept(&a) {
                    Ok(accepted) => accepted,
                    Err(reply) => return reply,
                };
                let orchestrator = match self.watch_orchestrator(&a.run) {
                    Ok(w) => w,
                    Err(reply) => return reply,
                };
                match SliceRun::start(&self.session, &a, setup, self.board_dir.as_deref()) {
                    Ok(slice) => {
                        let reply = Reply::Ready {
                            run: a.run.clone(),
                            plan_fingerprint: fp,
                            startup_secs: slice.startup_secs(),
                        };
                        eprintln!("host {}: run {}: {} connected", self.name, a.run, a.slice);
                        self.run = Some(Hosted {
                            assignment: *a,
                            orchestrator,
                            phase: Phase::Ready,
                            slice: Some(slice),
                            error: None,
                        });
                        reply
                    }
                    Err(e) => failed(format!("host {}: {e}", self.name)),
                }
            }
            Request::Status { run } => match &self.run {
                Some(r) if r.assignment.run == run => {
                    let (step_min, step_max) = r.slice.as_ref().map_or((0, 0), SliceRun::steps_min_max);
                    Reply::Status(HostStatus {
                        run,
                        host: self.name.clone(),
                        phase: r.phase,
                        step_min,
                        step_max,
                        lost: r.slice.as_ref().map(SliceRun::lost).unwrap_or_default(),
                        error: r.error.clone(),
                        links: r.slice.as_ref().map(SliceRun::links).unwrap_or_default(),
                    })
                }
                _ => unknown(&run),
            },
            Request::Stop { run } => match &self.run {
                Some(r) if r.assignment.run == run => {
                    self.stop_run();
                    Reply::Ok
                }
                _ => unknown(&run),
            },
            Request::Release { run } => match self.run.as_mut() {
                Some(r) if r.assignment.run == run => match r.slice.as_mut().map(SliceRun::release) {
                    Some(Ok(())) => {
                        r.phase = Phase::Running;
                        Reply::Ok
                    }
                    Some(Err(e)) => {
                        r.phase = Phase::Failed;
                        r.error = Some(e.clone());
                        failed(e)
                    }
                    None => failed(format!("run {run} is stopped")),
                },
                _ => unknown(&run),
            },
            Request::Budget { run, to_step } => match self.run.as_mut() {
                Some(r) if r.assignment.run == run => match r.slice.as_mut().map(|s| s.set_budget(to_step)) {
                    Some(Ok(())) => Reply::Ok,
                    Some(Err(e)) => failed(e),
                    None => failed(format!("run {run} is stopped")),
                },
                _ => unknown(&run),
            },
            // The pace is fixed at assignment (the scenario's runtime.real_time_factor, on
            // the board before any robot starts), as on one host: a clear refusal.
            Request::Pacing { run, .. } => match &self.run {
                Some(r) if r.assignment.run == run => error(
                    ErrorKind::BadRequest,
                    "the pace of a run cannot change once it is assigned: set runtime.real_time_factor in the scenario",
                ),
                _ => unknown(&run),
            },
            Request::States { run, step } => match &self.run {
                Some(r) if r.assignment.run == run => match r.slice.as_ref().map(|s| s.states(&run, step)) {
                    Some(Ok(states)) => Reply::States(Box::new(states)),
                    Some(Err(e)) => failed(format!("host {}: {e}", self.name)),
                    None => failed(format!("run {run} is stopped")),
                },
                _ => unknown(&run),
            },
            Request::Handover(h) => match &self.run {
                Some(r) if r.assignment.run == h.run => match r.slice.as_ref().map(|s| s.hand_over(&h)) {
                    Some(Ok(())) => Reply::Ok,
                    Some(Err(e)) => failed(format!("host {}: {e}", self.name)),
                    None => failed(format!("run {} is stopped", h.run)),
                },
                _ => unknown(&h.run),
            },
            Request::Collect { run, from_frame } => match &self.run {
                Some(r) if r.assignment.run == run => match &r.slice {
                    Some(s) => Reply::Recording(Box::new(s.recording(&run, from_frame))),
                    None => failed(format!("run {run} is stopped")),
                },
                _ => unknown(&run),
            },
            Request::Lost { run, first, last } => match &self.run {
                Some(r) if r.assignment.run == run => match &r.slice {
                    Some(s) => {
                        s.remote_host_lost(first, last);
                        Reply::Ok
                    }
                    None => failed(format!("run {run} is stopped")),
                },
                _ => unknown(&run),
            },
        }
    }

    /// Watches the orchestrator's token of `run`; refuses the run if it is not seen
    /// (bounded): a run whose orchestrator this host cannot see could never be stopped.
    #[allow(clippy::result_large_err)]
    fn watch_orchestrator(&self, run: &str) -> Result<alive::Watch, Reply> {
        let key = keys::run_alive(run);
        let mut watch = alive::Watch::new(&self.session, &key).map_err(|e| error(ErrorKind::Failed, e.to_string()))?;
        if !watch.wait_for(&key, true, ORCHESTRATOR_SEEN_WITHIN) {
            return Err(error(
                ErrorKind::Failed,
                format!(
                    "host {}: the orchestrator's token {key} is not seen here within {} s",
                    self.name,
                    ORCHESTRATOR_SEEN_WITHIN.as_secs()
                ),
            ));
        }
        Ok(watch)
    }

    /// Stops the run if its orchestrator's token vanished (whatever the run's phase: a
    /// finished run nobody collects must not keep the host busy either).
    fn check_orchestrator(&mut self) {
        let Some(r) = self.run.as_mut() else { return };
        let key = keys::run_alive(&r.assignment.run);
        let gone = r.orchestrator.poll().into_iter().any(|c| c == alive::Change::Vanished(key.clone()));
        if gone {
            eprintln!("host {}: run {}: its orchestrator is gone; stopping the slice", self.name, r.assignment.run);
            self.stop_run();
        }
    }

    /// Stops the run's robots and relays and forgets the run.
    fn stop_run(&mut self) {
        if let Some(r) = self.run.take() {
            if let Some(s) = r.slice {
                s.stop();
            }
            eprintln!("host {}: run {} stopped", self.name, r.assignment.run);
        }
    }

    /// Lets the running slice make progress (the supervisor's look at the board).
    fn tick(&mut self) {
        let Some(r) = self.run.as_mut() else { return };
        if r.phase != Phase::Running {
            return;
        }
        let Some(s) = r.slice.as_mut() else { return };
        match s.tick() {
            Ok(true) => r.phase = Phase::Done,
            Ok(false) => {}
            Err(e) => {
                eprintln!("host {}: run {}: {e}", self.name, r.assignment.run);
                r.phase = Phase::Failed;
                r.error = Some(e);
            }
        }
    }

    /// Serves one request if one comes within `timeout`; `false` when none came.
    pub fn serve_one(&mut self, timeout: Duration) -> Result<bool, HostError> {
        let Some(inc) = self.server.next(timeout) else { return Ok(false) };
        let reply = self.handle(inc.request.clone());
        inc.respond(&reply)?;
        Ok(true)
    }

    /// Serves until `stop()` says so (checked at least every 250 ms); while a slice runs,
    /// its supervisor looks at the board between requests (every few ms).
    pub fn serve_until(&mut self, stop: impl Fn() -> bool) -> Result<(), HostError> {
        while !stop() {
            let running = self.run.as_ref().is_some_and(|r| r.phase == Phase::Running);
            self.serve_one(if running { Duration::from_millis(5) } else { Duration::from_millis(250) })?;
            self.tick();
            self.check_orchestrator();
        }
        Ok(())
    }

    /// Closes the session: the host's token vanishes, its sockets close.
    pub fn close(mut self) -> Result<(), HostError> {
        self.stop_run();
        let Daemon { session, server, _token, .. } = self;
        drop(server);
        drop(_token);
        session.close().wait().map_err(|e| HostError::zenoh("closing the session", e))
    }
}
