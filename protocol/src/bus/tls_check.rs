//! A TLS Zenoh config's own certificate, checked before the session opens:
//! one that has expired, is not valid yet, or was not issued by the CA the
//! config trusts (another fleet's) would only be refused in the TLS
//! handshake, again and again, with the reason deep in Zenoh's logs. Here
//! the side that holds it is told at once, with the dates and the names.

use std::path::{Path, PathBuf};

use x509_parser::prelude::{FromDer, X509Certificate};
use x509_parser::time::ASN1Time;

/// The certificate files that a Zenoh config names (`transport/link/tls/…`).
fn tls_path(config: &zenoh::Config, key: &str) -> Option<PathBuf> {
    let text = config.get_json(&format!("transport/link/tls/{key}")).ok()?;
    let path: Option<String> = serde_json::from_str(&text).ok()?;
    path.map(PathBuf::from)
}

/// Parse the first certificate of the PEM file at `path` and run `check` on it.
fn with_certificate<T>(path: &Path, check: impl FnOnce(&X509Certificate<'_>) -> T) -> Result<T, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let (_, pem) = x509_parser::pem::parse_x509_pem(&bytes)
        .map_err(|e| format!("{}: not a PEM certificate: {e}", path.display()))?;
    let (_, cert) = X509Certificate::from_der(&pem.contents)
        .map_err(|e| format!("{}: not an X.509 certificate: {e}", path.display()))?;
    Ok(check(&cert))
}

/// Check the config's own certificates (`connect_certificate`,
/// `listen_certificate`) at `now`: valid now, and issued by the subject of
/// its `root_ca_certificate`. A config without TLS files passes.
pub fn check_own_certificates(config: &zenoh::Config, now: ASN1Time) -> Result<(), String> {
    let ca = match tls_path(config, "root_ca_certificate") {
        Some(path) => Some((with_certificate(&path, |c| c.subject().to_string())?, path)),
        None => None,
    };
    for key in ["connect_certificate", "listen_certificate"] {
        let Some(path) = tls_path(config, key) else { continue };
        let problem = with_certificate(&path, |cert| {
            let v = cert.validity();
            let (from, to) = (v.not_before, v.not_after);
            if now < from {
                return Some(format!("is not valid before {from} (valid {from} to {to})"));
            }
            if now > to {
                return Some(format!("expired on {to} (valid {from} to {to}): renew it (`p2x certs --renew ID`)"));
            }
            match &ca {
                Some((ca_subject, ca_path)) if *ca_subject != cert.issuer().to_string() => Some(format!(
                    "was issued by `{}`, not by the CA this config trusts (`{ca_subject}`, {}): it belongs to another fleet",
                    cert.issuer(),
                    ca_path.display()
                )),
                _ => None,
            }
        })?;
        if let Some(problem) = problem {
            return Err(format!("the certificate {} ({key}) {problem}", path.display()));
        }
    }
    Ok(())
}
