//! A run's own certificate authority and one certificate per host, for a
//! lab or a test: each host's certificate names it (its common name is
//! what the far relay's access control admits) and serves as both TLS
//! server and client (zenoh's mutual TLS). A fleet with its own PKI skips
//! this and passes its files to `--tls-*`.

use crate::link::TlsFiles;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use std::path::Path;

/// Why certificates could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CertError {
    /// rcgen refused a parameter.
    #[error("cannot make a certificate: {0}")]
    Make(#[from] rcgen::Error),
    /// Writing a file failed.
    #[error("cannot write `{path}`: {reason}")]
    Write {
        /// The file.
        path: String,
        /// The OS's reason.
        reason: String,
    },
    /// A host name that cannot be a file name.
    #[error("host name `{0}`: use [A-Za-z0-9-]")]
    Name(String),
}

/// Makes `dir/ca.pem` and, for each name, `dir/<name>.pem` and
/// `dir/<name>.key` (owner-only), valid for `localhost` and `hosts` (names
/// or IP addresses the far relay dials). Returns each host's files.
pub fn make(dir: &Path, names: &[&str], hosts: &[&str]) -> Result<Vec<TlsFiles>, CertError> {
    for n in names {
        if n.is_empty() || !n.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') {
            return Err(CertError::Name(n.to_string()));
        }
    }
    let write = |name: &str, text: &str| -> Result<std::path::PathBuf, CertError> {
        let path = dir.join(name);
        let err = |e: std::io::Error| CertError::Write {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(err)?;
        // a key is owner-only from its first byte (created 0600, not
        // chmodded after it was written)
        use std::io::Write;
        use std::os::unix::fs::OpenOptionsExt;
        let mode = if name.ends_with(".key") { 0o600 } else { 0o644 };
        let _ = std::fs::remove_file(&path);
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(mode)
            .open(&path)
            .map_err(err)?;
        f.write_all(text.as_bytes()).map_err(err)?;
        Ok(path)
    };
    let ca_key = KeyPair::generate()?;
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name
        .push(DnType::CommonName, "elhplan run authority");
    ca.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let ca_cert = ca.self_signed(&ca_key)?;
    let ca_path = write("ca.pem", &ca_cert.pem())?;
    let issuer = Issuer::new(ca, ca_key);
    let mut sans: Vec<String> = vec!["localhost".into(), "127.0.0.1".into()];
    sans.extend(hosts.iter().map(|h| h.to_string()));
    let mut out = Vec::new();
    for name in names {
        let key = KeyPair::generate()?;
        let mut p = CertificateParams::new(sans.clone())?;
        p.distinguished_name.push(DnType::CommonName, *name);
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        let cert = p.signed_by(&key, &issuer)?;
        out.push(TlsFiles {
            ca: ca_path.clone(),
            cert: write(&format!("{name}.pem"), &cert.pem())?,
            key: write(&format!("{name}.key"), &key.serialize_pem())?,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn makes_a_ca_and_one_pair_per_host() {
        let dir = std::env::temp_dir().join(format!("elh-certs-{}", std::process::id()));
        let files = make(&dir, &["robots", "planner"], &[]).expect("certs");
        assert_eq!(files.len(), 2);
        for f in &files {
            let cert = std::fs::read_to_string(&f.cert).unwrap_or_default();
            assert!(cert.starts_with("-----BEGIN CERTIFICATE-----"));
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&f.key)
                .map(|m| m.permissions().mode())
                .unwrap_or(0);
            assert_eq!(mode & 0o077, 0, "keys are owner-only");
        }
        assert!(make(&dir, &["bad/name"], &[]).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
