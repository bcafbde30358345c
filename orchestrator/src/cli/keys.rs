//! `wavechain keys`: the deployment's CA and key bundles (src/hosts/pki.rs).

use anyhow::anyhow;

use super::KeysCommand;
use crate::error::CliError;
use crate::hosts::pki::{self, KeysError};

fn bad(e: KeysError) -> CliError {
    CliError::bad_input(anyhow!(e))
}

pub(super) fn cmd_keys(cmd: &KeysCommand) -> Result<(), CliError> {
    match cmd {
        KeysCommand::Init { dir, hosts } => {
            let made = pki::init(dir, hosts).map_err(bad)?;
            println!(
                "CA: {} (secret: {}; keep it off the hosts)",
                dir.join(pki::CA_CERT).display(),
                dir.join("ca.key").display()
            );
            for b in made {
                println!("bundle: {} (copy to its machine; its .key is secret)", b.display());
            }
        }
        KeysCommand::Add { dir, name } => {
            let b = pki::add(dir, name).map_err(bad)?;
            println!("bundle: {} (copy to host {name}; its .key is secret)", b.display());
        }
    }
    Ok(())
}
