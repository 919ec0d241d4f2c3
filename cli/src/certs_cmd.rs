//! `p2x certs`: a fleet's certificate authority, one certificate per robot
//! (common name = its id), one for the coordinator and one for a router, and
//! the Zenoh configs that use them: the coordinator as a mutual-TLS router
//! whose access control confines robot K to `p2x/<fleet>/robot/K/**`
//! (`coordinator.json5`), or a standalone router with the same access control
//! (`router.json5`) and the coordinator as its client
//! (`coordinator-client.json5`); each robot a client (`robot-K.json5`).
//! Certificates end: each is valid for `--valid-days` from `--valid-from`;
//! `--renew K` issues robot K a new one from the fleet's CA, and
//! `--revoke K` removes robot K from the fleet (its files deleted, the
//! access control regenerated: a revoked robot may only say hello, and the
//! coordinator answers with a refusal that names the revocation). What the
//! fleet is lives in `fleet.json` beside the files.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
    KeyUsagePurpose,
};
use serde::{Deserialize, Serialize};

/// Arguments of `p2x certs`.
#[derive(Debug, clap::Args)]
pub struct CertsArgs {
    /// Fleet name (the key prefix `p2x/<fleet>/`); needed to make a fleet.
    #[arg(long)]
    pub fleet: Option<String>,
    /// Robots: ids 1..=N get a certificate each; needed to make a fleet.
    #[arg(long)]
    pub robots: Option<u32>,
    /// Directory to write into (created; existing files are replaced), or
    /// the fleet's directory for `--renew` and `--revoke`.
    #[arg(long)]
    pub out: PathBuf,
    /// Host names or addresses the coordinator is reached at (its certificate's names).
    #[arg(long, value_delimiter = ',', default_value = "localhost,127.0.0.1")]
    pub coordinator_host: Vec<String>,
    /// Endpoint the coordinator listens on and robots connect to.
    #[arg(long, default_value = "tls/127.0.0.1:7448")]
    pub endpoint: String,
    /// Certificates are valid for this many days (the CA for ten years).
    #[arg(long, default_value_t = 365)]
    pub valid_days: u32,
    /// First day of validity, YYYY-MM-DD (UTC); default: now.
    #[arg(long, value_parser = parse_day)]
    pub valid_from: Option<time::OffsetDateTime>,
    /// Issue these robots (ids, comma-separated) new keys and certificates
    /// from the fleet's CA in `--out`, valid from `--valid-from` for `--valid-days`.
    #[arg(long, value_delimiter = ',', conflicts_with_all = ["fleet", "robots", "revoke"])]
    pub renew: Vec<u32>,
    /// Remove these robots (ids, comma-separated) from the fleet in `--out`:
    /// their files are deleted and the access control regenerated.
    #[arg(long, value_delimiter = ',', conflicts_with_all = ["fleet", "robots"])]
    pub revoke: Vec<u32>,
}

/// `YYYY-MM-DD` as midnight UTC.
fn parse_day(text: &str) -> std::result::Result<time::OffsetDateTime, String> {
    let bad = || format!("`{text}`: expected a day as YYYY-MM-DD");
    let parts: Vec<&str> = text.split('-').collect();
    let [y, m, d] = parts[..] else { return Err(bad()) };
    let (y, m, d): (i32, u8, u8) =
        (y.parse().map_err(|_| bad())?, m.parse().map_err(|_| bad())?, d.parse().map_err(|_| bad())?);
    let month = time::Month::try_from(m).map_err(|_| bad())?;
    let date = time::Date::from_calendar_date(y, month, d).map_err(|e| format!("`{text}`: {e}"))?;
    Ok(date.midnight().assume_utc())
}

/// When certificates are valid.
#[derive(Debug, Clone, Copy)]
pub struct Validity {
    /// From.
    pub not_before: time::OffsetDateTime,
    /// For this many days.
    pub days: u32,
}

impl Validity {
    /// From now, for a year.
    pub fn year_from_now() -> Self {
        Self { not_before: time::OffsetDateTime::now_utc(), days: 365 }
    }
    fn apply(&self, p: &mut CertificateParams, days: u32) {
        p.not_before = self.not_before;
        p.not_after = self.not_before + time::Duration::days(i64::from(days));
    }
}

/// What a fleet is (`fleet.json` beside its files).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FleetSpec {
    /// Fleet name.
    pub fleet: String,
    /// Robots in the fleet.
    pub robots: Vec<u32>,
    /// Robots removed from it (`--revoke`).
    pub revoked: Vec<u32>,
    /// The coordinator's endpoint.
    pub endpoint: String,
    /// The coordinator's host names.
    pub hosts: Vec<String>,
}

/// The fleet description's file name.
pub const FLEET_FILE: &str = "fleet.json";

/// Prefix of a revoked robot's access-control policy id (`revoked<K>`).
const REVOKED_POLICY: &str = "revoked";

/// Robots that the access control of the Zenoh config at `path` names as
/// revoked (the coordinator refuses their hellos with the reason).
pub fn revoked_in_config(path: &Path) -> Result<std::collections::BTreeSet<u32>> {
    let config = zenoh::Config::from_file(path).map_err(|e| anyhow::anyhow!("config {}: {e}", path.display()))?;
    let acl: serde_json::Value = config
        .get_json("access_control")
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or(serde_json::Value::Null);
    Ok(acl["policies"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|p| p["id"].as_str()?.strip_prefix(REVOKED_POLICY)?.parse().ok())
        .collect())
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
    validity: Validity,
) -> Result<(rcgen::Certificate, KeyPair)> {
    let key = KeyPair::generate().context("generating a key")?;
    let mut p = CertificateParams::new(names.to_vec()).context("certificate names")?;
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, cn);
    p.distinguished_name = dn;
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
    p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
    validity.apply(&mut p, validity.days);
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
/// the status; a revoked robot may only say hello and hear the refusal.
fn access_control(spec: &FleetSpec, coordinator_is_client: bool) -> serde_json::Value {
    let fleet = &spec.fleet;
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
    // a revoked robot may say hello to the coordinator that refuses it; a
    // standalone router does not know to, so there it may do nothing at all
    let revoked = if coordinator_is_client { &[][..] } else { &spec.revoked[..] };
    for &k in revoked {
        // its hello, and the refusal back; the status tells it a coordinator
        // is up (a robot says hello again when it hears one)
        let (hello, control) = (format!("p2x/{fleet}/robot/{k}/hello"), format!("p2x/{fleet}/robot/{k}/control"));
        let status = format!("p2x/{fleet}/coordinator/status");
        rules.push(serde_json::json!({
            "id": format!("x{k}-in"), "flows": ["ingress"], "permission": "allow",
            "messages": ["put"], "key_exprs": [hello],
        }));
        rules.push(serde_json::json!({
            "id": format!("x{k}-sub"), "flows": ["ingress"], "permission": "allow",
            // (a publisher's interest in the subscribers of its key counts as one)
            "messages": ["declare_subscriber"], "key_exprs": [hello.clone(), control.clone(), status.clone()],
        }));
        rules.push(serde_json::json!({
            "id": format!("x{k}-out"), "flows": ["egress"], "permission": "allow",
            "messages": ["put"], "key_exprs": [control, status],
        }));
        // the coordinator's subscriptions, so that its hello is sent at all
        rules.push(serde_json::json!({
            "id": format!("x{k}-interest"), "flows": ["egress"], "permission": "allow",
            "messages": ["declare_subscriber"], "key_exprs": [format!("p2x/{fleet}/**")],
        }));
        subjects.push(serde_json::json!({ "id": format!("revoked{k}"), "cert_common_names": [k.to_string()] }));
        policies.push(serde_json::json!({
            "id": format!("{REVOKED_POLICY}{k}"),
            "rules": [format!("x{k}-in"), format!("x{k}-sub"), format!("x{k}-out"), format!("x{k}-interest")],
            "subjects": [format!("revoked{k}")],
        }));
    }
    for &k in &spec.robots {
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

/// Write the CA, the certificates and the Zenoh configs of a fleet to `dir`,
/// valid for a year from now.
pub fn write_fleet(fleet: &str, robots: u32, dir: &Path, hosts: &[String], endpoint: &str) -> Result<FleetFiles> {
    write_fleet_valid(fleet, robots, dir, hosts, endpoint, Validity::year_from_now())
}

fn check_name(fleet: &str, endpoint: &str) -> Result<()> {
    if fleet.is_empty() || !fleet.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
        bail!("--fleet `{fleet}` must be letters, digits, `-` or `_`");
    }
    if !endpoint.starts_with("tls/") {
        bail!("--endpoint `{endpoint}` must be a TLS endpoint (tls/HOST:PORT)");
    }
    Ok(())
}

/// The fleet CA's parameters (the same every time, so that the CA can be
/// rebuilt from its key to sign a renewal).
fn ca_params(fleet: &str, validity: Validity) -> Result<CertificateParams> {
    let mut p = CertificateParams::new(Vec::<String>::new()).context("CA parameters")?;
    p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, format!("p2x fleet {fleet} CA"));
    p.distinguished_name = dn;
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity.apply(&mut p, 3650);
    Ok(p)
}

/// [`write_fleet`] with certificates valid as `validity` says.
pub fn write_fleet_valid(
    fleet: &str,
    robots: u32,
    dir: &Path,
    hosts: &[String],
    endpoint: &str,
    validity: Validity,
) -> Result<FleetFiles> {
    if robots == 0 || robots > MAX_ROBOTS {
        bail!("--robots must be between 1 and {MAX_ROBOTS}, got {robots}");
    }
    check_name(fleet, endpoint)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let dir = dir.canonicalize().with_context(|| format!("resolving {}", dir.display()))?;
    let ca_key = KeyPair::generate().context("generating the CA key")?;
    let ca = ca_params(fleet, validity)?.self_signed(&ca_key).context("self-signing the CA")?;
    write(&dir, "ca.pem", &ca.pem())?;
    write(&dir, "ca.key", &ca_key.serialize_pem())?;
    let (cert, key) = issue(COORDINATOR_CN, hosts, &ca, &ca_key, validity)?;
    write(&dir, "coordinator.pem", &cert.pem())?;
    write(&dir, "coordinator.key", &key.serialize_pem())?;
    let (cert, key) = issue("router", hosts, &ca, &ca_key, validity)?;
    write(&dir, "router.pem", &cert.pem())?;
    write(&dir, "router.key", &key.serialize_pem())?;
    let spec = FleetSpec {
        fleet: fleet.to_string(),
        robots: (1..=robots).collect(),
        revoked: vec![],
        endpoint: endpoint.to_string(),
        hosts: hosts.to_vec(),
    };
    write_configs(&dir, &spec)?;
    let c = (dir.join("ca.pem"), dir.join("coordinator.pem"), dir.join("coordinator.key"));
    write(&dir, "coordinator-client.json5", &client_config(fleet, "the coordinator", endpoint, &c.0, &c.1, &c.2))?;
    for k in 1..=robots {
        issue_robot(&dir, &spec, k, &ca, &ca_key, validity)?;
    }
    Ok(FleetFiles { coordinator_config: dir.join("coordinator.json5"), dir })
}

/// Robot `k`'s key, certificate and Zenoh config.
fn issue_robot(
    dir: &Path,
    spec: &FleetSpec,
    k: u32,
    ca: &rcgen::Certificate,
    ca_key: &KeyPair,
    validity: Validity,
) -> Result<()> {
    let (cert, key) = issue(&k.to_string(), &[format!("robot-{k}")], ca, ca_key, validity)?;
    let pem = write(dir, &format!("robot-{k}.pem"), &cert.pem())?;
    let key = write(dir, &format!("robot-{k}.key"), &key.serialize_pem())?;
    let robot = client_config(&spec.fleet, &format!("robot {k}"), &spec.endpoint, &dir.join("ca.pem"), &pem, &key);
    write(dir, &format!("robot-{k}.json5"), &robot)?;
    Ok(())
}

/// The router configs (their access control names the robots) and `fleet.json`.
fn write_configs(dir: &Path, spec: &FleetSpec) -> Result<()> {
    let ca = dir.join("ca.pem");
    let fleet = &spec.fleet;
    for (file, who, client, run) in [
        (
            "coordinator.json5",
            "coordinator",
            false,
            "run `p2x daemon --transport zenoh --fleet FLEET --zenoh-config <this file>`",
        ),
        ("router.json5", "router", true, "run `zenohd -c <this file>` or `p2x router --zenoh-config <this file>`"),
    ] {
        let title = if client {
            format!("p2x fleet `{fleet}`: a standalone Zenoh router with mutual TLS and access control.")
        } else {
            format!("p2x fleet `{fleet}`: the coordinator as a Zenoh router with mutual TLS and access control.")
        };
        let title = format!("{title}\n// Made by `p2x certs`; {}.", run.replace("FLEET", fleet));
        let tls = (&ca as &Path, &dir.join(format!("{who}.pem")) as &Path, &dir.join(format!("{who}.key")) as &Path);
        write(dir, file, &router_config(&title, &spec.endpoint, tls, &access_control(spec, client))?)?;
    }
    write(dir, FLEET_FILE, &serde_json::to_string_pretty(spec)?)?;
    Ok(())
}

/// The fleet in `dir` and its CA (rebuilt from its key: same name, same key).
fn open_fleet(dir: &Path) -> Result<(FleetSpec, rcgen::Certificate, KeyPair)> {
    let path = dir.join(FLEET_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("reading {} (is {} a fleet made by `p2x certs`?)", path.display(), dir.display()))?;
    let spec: FleetSpec = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let key_path = dir.join("ca.key");
    let pem = std::fs::read_to_string(&key_path).with_context(|| format!("reading {}", key_path.display()))?;
    let ca_key = KeyPair::from_pem(&pem).with_context(|| format!("parsing {}", key_path.display()))?;
    let ca = ca_params(&spec.fleet, Validity::year_from_now())?.self_signed(&ca_key).context("rebuilding the CA")?;
    Ok((spec, ca, ca_key))
}

/// `--renew`: new keys and certificates for `ids`.
fn renew(dir: &Path, ids: &[u32], validity: Validity) -> Result<()> {
    let (spec, ca, ca_key) = open_fleet(dir)?;
    for &k in ids {
        if spec.revoked.contains(&k) {
            bail!("robot {k} is revoked from fleet `{}`: it gets no new certificate", spec.fleet);
        }
        if !spec.robots.contains(&k) {
            bail!("robot {k} is not in fleet `{}` (robots {:?})", spec.fleet, spec.robots);
        }
        issue_robot(dir, &spec, k, &ca, &ca_key, validity)?;
        println!("robot {k}: a new certificate, valid {} days from {}", validity.days, validity.not_before.date());
    }
    Ok(())
}

/// `--revoke`: `ids` out of the fleet.
fn revoke(dir: &Path, ids: &[u32]) -> Result<()> {
    let (mut spec, _, _) = open_fleet(dir)?;
    for &k in ids {
        if !spec.robots.contains(&k) {
            bail!("robot {k} is not in fleet `{}` (robots {:?})", spec.fleet, spec.robots);
        }
        spec.robots.retain(|&r| r != k);
        spec.revoked.push(k);
        for ext in ["pem", "key", "json5"] {
            let path = dir.join(format!("robot-{k}.{ext}"));
            if path.exists() {
                std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
            }
        }
    }
    write_configs(dir, &spec)?;
    println!(
        "fleet `{}`: revoked {ids:?}; restart the coordinator (or router) with its regenerated config",
        spec.fleet
    );
    Ok(())
}

/// Run `p2x certs`.
pub fn run(args: &CertsArgs) -> Result<()> {
    let validity =
        Validity { not_before: args.valid_from.unwrap_or_else(time::OffsetDateTime::now_utc), days: args.valid_days };
    if args.valid_days == 0 {
        bail!("--valid-days must be at least 1");
    }
    if !args.revoke.is_empty() {
        return revoke(&args.out, &args.revoke);
    }
    if !args.renew.is_empty() {
        return renew(&args.out, &args.renew, validity);
    }
    let (Some(fleet), Some(robots)) = (&args.fleet, args.robots) else {
        bail!("making a fleet needs --fleet and --robots (or --renew / --revoke on an existing one)");
    };
    let files = write_fleet_valid(fleet, robots, &args.out, &args.coordinator_host, &args.endpoint, validity)?;
    println!(
        "fleet `{fleet}`: CA, coordinator and {robots} robot certificates and Zenoh configs in {}",
        files.dir.display()
    );
    println!("coordinator: {}", files.coordinator_config.display());
    println!("robot 1:     {}", files.robot_config(1).display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policies(acl: &serde_json::Value) -> Vec<String> {
        acl["policies"].as_array().unwrap().iter().map(|p| p["id"].as_str().unwrap().to_string()).collect()
    }

    #[test]
    fn a_revoked_robot_may_only_say_hello_to_the_coordinator_and_nothing_through_a_router() {
        let spec = FleetSpec {
            fleet: "f".into(),
            robots: vec![1, 2],
            revoked: vec![3],
            endpoint: "tls/127.0.0.1:7448".into(),
            hosts: vec![],
        };
        let coordinator = access_control(&spec, false);
        assert_eq!(policies(&coordinator), ["revoked3", "robot1", "robot2"]);
        let puts: Vec<&serde_json::Value> = coordinator["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["id"].as_str().unwrap().starts_with("x3") && r["flows"][0] == "ingress")
            .filter(|r| r["messages"].as_array().unwrap().iter().any(|m| m == "put"))
            .collect();
        assert_eq!(puts.len(), 1);
        assert_eq!(puts[0]["key_exprs"], serde_json::json!(["p2x/f/robot/3/hello"]));
        assert_eq!(policies(&access_control(&spec, true)), ["coordinator", "robot1", "robot2"]);
    }

    #[test]
    fn days_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_day("2020-02-29").unwrap().unix_timestamp(), 1_582_934_400);
        for bad in ["2021-02-29", "2020-13-01", "20200101", "2020-1-x", ""] {
            assert!(parse_day(bad).is_err(), "{bad}");
        }
    }
}
