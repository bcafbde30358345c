//! Removing what a run left: dead robots' nodes while the run goes on, and a whole
//! domain once no process of it is alive (the end of a run, the last orphaned robot out,
//! the stale sweep at a launch).
//!
//! A domain without a live node is removed file by file, never through iceoryx2: opening
//! a service whose creator was killed mid-creation waits for the creation to finish
//! (iceoryx2 retries opening its half-written dynamic config, which is write-only and
//! empty, with no bound), so iceoryx2's own cleanup of such a domain never returns. Every
//! file of a domain carries its prefix (`wc_<tag>_`, in `/dev/shm` and under iceoryx2's
//! root), and with no live node nothing uses any of them.

use std::time::{Duration, Instant};

use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::service::Service;

use super::semaphore::SemaphoreService;
use super::{fs, Domain, EventMechanism, Svc, TransportError};

/// Removes what dead processes of this domain left while others of it live on:
/// iceoryx2's dead-node cleanup (their ports, connections, node files, and services whose
/// last user they were), for this domain only. Reap dead children first (`waitpid`):
/// iceoryx2 sees a process as dead once its node's lock file is unlocked. Returns the
/// number of dead nodes cleaned up.
pub fn cleanup_dead_nodes(domain: &Domain) -> Result<usize, TransportError> {
    match domain.events {
        EventMechanism::UnixDatagram | EventMechanism::Futex => cleanup_dead_nodes_as::<Svc>(domain),
        EventMechanism::Semaphore => cleanup_dead_nodes_as::<SemaphoreService>(domain),
    }
}

fn cleanup_dead_nodes_as<S: Service>(domain: &Domain) -> Result<usize, TransportError> {
    use iceoryx2::node::NodeCleanupFailure;
    // iceoryx2 guards its cleanup with one *process-wide* flag: a second thread cleaning
    // up at the same time (any node, any domain) fails with
    // AnotherInstanceIsCleaningUpTheNode. Serialise this process's cleanups.
    static CLEANUP: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = CLEANUP.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let mut cleaned = 0;
    let mut failures = Vec::new();
    Node::<S>::list(&domain.config, |state| {
        if let NodeState::Dead(view) = state {
            if view.details().is_none() {
                // A node that died while being created, before it wrote its details:
                // iceoryx2 0.10 then cleans up under its *global* config (default prefix
                // and root), misses this domain's files and leaves the node's monitor
                // behind for good. Its monitor says dead (no process holds its lock), so
                // nothing uses those files: remove them by name.
                match fs::remove_dead_node_monitor(&domain.prefix, view.id().value()) {
                    Ok(0) => {}
                    Ok(_) => cleaned += 1,
                    Err(e) => failures.push(e.to_string()),
                }
                return CallbackProgression::Continue;
            }
            match view.try_remove_stale_resources() {
                Ok(()) => cleaned += 1,
                // another process is doing it, or has done it
                Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode)
                | Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp) => {}
                Err(e) => failures.push(format!("{e:?}")),
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::Cleanup { domain: domain.tag.clone(), detail: format!("listing nodes: {e:?}") })?;
    if cleaned == 0 && !failures.is_empty() {
        return Err(TransportError::Cleanup { domain: domain.tag.clone(), detail: failures.join(", ") });
    }
    Ok(cleaned)
}

/// Removes the domains of earlier runs whose tag starts with `tag_prefix` and that no
/// live process uses any more: a domain is stale when none of its iceoryx2 nodes is alive
/// (iceoryx2 tracks liveness with a lock file per node, which dies with its process, so a
/// reused pid cannot fool it). A stale domain's files are removed by name (see the module
/// docs), whatever state its creator left them in. Returns the number of domains removed.
/// Domains with a live node (a run in progress, or robots that outlived a killed
/// orchestrator, which remove it themselves) are never touched.
///
/// Bounded: one listing of the directories, one node listing and one removal per domain;
/// nothing waits.
pub fn cleanup_stale_domains(tag_prefix: &str) -> Result<usize, TransportError> {
    let mut cleaned = 0;
    for tag in fs::domain_tags(tag_prefix) {
        if remove_unused_domain(&tag) {
            cleaned += 1;
        }
    }
    Ok(cleaned)
}

/// For the last process out of a domain whose owner died (an orphaned robot, after
/// dropping its [`Port`](super::Port)): if no node of the domain is alive any more,
/// remove it as [`cleanup_stale_domains`] does, once more (bounded by `within`) if files
/// of a node that was just leaving remain. Returns whether the domain is gone;
/// `Ok(false)` when a live node remains: that process will do it.
pub fn remove_domain_if_last(domain: &Domain, within: Duration) -> Result<bool, TransportError> {
    // One pass normally does it; a second one only if the first left files (a node that
    // was just leaving). No directory walks in a loop: a chain of robots leaving at once
    // would contend on the directories' locks.
    let until = Instant::now() + within;
    for _ in 0..2 {
        if !remove_unused_domain(&domain.tag) {
            return Ok(false);
        }
        if domain.leftover_files().is_empty() || Instant::now() >= until {
            return Ok(true);
        }
        std::thread::sleep(Duration::from_millis(50).min(until.saturating_duration_since(Instant::now())));
    }
    Ok(true)
}

/// Whether a node of domain `tag` is alive. A node iceoryx2 cannot classify (its monitor
/// unreadable, or in creation) counts as alive: only a node known dead is garbage.
fn any_node_alive(domain: &Domain) -> bool {
    let mut alive = false;
    let listed = Node::<Svc>::list(&domain.config, |state| match state {
        NodeState::Dead(_) => CallbackProgression::Continue,
        _ => {
            alive = true;
            CallbackProgression::Stop
        }
    });
    // A listing that fails says nothing: leave the domain for a later sweep.
    alive || listed.is_err()
}

/// Removes domain `tag` if none of its nodes is alive. Returns whether it did.
fn remove_unused_domain(tag: &str) -> bool {
    let Ok(domain) = Domain::new(tag) else {
        return false;
    };
    if any_node_alive(&domain) {
        return false;
    }
    remove_files(&domain);
    true
}

/// The end of a run's domain ([`super::ChainServices`]'s drop, a failed creation): if
/// no node of it is left, every file still carrying its prefix goes, the management
/// segment iceoryx2 never removes by itself among them.
pub(super) fn remove_domain_if_unused(domain: &Domain) {
    let mut nodes = 0usize;
    if Node::<Svc>::list(&domain.config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .is_err()
    {
        return;
    }
    if nodes == 0 {
        remove_files(domain);
    }
}

/// Every file and directory with the domain's prefix, then the directories those files
/// leave empty (a node's directory is named by its id, not by the domain: only its files
/// carry the prefix). Deepest first. Errors: NotFound is another process's cleanup
/// getting there first; anything else leaves a file the next sweep tries again.
fn remove_files(domain: &Domain) {
    let mut paths = fs::files_with_prefix(&domain.prefix);
    paths.sort_by_key(|p| std::cmp::Reverse(p.components().count()));
    let mut parents = std::collections::BTreeSet::new();
    for path in paths {
        if path.is_dir() {
            let _ = std::fs::remove_dir_all(&path);
        } else {
            let _ = std::fs::remove_file(&path);
        }
        if let Some(parent) = path.parent() {
            parents.insert(parent.to_path_buf());
        }
    }
    for dir in parents.into_iter().filter(|d| fs::is_node_dir(d)) {
        // Fails (and keeps it) unless it is empty: another domain's node files are not
        // ours to judge.
        let _ = std::fs::remove_dir(&dir);
    }
}
