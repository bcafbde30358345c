//! Names of the run's iceoryx2 resources: domain prefix, service names, tags.

use std::sync::atomic::{AtomicU64, Ordering};

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};

use super::{Domain, TransportError};

/// Every domain prefix starts with this; the tag follows, then [`PREFIX_END`].
pub(super) const PREFIX_HEAD: &str = "wc_";
/// Ends the prefix. Tags never contain it, so a file name can be split back into its tag.
pub(super) const PREFIX_END: char = '_';

use super::EventMechanism;

/// Marks event services of the semaphore flavour.
const SEMAPHORE_MARK: &str = "-sem";

fn event_mark(events: EventMechanism) -> &'static str {
    match events {
        EventMechanism::UnixDatagram => "",
        EventMechanism::Semaphore => SEMAPHORE_MARK,
        // Creates no event services; a name for the record.
        EventMechanism::Futex => "-futex",
    }
}

pub(super) fn ready_service(events: EventMechanism) -> String {
    format!("wc/ready{}", event_mark(events))
}

pub(super) fn state_service(agent: usize) -> String {
    format!("wc/state/{agent}")
}

pub(super) fn wake_service(agent: usize, events: EventMechanism) -> String {
    format!("wc/wake{}/{agent}", event_mark(events))
}

pub(super) fn is_tag_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '-'
}

pub(super) fn validate_tag(tag: &str) -> Result<(), TransportError> {
    let reason = if tag.is_empty() {
        Some("it is empty")
    } else if tag.len() > Domain::MAX_TAG_LEN {
        Some("it is longer than Domain::MAX_TAG_LEN")
    } else if !tag.chars().all(is_tag_char) {
        Some("only [A-Za-z0-9-] are allowed")
    } else {
        None
    };
    match reason {
        Some(reason) => Err(TransportError::InvalidTag { tag: tag.to_owned(), reason }),
        None => Ok(()),
    }
}

pub(super) fn prefix_of(tag: &str) -> String {
    format!("{PREFIX_HEAD}{tag}{PREFIX_END}")
}

/// The tag of a file name that belongs to some domain, if it does.
pub(super) fn tag_of_file(name: &str) -> Option<&str> {
    let rest = name.strip_prefix(PREFIX_HEAD)?;
    let end = rest.find(PREFIX_END)?;
    let tag = &rest[..end];
    validate_tag(tag).ok().map(|_| tag)
}

/// The iceoryx2 configuration of a domain: defaults (no config file is read, so every
/// process of a run agrees), the domain's prefix, and no implicit dead-node scans.
///
/// iceoryx2 by default scans *all* nodes of the instance for dead ones whenever a node is
/// created or dropped and whenever a service is opened. With n robots starting at once
/// that is O(n^2) lock-file probes during start-up; the orchestrator instead cleans up
/// explicitly ([`super::cleanup_dead_nodes`], and when [`super::ChainServices`] drops).
/// iceoryx2's root directory for wavechain domains (in tmpfs; the default is /tmp/iceoryx2/).
pub(super) const ROOT_DIR: &str = "/dev/shm/wc-iox2/";
const ROOT_DIR_PARENT: &str = "/dev/shm";

pub(super) fn domain_config(prefix: &str) -> Result<Config, TransportError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|_| TransportError::InvalidTag {
        tag: prefix.to_owned(),
        reason: "the prefix is not a valid file name",
    })?;
    // iceoryx2's root holds node and service files, which it fsyncs: on /tmp (a disk
    // here) that cost ~5 ms a robot at start-up. tmpfs makes fsync free.
    if std::path::Path::new(ROOT_DIR_PARENT).is_dir() {
        let root =
            iceoryx2_bb_system_types::path::Path::new(ROOT_DIR.as_bytes()).map_err(|_| TransportError::InvalidTag {
                tag: ROOT_DIR.to_owned(),
                reason: "the iceoryx2 root directory is not a valid path",
            })?;
        config.global.set_root_path(&root);
    }
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    Ok(config)
}

pub(super) fn unique_tag(base: &str) -> String {
    static SEQ: AtomicU64 = AtomicU64::new(0);
    let seq = SEQ.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos() ^ (d.as_secs() as u32))
        .unwrap_or(0);
    format!("{base}{}-{seq}-{nanos:x}", std::process::id())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tag_round_trip() {
        let p = prefix_of("run-12-3");
        let file = format!("{p}12345_678.connection");
        assert_eq!(tag_of_file(&file), Some("run-12-3"));
        assert_eq!(tag_of_file("iox2_abc"), None);
        assert_eq!(tag_of_file("wc_noend"), None);
    }
}
