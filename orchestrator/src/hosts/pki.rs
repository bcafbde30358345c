//! `wavechain keys`: the deployment's certificate authority and one certificate per
//! identity (the orchestrator, each host), made with rcgen on ring (the crypto library
//! rustls already uses for zenoh's TLS).
//!
//! A key directory holds the CA (`ca.crt`, and `ca.key`, which never leaves the machine
//! that issues keys) and one bundle per identity, a directory to copy as a whole to the
//! machine that uses it: `orchestrator/` and `host-<name>/`, each with `ca.crt`,
//! `<identity>.crt` and `<identity>.key`. The identity is the certificate's common name,
//! the name zenoh's access control sees. Private keys are created with mode 0600 (never
//! chmod-ed after), and a key file that group or others may read is refused on loading
//! ([`check_private_mode`]).

use std::fs::OpenOptions;
use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose,
};

use super::keys::check_name;

/// The CA's common name (the issuer name of every certificate of a deployment; the CAs of
/// two deployments differ by their keys).
const CA_NAME: &str = "wavechain deployment CA";
/// The orchestrator's identity (certificate common name and bundle name).
pub const ORCHESTRATOR: &str = "orchestrator";
/// The prefix of a host's identity: host `a` is `host-a`.
pub const HOST_PREFIX: &str = "host-";
/// The CA certificate's file name, in the key directory and in every bundle.
pub const CA_CERT: &str = "ca.crt";
const CA_KEY: &str = "ca.key";

/// What can go wrong making keys; each names the file or name involved.
#[derive(Debug, thiserror::Error)]
pub enum KeysError {
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    #[error("host name `{name}`: {reason}")]
    BadName { name: String, reason: String },
    #[error("making a certificate for {what}: {reason}")]
    Rcgen { what: String, reason: String },
}

fn file_err(path: &Path, e: impl std::fmt::Display) -> KeysError {
    KeysError::File { path: path.display().to_string(), reason: e.to_string() }
}

/// Refuses a private key file that its group or others may read or write.
pub fn check_private_mode(path: &Path) -> Result<(), String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(format!(
            "private key with mode {mode:04o}: group or others may read it; it must be 0600 (`chmod 600 {}`, or re-key)",
            path.display()
        ));
    }
    Ok(())
}

/// The identity of host `name`.
pub fn host_identity(name: &str) -> String {
    format!("{HOST_PREFIX}{name}")
}

fn ca_params() -> Result<CertificateParams, KeysError> {
    let mut p = CertificateParams::new(Vec::<String>::new())
        .map_err(|e| KeysError::Rcgen { what: "the CA".into(), reason: e.to_string() })?;
    p.distinguished_name.push(DnType::CommonName, CA_NAME);
    p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    Ok(p)
}

/// Writes `text` to a new file `path` with `mode`; an existing file is an error (keys
/// are never overwritten).
fn write_new(path: &Path, text: &str, mode: u32) -> Result<(), KeysError> {
    let mut f = OpenOptions::new().write(true).create_new(true).mode(mode).open(path).map_err(|e| file_err(path, e))?;
    f.write_all(text.as_bytes()).map_err(|e| file_err(path, e))?;
    f.sync_all().map_err(|e| file_err(path, e))
}

fn issue(dir: &Path, ca: &Issuer<'_, KeyPair>, ca_pem: &str, identity: &str) -> Result<PathBuf, KeysError> {
    let what = |e: rcgen::Error| KeysError::Rcgen { what: identity.to_string(), reason: e.to_string() };
    let mut p = CertificateParams::new(vec![identity.to_string()]).map_err(what)?;
    p.distinguished_name.push(DnType::CommonName, identity);
    p.is_ca = IsCa::ExplicitNoCa;
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    // Every identity both listens (hosts) and connects (hosts to hosts, the orchestrator).
    p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
    let key = KeyPair::generate().map_err(what)?;
    let cert = p.signed_by(&key, ca).map_err(what)?;
    let bundle = dir.join(identity);
    std::fs::create_dir(&bundle).map_err(|e| file_err(&bundle, e))?;
    write_new(&bundle.join(format!("{identity}.key")), &key.serialize_pem(), 0o600)?;
    write_new(&bundle.join(format!("{identity}.crt")), &cert.pem(), 0o644)?;
    write_new(&bundle.join(CA_CERT), ca_pem, 0o644)?;
    Ok(bundle)
}

fn check_host_name(name: &str) -> Result<(), KeysError> {
    check_name(name).map_err(|e| KeysError::BadName { name: name.to_string(), reason: e.to_string() })?;
    if host_identity(name) == ORCHESTRATOR {
        return Err(KeysError::BadName { name: name.into(), reason: "is the orchestrator's identity".into() });
    }
    Ok(())
}

/// `wavechain keys init DIR --hosts a,b`: a new CA in `dir` (which must not exist or be
/// empty), the orchestrator's bundle and one bundle per host. Returns the bundles made.
pub fn init(dir: &Path, hosts: &[String]) -> Result<Vec<PathBuf>, KeysError> {
    for (i, h) in hosts.iter().enumerate() {
        check_host_name(h)?;
        if hosts[..i].contains(h) {
            return Err(KeysError::BadName { name: h.clone(), reason: "named twice".into() });
        }
    }
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).map_err(|e| file_err(dir, e))?;
        if entries.next().is_some() {
            return Err(file_err(dir, "exists and is not empty (keys are never overwritten)"));
        }
    } else {
        std::fs::create_dir_all(dir).map_err(|e| file_err(dir, e))?;
    }
    let what = |e: rcgen::Error| KeysError::Rcgen { what: "the CA".into(), reason: e.to_string() };
    let ca_key = KeyPair::generate().map_err(what)?;
    let params = ca_params()?;
    let ca_cert = params.self_signed(&ca_key).map_err(what)?;
    write_new(&dir.join(CA_KEY), &ca_key.serialize_pem(), 0o600)?;
    write_new(&dir.join(CA_CERT), &ca_cert.pem(), 0o644)?;
    let ca = Issuer::new(params, ca_key);
    let mut made = vec![issue(dir, &ca, &ca_cert.pem(), ORCHESTRATOR)?];
    for h in hosts {
        made.push(issue(dir, &ca, &ca_cert.pem(), &host_identity(h))?);
    }
    Ok(made)
}

/// `wavechain keys add DIR NAME`: one more host's bundle, signed by the CA in `dir`.
pub fn add(dir: &Path, name: &str) -> Result<PathBuf, KeysError> {
    check_host_name(name)?;
    let key_path = dir.join(CA_KEY);
    check_private_mode(&key_path).map_err(|e| file_err(&key_path, e))?;
    let key_pem = std::fs::read_to_string(&key_path).map_err(|e| file_err(&key_path, e))?;
    let ca_key = KeyPair::from_pem(&key_pem).map_err(|e| file_err(&key_path, e))?;
    let cert_path = dir.join(CA_CERT);
    let ca_pem = std::fs::read_to_string(&cert_path).map_err(|e| file_err(&cert_path, e))?;
    let ca = Issuer::new(ca_params()?, ca_key);
    issue(dir, &ca, &ca_pem, &host_identity(name))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("wc-pki-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn init_and_add_make_private_keys_and_refuse_to_overwrite() {
        let d = scratch("init");
        let made = init(&d, &["a".into(), "b".into()]).expect("init");
        assert_eq!(made.len(), 3);
        add(&d, "c").expect("add");
        for (dir, id) in [
            (d.clone(), "ca".to_string()),
            (d.join("orchestrator"), ORCHESTRATOR.into()),
            (d.join("host-c"), "host-c".into()),
        ] {
            let key = dir.join(format!("{id}.key"));
            let mode = std::fs::metadata(&key).expect("key").permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{}", key.display());
        }
        assert!(add(&d, "c").is_err(), "a bundle is never overwritten");
        assert!(init(&d, &["x".into()]).is_err(), "a key directory is never overwritten");
        assert!(init(&scratch("bad"), &["a/b".into()]).is_err());
        let _ = std::fs::remove_dir_all(&d);
    }
}
