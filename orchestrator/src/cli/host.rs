//! `wavechain host`: the daemon of one machine in a chain across hosts.

use anyhow::anyhow;

use super::HostArgs;
use crate::error::CliError;
use crate::hosts::across::before_start;
use crate::hosts::daemon::{Daemon, DaemonOptions};
use crate::hosts::protocol::build_fingerprint;
use crate::hosts::session::SessionSpec;
use crate::hosts::tls::Identity;

/// `wavechain host --keys DIR --listen tls/ADDR:PORT [--connect ...] [--zenoh-config FILE]`.
pub(super) fn cmd_host(args: &HostArgs) -> Result<(), CliError> {
    let opts = DaemonOptions {
        session: SessionSpec {
            listen: args.listen.clone(),
            connect: args.connect.clone(),
            config_file: args.zenoh_config.clone(),
            // Hosts may start in any order: connects are retried in the background.
            connect_deadline: None,
            keys: args.keys.as_deref().map(Identity::load).transpose().map_err(before_start)?,
            host_acl: true,
            insecure_plain_tcp: args.insecure_plain_tcp,
        },
        name: args.name.clone(),
        pretend_build: args.pretend_build.clone(),
        board_dir: args.board_dir.clone(),
        max_robots: args.max_robots.map(|n| usize::try_from(n).unwrap_or(usize::MAX)),
    };
    crate::signals::install_handlers(true);
    let mut daemon = Daemon::start(&opts).map_err(before_start)?;
    eprintln!(
        "wavechain host {}: listening on {} (connect {}); {}",
        daemon.name(),
        args.listen.join(","),
        if args.connect.is_empty() { "-".into() } else { args.connect.join(",") },
        args.pretend_build.clone().unwrap_or_else(build_fingerprint)
    );
    daemon.serve_until(|| crate::signals::interrupted().is_some()).map_err(|e| CliError::from(anyhow!(e)))?;
    daemon.close().map_err(|e| CliError::from(anyhow!(e)))?;
    Ok(())
}
