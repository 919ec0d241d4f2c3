//! Why a TLS client cannot join: Zenoh retries a refused TLS handshake
//! forever and says why only at debug level, so a robot whose certificate
//! the coordinator refuses (another fleet's CA, expired there) or whose
//! coordinator belongs to another fleet would wait in silence. The probe
//! makes the same mutual-TLS handshake with the config's own files, once
//! the endpoint answers, and names the refusal in one line. A coordinator
//! that is not up yet is no refusal: the probe tries again.

use std::io::{ErrorKind, Read};
use std::net::{TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, ServerName};

/// A client config's TLS files and the endpoint it connects to.
#[derive(Debug, Clone)]
pub struct ProbeTarget {
    /// `host:port` of the first `tls/` endpoint.
    pub address: String,
    /// The CA the client trusts.
    pub ca: PathBuf,
    /// Its own certificate and key.
    pub cert: PathBuf,
    /// See `cert`.
    pub key: PathBuf,
}

/// What the probe learned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Probe {
    /// The handshake held: the certificate is accepted.
    Accepted,
    /// Nobody answered (yet).
    Unreachable,
    /// The handshake was refused, and why.
    Refused(String),
}

/// The probe target of a Zenoh client config with mutual TLS, if it is one.
pub fn target_of(config: &zenoh::Config) -> Option<ProbeTarget> {
    let get = |key: &str| -> Option<String> { serde_json::from_str(&config.get_json(key).ok()?).ok()? };
    let endpoints: Vec<String> = serde_json::from_str(&config.get_json("connect/endpoints").ok()?).ok()?;
    let address = endpoints.iter().find_map(|e| e.strip_prefix("tls/"))?.split('#').next()?.to_string();
    Some(ProbeTarget {
        address,
        ca: get("transport/link/tls/root_ca_certificate")?.into(),
        cert: get("transport/link/tls/connect_certificate")?.into(),
        key: get("transport/link/tls/connect_private_key")?.into(),
    })
}

/// One mutual-TLS handshake with `target`, waiting at most `timeout` at each step.
pub fn probe(target: &ProbeTarget, timeout: Duration) -> Probe {
    match try_probe(target, timeout) {
        Ok(p) => p,
        Err(reason) => Probe::Refused(reason),
    }
}

fn try_probe(t: &ProbeTarget, timeout: Duration) -> Result<Probe, String> {
    let mut roots = rustls::RootCertStore::empty();
    for cert in CertificateDer::pem_file_iter(&t.ca).map_err(|e| format!("{}: {e}", t.ca.display()))? {
        roots.add(cert.map_err(|e| format!("{}: {e}", t.ca.display()))?).map_err(|e| e.to_string())?;
    }
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(&t.cert)
        .map_err(|e| format!("{}: {e}", t.cert.display()))?
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{}: {e}", t.cert.display()))?;
    let key = PrivateKeyDer::from_pem_file(&t.key).map_err(|e| format!("{}: {e}", t.key.display()))?;
    // ring's provider, as Zenoh's TLS link uses (rustls deprecates it for
    // lacking post-quantum key exchange; the handshake matches Zenoh's)
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_protocol_versions(&[&rustls::version::TLS13])
        .map_err(|e| e.to_string())?
        .with_root_certificates(roots)
        .with_client_auth_cert(chain, key)
        .map_err(|e| format!("{}: {e}", t.cert.display()))?;
    let host = t.address.rsplit_once(':').map_or(t.address.as_str(), |(h, _)| h.trim_matches(['[', ']']));
    let name = ServerName::try_from(host.to_string()).map_err(|e| format!("`{host}`: {e}"))?;
    let Some(addr) = t.address.to_socket_addrs().ok().and_then(|mut a| a.next()) else { return Ok(Probe::Unreachable) };
    let Ok(mut socket) = TcpStream::connect_timeout(&addr, timeout) else { return Ok(Probe::Unreachable) };
    socket.set_read_timeout(Some(timeout)).map_err(|e| e.to_string())?;
    socket.set_write_timeout(Some(timeout)).map_err(|e| e.to_string())?;
    let mut tls = rustls::ClientConnection::new(Arc::new(config), name).map_err(|e| e.to_string())?;
    let refused = |e: std::io::Error| {
        match e.get_ref().and_then(|inner| inner.downcast_ref::<rustls::Error>()) {
        Some(rustls::Error::InvalidCertificate(why)) => Some(format!(
            "the coordinator's certificate is not one this robot's CA ({}) accepts: {why:?} (another fleet's coordinator?)",
            t.ca.display()
        )),
        Some(rustls::Error::AlertReceived(alert)) => Some(format!(
            "the coordinator refused this robot's certificate {} ({alert:?}): issued by another fleet's CA, expired or not yet valid",
            t.cert.display()
        )),
        Some(other) => Some(format!("TLS handshake failed: {other}")),
        None => None,
    }
    };
    while tls.is_handshaking() {
        if let Err(e) = tls.complete_io(&mut socket) {
            return Ok(refused(e).map_or(Probe::Unreachable, Probe::Refused));
        }
    }
    // under TLS 1.3 the server judges the client's certificate after the
    // client has finished: a refusal is the first thing read
    let mut stream = rustls::Stream::new(&mut tls, &mut socket);
    let mut byte = [0u8; 1];
    match stream.read(&mut byte) {
        Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => Ok(Probe::Accepted),
        Err(e) => Ok(refused(e).map_or(Probe::Accepted, Probe::Refused)),
        Ok(_) => Ok(Probe::Accepted),
    }
}
