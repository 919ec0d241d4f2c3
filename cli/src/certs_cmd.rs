//! `p2x certs`: a fleet's certificate authority, one certificate per robot
//! (common name = its id), one for the coordinator and one for a router, and
//! the Zenoh configs that use them: the coordinator as a mutual-TLS router
//! whose access control confines robot K to `p2x/<fleet>/robot/K/**`
//! (`coordinator.json5`), or a standalone router with the same access control
//! (`router.json5`) and the coordinator as its client
//! (`coordinator-client.json5`); each robot a client (`robot-K.json5`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
    KeyUsagePurpose,
};

/// Arguments of `p2x certs`.
#[derive(Debug, clap::Args)]
pub struct CertsArgs {
    /// Fleet name (the key prefix `p2x/<fleet>/`).
    #[arg(long)]
    pub fleet: String,
    /// Robots: ids 1..=N get a certificate each.
    #[arg(long)]
    pub robots: u32,
    /// Directory to write into (created; existing files are replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// Host names or addresses the coordinator is reached at (its certificate's names).
    #[arg(long, value_delimiter = ',', default_value = "localhost,127.0.0.1")]
    pub coordinator_host: Vec<String>,
    /// Endpoint the coordinator listens on and robots connect to.
    #[arg(long, default_value = "tls/127.0.0.1:7448")]
    pub endpoint: String,
}

/// Most robots one `p2x certs` call makes certificates for.
pub const MAX_ROBOTS: u32 = 4096;

/// Common name of the coordinator's certificate.
pub const COORDINATOR_CN: &str = "coordinator";

/// Paths of what [`write_fleet`] made.
#[derive(Debug, Clone)]
pub struct FleetFiles {
    /// The coordinator's Zenoh config (router, mutual TLS, access control).
    pub coordinator_config: PathBuf,
    /// Robot K's Zenoh config is `robot_config(K)`.
    pub dir: PathBuf,
}

impl FleetFiles {
    /// Robot `id`'s Zenoh config (client, its own certificate).
    pub fn robot_config(&self, id: u32) -> PathBuf {
        self.dir.join(format!("robot-{id}.json5"))
    }
}

fn issue(
    cn: &str,
    names: &[String],
    ca: &rcgen::Certificate,
    ca_key: &KeyPair,
) -> Result<(rcgen::Certificate, KeyPair)> {
    let key = KeyPair::generate().context("generating a key")?;
    let mut p = CertificateParams::new(names.to_vec()).context("certificate names")?;
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, cn);
    p.distinguished_name = dn;
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
    p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
    let cert = p.signed_by(&key, ca, ca_key).context("signing a certificate")?;
    Ok((cert, key))
}

fn write(dir: &Path, name: &str, text: &str) -> Result<PathBuf> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

fn quoted(p: &Path) -> String {
    serde_json::to_string(&p.display().to_string()).unwrap_or_default()
}

/// The coordinator's access control: default deny; robot K may publish and
/// hold its token only under its own keys and read only its own keys and
/// the status.
fn access_control(fleet: &str, robots: u32, coordinator_is_client: bool) -> serde_json::Value {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    if coordinator_is_client {
        // a standalone router: the coordinator (its own certificate) may do anything in the fleet
        let all = [
            "put",
            "delete",
            "declare_subscriber",
            "query",
            "declare_queryable",
            "reply",
            "liveliness_token",
            "declare_liveliness_subscriber",
            "liveliness_query",
        ];
        rules.push(serde_json::json!({
            "id": "coordinator", "flows": ["ingress", "egress"], "permission": "allow",
            "messages": all, "key_exprs": [format!("p2x/{fleet}/**")],
        }));
        subjects.push(serde_json::json!({ "id": "coordinator", "cert_common_names": [COORDINATOR_CN] }));
        policies
            .push(serde_json::json!({ "id": "coordinator", "rules": ["coordinator"], "subjects": ["coordinator"] }));
    }
    for k in 1..=robots {
        let own = format!("p2x/{fleet}/robot/{k}/**");
        let status = format!("p2x/{fleet}/coordinator/status");
        rules.push(serde_json::json!({
            "id": format!("r{k}-in"), "flows": ["ingress"], "permission": "allow",
            "messages": ["put", "delete", "declare_subscriber"], "key_exprs": [own, status],
        }));
        rules.push(serde_json::json!({
            "id": format!("r{k}-alive"), "flows": ["ingress"], "permission": "allow",
            "messages": ["liveliness_token"], "key_exprs": [format!("p2x/{fleet}/alive/{k}")],
        }));
        rules.push(serde_json::json!({
            "id": format!("r{k}-out"), "flows": ["egress"], "permission": "allow",
            "messages": ["put", "delete"], "key_exprs": [own, status],
        }));
        rules.push(serde_json::json!({
            "id": format!("r{k}-interest"), "flows": ["egress"], "permission": "allow",
            "messages": ["declare_subscriber", "declare_liveliness_subscriber"], "key_exprs": [format!("p2x/{fleet}/**")],
        }));
        subjects.push(serde_json::json!({ "id": format!("robot{k}"), "cert_common_names": [k.to_string()] }));
        policies.push(serde_json::json!({
            "id": format!("robot{k}"),
            "rules": [format!("r{k}-in"), format!("r{k}-alive"), format!("r{k}-out"), format!("r{k}-interest")],
            "subjects": [format!("robot{k}")],
        }));
    }
    serde_json::json!({
        "enabled": true, "default_permission": "deny",
        "rules": rules, "subjects": subjects, "policies": policies,
    })
}

/// A mutual-TLS Zenoh router config: `(CA, certificate, key)` files and the access control.
fn router_config(title: &str, endpoint: &str, tls: (&Path, &Path, &Path), acl: &serde_json::Value) -> Result<String> {
    let max = p2x_protocol::codec::MAX_MESSAGE_BYTES + (64 << 10);
    Ok(format!(
        "// {title}\n\
         {{\n  mode: \"router\",\n  listen: {{ endpoints: [\"{endpoint}\"] }},\n\
         \x20 scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},\n\
         \x20 transport: {{ link: {{ rx: {{ max_message_size: {max} }}, tls: {{\n\
         \x20   root_ca_certificate: {}, listen_certificate: {}, listen_private_key: {},\n\
         \x20   enable_mtls: true, verify_name_on_connect: true }} }} }},\n\
         \x20 access_control: {},\n}}\n",
        quoted(tls.0),
        quoted(tls.1),
        quoted(tls.2),
        serde_json::to_string_pretty(acl)?
    ))
}

/// A Zenoh client config with its own certificate.
fn client_config(fleet: &str, who: &str, endpoint: &str, ca: &Path, cert: &Path, key: &Path) -> String {
    format!(
        "// p2x fleet `{fleet}`, {who}: a Zenoh client of the fleet's router, with its own certificate.\n\
         // Made by `p2x certs`; pass it as `--zenoh-config <this file>` with `--transport zenoh --fleet {fleet}`.\n\
         {{\n  mode: \"client\",\n\
         \x20 // keep trying: robots may start before the coordinator, and it may restart\n\
         \x20 connect: {{ endpoints: [\"{endpoint}\"], timeout_ms: -1, exit_on_failure: false }},\n\
         \x20 scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},\n\
         \x20 transport: {{ link: {{ tls: {{\n\
         \x20   root_ca_certificate: {}, connect_certificate: {}, connect_private_key: {},\n\
         \x20   enable_mtls: true, verify_name_on_connect: true }} }} }},\n}}\n",
        quoted(ca),
        quoted(cert),
        quoted(key)
    )
}

/// Write the CA, the certificates and the Zenoh configs of a fleet to `dir`.
pub fn write_fleet(fleet: &str, robots: u32, dir: &Path, hosts: &[String], endpoint: &str) -> Result<FleetFiles> {
    if robots == 0 || robots > MAX_ROBOTS {
        bail!("--robots must be between 1 and {MAX_ROBOTS}, got {robots}");
    }
    if fleet.is_empty() || !fleet.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
        bail!("--fleet `{fleet}` must be letters, digits, `-` or `_`");
    }
    if !endpoint.starts_with("tls/") {
        bail!("--endpoint `{endpoint}` must be a TLS endpoint (tls/HOST:PORT)");
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let dir = dir.canonicalize().with_context(|| format!("resolving {}", dir.display()))?;
    let ca_key = KeyPair::generate().context("generating the CA key")?;
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).context("CA parameters")?;
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, format!("p2x fleet {fleet} CA"));
    ca_params.distinguished_name = dn;
    ca_params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    let ca = ca_params.self_signed(&ca_key).context("self-signing the CA")?;
    let ca_pem = write(&dir, "ca.pem", &ca.pem())?;
    write(&dir, "ca.key", &ca_key.serialize_pem())?;
    let (cert, key) = issue(COORDINATOR_CN, hosts, &ca, &ca_key)?;
    let c_pem = write(&dir, "coordinator.pem", &cert.pem())?;
    let c_key = write(&dir, "coordinator.key", &key.serialize_pem())?;
    let coordinator = router_config(
        &format!(
            "p2x fleet `{fleet}`: the coordinator as a Zenoh router with mutual TLS and access control.\n\
             // Made by `p2x certs`; run `p2x daemon --transport zenoh --fleet {fleet} --zenoh-config <this file>`."
        ),
        endpoint,
        (&ca_pem, &c_pem, &c_key),
        &access_control(fleet, robots, false),
    )?;
    let coordinator_config = write(&dir, "coordinator.json5", &coordinator)?;
    // the other topology: a standalone router (zenohd or `p2x router`) with the
    // same access control, the coordinator one of its clients
    let (cert, key) = issue("router", hosts, &ca, &ca_key)?;
    let (r_pem, r_key) = (write(&dir, "router.pem", &cert.pem())?, write(&dir, "router.key", &key.serialize_pem())?);
    let router = router_config(
        &format!(
            "p2x fleet `{fleet}`: a standalone Zenoh router with mutual TLS and access control.\n\
             // Made by `p2x certs`; run `zenohd -c <this file>` or `p2x router --zenoh-config <this file>`."
        ),
        endpoint,
        (&ca_pem, &r_pem, &r_key),
        &access_control(fleet, robots, true),
    )?;
    write(&dir, "router.json5", &router)?;
    write(
        &dir,
        "coordinator-client.json5",
        &client_config(fleet, "the coordinator", endpoint, &ca_pem, &c_pem, &c_key),
    )?;
    for k in 1..=robots {
        let (cert, key) = issue(&k.to_string(), &[format!("robot-{k}")], &ca, &ca_key)?;
        let pem = write(&dir, &format!("robot-{k}.pem"), &cert.pem())?;
        let key = write(&dir, &format!("robot-{k}.key"), &key.serialize_pem())?;
        let robot = client_config(fleet, &format!("robot {k}"), endpoint, &ca_pem, &pem, &key);
        write(&dir, &format!("robot-{k}.json5"), &robot)?;
    }
    Ok(FleetFiles { coordinator_config, dir })
}

/// Run `p2x certs`.
pub fn run(args: &CertsArgs) -> Result<()> {
    let files = write_fleet(&args.fleet, args.robots, &args.out, &args.coordinator_host, &args.endpoint)?;
    println!(
        "fleet `{}`: CA, coordinator and {} robot certificates and Zenoh configs in {}",
        args.fleet,
        args.robots,
        files.dir.display()
    );
    println!("coordinator: {}", files.coordinator_config.display());
    println!("robot 1:     {}", files.robot_config(1).display());
    Ok(())
}
