//! Multi-process tests of the iceoryx2 transport.
//!
//! The parent tests start the helper binary `wavechain-transport-child`
//! (`helpers/transport_child.rs`) once per robot; environment variables tell a child what
//! to be. Every process has a deadline:
//! children run a watchdog thread that aborts them, and the parent SIGKILLs children that
//! outlive theirs. After each test no file of the test's domain may remain.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use wavechain_agent::message::AgentState;
use wavechain_agent::transport::{
    cleanup_dead_nodes, cleanup_stale_domains, ChainServices, Domain, EventMechanism, Port, Side, TransportError,
};

#[path = "helpers/transport.rs"]
mod common;
use common::*;

// ---------------------------------------------------------------------------------------
// Parent side
// ---------------------------------------------------------------------------------------

fn unique_tag(what: &str) -> String {
    static SEQ: AtomicU64 = AtomicU64::new(0);
    format!("t{what}-{}-{}", std::process::id(), SEQ.fetch_add(1, Ordering::Relaxed))
}

/// Children with a parent-side deadline: a watchdog thread SIGKILLs every child that is
/// still unreaped when the deadline passes. Reaping and killing happen under one lock, so
/// a reused pid is never signalled.
struct Children {
    children: Arc<Mutex<Vec<Option<Child>>>>,
    cancel: Option<mpsc::Sender<()>>,
    watchdog: Option<std::thread::JoinHandle<bool>>,
}

impl Children {
    fn spawn(cmds: Vec<Command>, deadline: Duration) -> Children {
        let children: Vec<Option<Child>> =
            cmds.into_iter().map(|mut c| Some(c.spawn().expect("spawn child"))).collect();
        let children = Arc::new(Mutex::new(children));
        let (tx, rx) = mpsc::channel::<()>();
        let shared = children.clone();
        let watchdog = std::thread::spawn(move || {
            if rx.recv_timeout(deadline) == Err(mpsc::RecvTimeoutError::Timeout) {
                let mut guard = shared.lock().unwrap();
                for c in guard.iter_mut().flatten() {
                    let _ = c.kill();
                }
                return true;
            }
            false
        });
        Children { children, cancel: Some(tx), watchdog: Some(watchdog) }
    }

    fn pid(&self, i: usize) -> u32 {
        self.children.lock().unwrap()[i].as_ref().unwrap().id()
    }

    fn take_stdout(&self, i: usize) -> std::process::ChildStdout {
        self.children.lock().unwrap()[i].as_mut().unwrap().stdout.take().unwrap()
    }

    /// Blocks until child `i` has exited (without reaping it), then reaps it under the lock.
    fn wait(&self, i: usize) -> ExitStatus {
        let pid = self.pid(i);
        // SAFETY: waitid on our own child with WNOWAIT leaves it reapable.
        unsafe {
            let mut info: libc::siginfo_t = std::mem::zeroed();
            let rc = libc::waitid(libc::P_PID, pid as libc::id_t, &mut info, libc::WEXITED | libc::WNOWAIT);
            assert_eq!(rc, 0, "waitid failed");
        }
        let mut guard = self.children.lock().unwrap();
        let mut child = guard[i].take().unwrap();
        child.wait().expect("reap")
    }

    fn kill(&self, i: usize) {
        let mut guard = self.children.lock().unwrap();
        if let Some(c) = guard[i].as_mut() {
            c.kill().expect("kill");
        }
    }

    /// Waits for all remaining children; true if the watchdog had to kill any.
    fn wait_all(mut self) -> (Vec<Option<ExitStatus>>, bool) {
        let n = self.children.lock().unwrap().len();
        let statuses = (0..n)
            .map(|i| {
                let present = self.children.lock().unwrap()[i].is_some();
                present.then(|| self.wait(i))
            })
            .collect();
        drop(self.cancel.take());
        let fired = self.watchdog.take().unwrap().join().unwrap();
        (statuses, fired)
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        // On a failing assertion: no child may outlive the test.
        if let Ok(mut guard) = self.children.lock() {
            for c in guard.iter_mut().flatten() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

fn child_command(mode: &str, domain: &Domain) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_wavechain-transport-child"));
    cmd.env(ENV_MODE, mode).env(ENV_TAG, domain.tag()).env(ENV_EVENTS, domain.events().name()).stdin(Stdio::null());
    cmd
}

fn chain_commands(domain: &Domain, n: usize, steps: u64, wait_ms: u64, out_dir: &Path) -> Vec<Command> {
    (0..n)
        .map(|j| {
            let mut cmd = child_command("chain", domain);
            cmd.env(ENV_AGENT, j.to_string())
                .env(ENV_N, n.to_string())
                .env(ENV_STEPS, steps.to_string())
                .env(ENV_WAIT_MS, wait_ms.to_string())
                .env(ENV_OUT, out_dir.join(format!("agent-{j}.txt")))
                .stdout(Stdio::null());
            cmd
        })
        .collect()
}

fn out_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wavechain-transport-{tag}"));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn assert_no_leftovers(domain: &Domain) {
    let left = domain.leftover_files();
    assert!(left.is_empty(), "files of domain {} remain: {left:#?}", domain.tag());
}

fn parse_result(line: &str) -> (usize, u64, [f64; 6]) {
    let mut it = line.split_whitespace();
    let agent = it.next().unwrap().parse().unwrap();
    let step = it.next().unwrap().parse().unwrap();
    let mut v = [0.0; 6];
    for x in v.iter_mut() {
        *x = f64::from_bits(u64::from_str_radix(it.next().unwrap(), 16).unwrap());
    }
    (agent, step, v)
}

#[test]
fn chain_of_processes_runs_lockstep_with_socket_events() {
    chain_of_processes(EventMechanism::UnixDatagram);
}

#[test]
fn chain_of_processes_runs_lockstep_with_semaphore_events() {
    chain_of_processes(EventMechanism::Semaphore);
}

#[test]
fn chain_of_processes_runs_lockstep_with_futex_events() {
    chain_of_processes(EventMechanism::Futex);
}

fn chain_of_processes(events: EventMechanism) {
    const N: usize = 5;
    // Enough steps for a reader to race its neighbour's writes many times: a peek that
    // takes a step early (skipping one) shows up in about one run in ten at 200 steps.
    const STEPS: u64 = 4000;
    let tag = unique_tag("chain");
    let domain = Domain::with_events(&tag, events).unwrap();
    let dir = out_dir(&tag);
    let mut services = ChainServices::create(&domain, N).unwrap();
    assert!(!domain.leftover_files().is_empty(), "services create files");

    let children = Children::spawn(chain_commands(&domain, N, STEPS, 10_000, &dir), Duration::from_secs(90));
    services.wait_ready(Duration::from_secs(30)).expect("all agents ready");
    assert_eq!(services.ready_agents().unwrap(), N);
    services.notify(0).unwrap();
    services.notify(N - 1).unwrap();
    let (statuses, watchdog_fired) = children.wait_all();
    assert!(!watchdog_fired, "children exceeded their deadline");
    for (j, s) in statuses.iter().enumerate() {
        assert!(s.unwrap().success(), "agent {j} failed: {s:?}");
    }

    let expected = reference(N, STEPS);
    for (j, exp) in expected.iter().enumerate() {
        let line = std::fs::read_to_string(dir.join(format!("agent-{j}.txt"))).unwrap();
        let (agent, step, v) = parse_result(&line);
        assert_eq!((agent, step), (j, STEPS), "{line}");
        assert_eq!(&v[..3], &exp.position[..], "agent {j} position");
        assert_eq!(&v[3..], &exp.velocity[..], "agent {j} velocity");
        println!("{line}");
    }
    std::fs::remove_dir_all(&dir).unwrap();

    assert_eq!(cleanup_dead_nodes(&domain).unwrap(), 0, "no process died");
    drop(services);
    assert_no_leftovers(&domain);
}

#[test]
fn killed_agent_is_detected_and_cleaned_up_with_socket_events() {
    killed_agent(EventMechanism::UnixDatagram);
}

#[test]
fn killed_agent_is_detected_and_cleaned_up_with_semaphore_events() {
    killed_agent(EventMechanism::Semaphore);
}

#[test]
fn killed_agent_is_detected_and_cleaned_up_with_futex_events() {
    killed_agent(EventMechanism::Futex);
}

fn killed_agent(events: EventMechanism) {
    const N: usize = 3;
    let tag = unique_tag("kill");
    let domain = Domain::with_events(&tag, events).unwrap();
    let dir = out_dir(&tag);
    let mut services = ChainServices::create(&domain, N).unwrap();
    // effectively endless, with a short bounded wait so the neighbours notice the death
    let children = Children::spawn(chain_commands(&domain, N, u64::MAX / 2, 1_000, &dir), Duration::from_secs(60));
    services.wait_ready(Duration::from_secs(30)).unwrap();
    services.notify(0).unwrap();
    services.notify(N - 1).unwrap();
    std::thread::sleep(Duration::from_millis(300)); // let it run for a while
    children.kill(1);
    let killed = children.wait(1);
    assert_eq!(std::os::unix::process::ExitStatusExt::signal(&killed), Some(libc::SIGKILL));
    let (statuses, watchdog_fired) = children.wait_all();
    assert!(!watchdog_fired, "a dead neighbour must not hang the others");
    for j in [0, 2] {
        assert_eq!(statuses[j].unwrap().code(), Some(EXIT_NEIGHBOUR_TIMEOUT), "agent {j} must fail its bounded wait");
    }
    std::fs::remove_dir_all(&dir).unwrap();

    // The killed agent's node is dead (reaped above) and only iceoryx2's cleanup removes it.
    let cleaned = cleanup_dead_nodes(&domain).unwrap();
    assert_eq!(cleaned, 1, "exactly the killed agent's node");
    assert_eq!(cleanup_dead_nodes(&domain).unwrap(), 0);
    drop(services);
    assert_no_leftovers(&domain);
}

#[test]
fn killed_orchestrator_domain_is_cleaned_as_stale_with_socket_events() {
    killed_orchestrator(EventMechanism::UnixDatagram);
}

#[test]
fn killed_orchestrator_domain_is_cleaned_as_stale_with_semaphore_events() {
    killed_orchestrator(EventMechanism::Semaphore);
}

#[test]
fn killed_orchestrator_domain_is_cleaned_as_stale_with_futex_events() {
    killed_orchestrator(EventMechanism::Futex);
}

/// The node directories (`<root>/nodes/<id>`) holding files of `domain`: named by node
/// id, not by the domain, so `leftover_files` cannot see them once they are empty.
fn node_dirs(domain: &Domain) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = domain
        .leftover_files()
        .iter()
        .filter_map(|p| p.parent())
        .filter(|d| d.parent().is_some_and(|p| p.ends_with("nodes")))
        .map(Path::to_path_buf)
        .collect();
    dirs.sort();
    dirs.dedup();
    dirs
}

fn assert_gone(dirs: &[PathBuf]) {
    let left: Vec<&PathBuf> = dirs.iter().filter(|d| d.exists()).collect();
    assert!(left.is_empty(), "node directories remain: {left:#?}");
}

/// What an orchestrator killed in the middle of creating a service leaves: the service's
/// dynamic config write-only and empty (iceoryx2 creates it so and fills it after), its
/// creator's node dead. Opening such a service through iceoryx2 waits for its creation to
/// finish, forever; the sweep must remove the domain without opening anything, and
/// return (a thread bounds the wait, so a hang fails the test instead of wedging it).
#[test]
fn a_service_half_created_by_a_killed_creator_is_removed_without_waiting() {
    let tag = unique_tag("halfsvc");
    let domain = Domain::new(&tag).unwrap();
    let mut cmd = child_command("orphan-owner", &domain);
    cmd.stdout(Stdio::piped());
    let children = Children::spawn(vec![cmd], Duration::from_secs(30));
    let ready =
        BufReader::new(children.take_stdout(0)).lines().map_while(Result::ok).any(|line| line.contains("READY"));
    assert!(ready, "child did not get ready");
    children.kill(0);
    children.wait(0);
    let _ = children.wait_all();
    let dynamic: Vec<PathBuf> =
        domain.leftover_files().into_iter().filter(|p| p.to_string_lossy().ends_with(".dynamic")).collect();
    assert!(!dynamic.is_empty(), "the killed creator left no service: {:#?}", domain.leftover_files());
    // Half-created: empty and write-only, as iceoryx2 leaves it before filling it in.
    for d in &dynamic {
        std::fs::write(d, b"").unwrap();
        std::fs::set_permissions(d, std::os::unix::fs::PermissionsExt::from_mode(0o200)).unwrap();
        assert_eq!(std::fs::metadata(d).unwrap().len(), 0);
    }
    let dirs = node_dirs(&domain);
    assert!(!dirs.is_empty(), "the killed creator left no node directory");
    let (tx, rx) = std::sync::mpsc::channel();
    let sweep = tag.clone();
    std::thread::spawn(move || {
        let _ = tx.send(cleanup_stale_domains(&sweep).map_err(|e| e.to_string()));
    });
    let cleaned = rx.recv_timeout(Duration::from_secs(20)).expect("the stale sweep is wedged on the half-made service");
    assert_eq!(cleaned, Ok(1));
    assert_no_leftovers(&domain);
    assert_gone(&dirs);
}

fn killed_orchestrator(events: EventMechanism) {
    let tag = unique_tag("orphan");
    let domain = Domain::with_events(&tag, events).unwrap();
    let mut cmd = child_command("orphan-owner", &domain);
    cmd.stdout(Stdio::piped());
    let children = Children::spawn(vec![cmd], Duration::from_secs(30));
    // libtest prints its own lines first; the child's READY follows
    let ready =
        BufReader::new(children.take_stdout(0)).lines().map_while(Result::ok).any(|line| line.contains("READY"));
    assert!(ready, "child did not get ready");
    assert!(!domain.leftover_files().is_empty());
    // A live run is never touched.
    assert_eq!(cleanup_stale_domains(&tag).unwrap(), 0);
    assert!(!domain.leftover_files().is_empty());

    children.kill(0);
    children.wait(0);
    let _ = children.wait_all();
    let dirs = node_dirs(&domain);
    assert!(!dirs.is_empty(), "the killed owner left no node directory");
    assert_eq!(cleanup_stale_domains(&tag).unwrap(), 1);
    assert_no_leftovers(&domain);
    assert_gone(&dirs);
    assert_eq!(cleanup_stale_domains(&tag).unwrap(), 0);
}

/// A robot killed while iceoryx2 was creating its node leaves a monitor without details,
/// which iceoryx2's own cleanup misses; the stale sweep must still remove the domain.
#[test]
fn node_killed_during_creation_is_cleaned_as_stale() {
    let tag = unique_tag("halfborn");
    let domain = Domain::new(&tag).unwrap();
    let mut cmd = child_command("half-born", &domain);
    cmd.stdout(Stdio::piped());
    let children = Children::spawn(vec![cmd], Duration::from_secs(30));
    let ready =
        BufReader::new(children.take_stdout(0)).lines().map_while(Result::ok).any(|line| line.contains("READY"));
    assert!(ready, "child did not get ready");
    let (status, timed_out) = children.wait_all();
    assert!(!timed_out && status[0].is_some_and(|s| s.success()), "child failed: {status:?}");
    let left = domain.leftover_files();
    assert!(
        left.iter().any(|p| p.to_string_lossy().ends_with(".node_monitor")),
        "the child left no half-created node: {left:#?}"
    );
    assert_eq!(cleanup_stale_domains(&tag).unwrap(), 1);
    assert_no_leftovers(&domain);
}

/// What iceoryx2's own cleanup misses goes with a stale domain: an orchestrator killed in
/// the middle of creating a service (its robots already running) leaves the storage of its
/// ports on the services it had created, such as the ready listener's `.event_mgmt`,
/// because iceoryx2's cleanup of its node stops at the half-made service. Once no node of
/// the domain is alive, every file with the domain's prefix is garbage.
#[test]
fn files_iceoryx2_missed_go_with_a_stale_domain() {
    let tag = unique_tag("missed");
    let domain = Domain::new(&tag).unwrap();
    let stray = Path::new("/dev/shm").join(format!(
        "{}2c6b52217ab41fe07210cdbc8ab0c2591034ad3c_158456906768621849700294781928.event_mgmt",
        domain.prefix()
    ));
    std::fs::write(&stray, b"").unwrap();
    assert_eq!(domain.leftover_files(), vec![stray.clone()]);
    assert_eq!(cleanup_stale_domains(&tag).unwrap(), 1);
    assert!(!stray.exists(), "the stale cleanup left {}", stray.display());
    assert_no_leftovers(&domain);
}

#[test]
fn wait_ready_names_missing_agents() {
    let tag = unique_tag("ready");
    let domain = Domain::new(&tag).unwrap();
    let mut services = ChainServices::create(&domain, 3).unwrap();
    let _port = Port::open(&domain, 1, 3).unwrap();
    let start = Instant::now();
    match services.wait_ready(Duration::from_millis(200)) {
        Err(TransportError::NotReady { missing, n_agents }) => {
            assert_eq!(missing, vec![0, 2]);
            assert_eq!(n_agents, 3);
        }
        other => panic!("expected NotReady, got {other:?}"),
    }
    assert!(start.elapsed() >= Duration::from_millis(200));
    assert_eq!(services.ready_agents().unwrap(), 1);
    drop(_port);
    drop(services);
    assert_no_leftovers(&domain);
}

#[test]
fn in_process_ports_exchange_in_order_with_socket_events() {
    in_process_ports(EventMechanism::UnixDatagram);
}

#[test]
fn in_process_ports_exchange_in_order_with_semaphore_events() {
    in_process_ports(EventMechanism::Semaphore);
}

#[test]
fn in_process_ports_exchange_in_order_with_futex_events() {
    in_process_ports(EventMechanism::Futex);
}

#[test]
fn mismatched_event_mechanism_fails_to_open() {
    let tag = unique_tag("mismatch");
    let domain = Domain::with_events(&tag, EventMechanism::UnixDatagram).unwrap();
    let services = ChainServices::create(&domain, 2).unwrap();
    let other = Domain::with_events(&tag, EventMechanism::Semaphore).unwrap();
    match Port::open(&other, 0, 2) {
        Err(TransportError::OpenService { service, agent, detail }) => {
            assert_eq!(agent, 0);
            assert!(service.contains("wake-sem"), "{service}");
            assert!(detail.contains("DoesNotExist"), "{detail}");
        }
        other => panic!("expected OpenService error, got {other:?}"),
    }
    drop(services);
    assert_no_leftovers(&domain);
}

/// The futex flavour creates no event services and iceoryx2's flavours no wake segment:
/// a robot of either in a domain of the other fails at once, naming what is missing.
#[test]
fn futex_and_iceoryx2_events_do_not_mix() {
    let tag = unique_tag("mismatch-futex");
    let domain = Domain::with_events(&tag, EventMechanism::Futex).unwrap();
    let services = ChainServices::create(&domain, 2).unwrap();
    let semaphore = Domain::with_events(&tag, EventMechanism::Semaphore).unwrap();
    match Port::open(&semaphore, 0, 2) {
        Err(TransportError::OpenService { service, detail, .. }) => {
            assert!(service.contains("wake-sem"), "{service}");
            assert!(detail.contains("DoesNotExist"), "{detail}");
        }
        other => panic!("expected OpenService error, got {other:?}"),
    }
    drop(services);
    assert_no_leftovers(&domain);

    let tag = unique_tag("mismatch-sem");
    let domain = Domain::with_events(&tag, EventMechanism::Semaphore).unwrap();
    let services = ChainServices::create(&domain, 2).unwrap();
    let futex = Domain::with_events(&tag, EventMechanism::Futex).unwrap();
    match Port::open(&futex, 1, 2) {
        Err(TransportError::OpenService { service, agent, .. }) => {
            assert_eq!(agent, 1);
            assert!(service.ends_with("wakes"), "{service}");
        }
        other => panic!("expected OpenService error, got {other:?}"),
    }
    drop(services);
    assert_no_leftovers(&domain);
}

fn in_process_ports(events: EventMechanism) {
    let tag = unique_tag("inproc");
    let domain = Domain::with_events(&tag, events).unwrap();
    let mut services = ChainServices::create(&domain, 2).unwrap();
    let mut a = Port::open(&domain, 0, 2).unwrap();
    let mut b = Port::open(&domain, 1, 2).unwrap();
    services.wait_ready(Duration::from_secs(1)).unwrap();
    assert!(!a.has_neighbour(Side::Left) && a.has_neighbour(Side::Right));
    assert_eq!(a.receive(Side::Left).unwrap(), None, "no such neighbour");
    assert_eq!(b.receive(Side::Left).unwrap(), None, "nothing sent yet");
    assert!(!b.wait(Duration::from_millis(10)).unwrap(), "times out");

    // The last two steps a neighbour wrote (one each parity) arrive oldest first, each once.
    for k in 0..2 {
        a.publish(&AgentState::new(RUN_ID, 0, k, [k as f64; 3], [0.0; 3])).unwrap();
    }
    assert!(b.wait(Duration::from_secs(1)).unwrap(), "woken");
    assert!(!b.try_wait().unwrap(), "one wait drains all notifications");
    assert!(b.has_pending(Side::Left));
    for k in 0..2 {
        let s = b.receive(Side::Left).unwrap().expect("sample");
        assert_eq!(s.step, k);
        assert_eq!(s.position, [k as f64; 3]);
        s.validate(RUN_ID, 0, k..=k).unwrap();
    }
    assert_eq!(b.receive(Side::Left).unwrap(), None, "each step once");
    assert!(!b.has_pending(Side::Left));

    // Lockstep one step at a time: each step arrives as it is written.
    for k in 2..6 {
        a.publish_quiet(&AgentState::new(RUN_ID, 0, k, [k as f64; 3], [0.0; 3])).unwrap();
        assert_eq!(b.receive(Side::Left).unwrap().map(|s| s.step), Some(k));
        assert_eq!(b.receive(Side::Left).unwrap(), None);
    }

    // A writer two steps ahead overwrites the entry of the step's parity: the reader
    // gets the two newest (lockstep never runs that far ahead; paced mode wants the
    // newest).
    for k in 10..15 {
        a.publish_quiet(&AgentState::new(RUN_ID, 0, k, [0.0; 3], [0.0; 3])).unwrap();
    }
    let steps: Vec<u64> = std::iter::from_fn(|| b.receive(Side::Left).unwrap()).map(|s| s.step).collect();
    assert_eq!(steps, vec![13, 14]);

    // The orchestrator's notify wakes a robot.
    services.notify(1).unwrap();
    services.notify(1).unwrap();
    assert!(b.wait(Duration::from_secs(1)).unwrap());
    assert!(!b.try_wait().unwrap());
    assert!(matches!(services.notify(2), Err(TransportError::NoSuchAgent { agent: 2, .. })));
    drop((a, b, services));
    assert_no_leftovers(&domain);
}

fn open_fds() -> usize {
    std::fs::read_dir("/proc/self/fd").unwrap().count()
}

fn fd_targets() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir("/proc/self/fd")
        .unwrap()
        .flatten()
        .filter_map(|e| std::fs::read_link(e.path()).ok())
        .map(|p| p.display().to_string())
        .collect();
    v.sort();
    v
}

/// Prints which files a run creates and what ports cost in descriptors (for the docs).
#[test]
#[ignore = "diagnostic output only; run with --ignored --nocapture"]
fn probe_resources() {
    let tag = unique_tag("probe");
    let domain = Domain::new(&tag).unwrap();
    let fd0 = open_fds();
    let mut services = ChainServices::create(&domain, 3).unwrap();
    let fd1 = open_fds();
    let files_services = domain.leftover_files();
    println!("ChainServices(3): {} fds, files:", fd1 - fd0);
    for f in &files_services {
        println!("  {}", f.display());
    }
    let before = fd_targets();
    let mut port = Port::open(&domain, 1, 3).unwrap();
    let fd2 = open_fds();
    let mut after = fd_targets();
    for b in &before {
        if let Some(i) = after.iter().position(|a| a == b) {
            after.remove(i);
        }
    }
    println!("Port(1 of 3) fds: {after:#?}");
    println!("Port(1 of 3): {} fds, new files:", fd2 - fd1);
    let files_port = domain.leftover_files();
    for f in files_port.iter().filter(|f| !files_services.contains(f)) {
        println!("  {}", f.display());
    }
    let mut p0 = Port::open(&domain, 0, 3).unwrap();
    let mut p2 = Port::open(&domain, 2, 3).unwrap();
    let fd3 = open_fds();
    services.wait_ready(Duration::from_secs(1)).unwrap();
    services.notify(0).unwrap();
    for p in [&mut p0, &mut port, &mut p2] {
        let s = AgentState::new(RUN_ID, p.agent() as u32, 0, [0.0; 3], [0.0; 3]);
        p.publish(&s).unwrap();
    }
    for p in [&mut p0, &mut port, &mut p2] {
        p.wait(Duration::from_millis(10)).unwrap();
        let _ = p.receive(Side::Left).unwrap();
        let _ = p.receive(Side::Right).unwrap();
    }
    let fd4 = open_fds();
    println!("Ports 0 and 2: {} fds; after first exchange +{} fds", fd3 - fd2, fd4 - fd3);
    let files_run = domain.leftover_files();
    println!("files after the first exchange ({} total), new:", files_run.len());
    for f in files_run.iter().filter(|f| !files_port.contains(f)) {
        println!("  {}", f.display());
    }
    drop((p0, port, p2, services));
    assert_no_leftovers(&domain);
}

/// A robot that finished may exit while a slower neighbour has not yet read its last
/// samples: iceoryx2 keeps a dropped publisher's delivered samples readable (expired
/// connection buffer), so the neighbour still receives them, oldest first.
#[test]
fn samples_survive_the_publishers_exit() {
    for events in [EventMechanism::UnixDatagram, EventMechanism::Semaphore, EventMechanism::Futex] {
        let tag = unique_tag("exit");
        let domain = Domain::with_events(&tag, events).unwrap();
        let mut services = ChainServices::create(&domain, 2).unwrap();
        let mut a = Port::open(&domain, 0, 2).unwrap();
        let mut b = Port::open(&domain, 1, 2).unwrap();
        services.wait_ready(Duration::from_secs(1)).unwrap();
        for k in 0..2 {
            a.publish(&AgentState::new(RUN_ID, 0, k, [k as f64; 3], [0.0; 3])).unwrap();
        }
        drop(a);
        let steps: Vec<u64> = std::iter::from_fn(|| b.receive(Side::Left).unwrap()).map(|s| s.step).collect();
        assert_eq!(steps, vec![0, 1], "{events:?}");
        drop((b, services));
        assert_no_leftovers(&domain);
    }
}
