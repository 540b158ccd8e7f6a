//! `apdl site`: writes a secured site (a router, stations, users) that works as written.
//! Nothing here is home-made security: Zenoh's TLS (mutual), user/password authentication
//! and access control do the work; this crate generates what they need, and `apdl router` runs the router.

mod access;
mod pki;
pub mod router;

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

pub use access::{AIS_IDENTITY, Role, station_identity};

/// The site's own record (`site.toml`): everything the generated files are made from.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Site {
    /// The names or addresses clients and stations reach the router by; the first is used.
    router_hosts: Vec<String>,
    /// The clients' port.
    port: u16,
    /// The stations' port, a listener of its own so that a flood on one cannot starve
    /// the other; none in a site made before it (its stations use `port`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    station_port: Option<u16>,
    stations: Vec<String>,
    users: Vec<User>,
    /// Whether the site has its AIS node (`ais-node`).
    #[serde(default)]
    ais: bool,
    /// The certificates revoked (`apdl site revoke`), which the router refuses.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    revoked: Vec<Revoked>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Revoked {
    /// Whose certificate it was.
    name: String,
    /// Its serial number, hexadecimal.
    serial: String,
    /// When it was revoked (UTC, RFC 3339).
    at: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct User {
    name: String,
    role: Role,
}

#[derive(Debug, clap::Subcommand)]
pub enum SiteCommand {
    /// Writes a new site into DIR: a CA, certificates, passwords, and the Zenoh
    /// configurations of the router, each station, an operator and an observer.
    Init(InitArgs),
    /// Adds a station (certificate, password, station-UNIT.json5) to the site in DIR.
    AddStation {
        /// The site's folder.
        dir: PathBuf,
        /// The station's unit name (as given to `apdl up --unit`).
        unit: String,
    },
    /// Adds the site's AIS node (certificate, password, ais-node.json5) to the site in DIR:
    /// only it may publish ships (`apdl ais --zenoh-config DIR/ais-node.json5`).
    AddAis {
        /// The site's folder.
        dir: PathBuf,
    },
    /// Adds a user (certificate, password, NAME.json5) to the site in DIR.
    AddUser {
        /// The site's folder.
        dir: PathBuf,
        /// The user's name.
        name: String,
        #[arg(long, value_enum)]
        role: Role,
    },
    /// Removes a user or a station: its password, key, certificate and file, and its
    /// rules (restart the router to apply it).
    Remove {
        /// The site's folder.
        dir: PathBuf,
        /// A user's name, or `station-UNIT`.
        name: String,
    },
    /// Gives a user or a station a new password (restart the router to apply it).
    Passwd {
        /// The site's folder.
        dir: PathBuf,
        /// A user's name, or `station-UNIT`.
        name: String,
    },
    /// Revokes a user's or a station's certificate and password, as when its file is
    /// stolen: the router refuses both from its next start; a new key, certificate and
    /// password replace them (install the new file where it runs).
    Revoke {
        /// The site's folder.
        dir: PathBuf,
        /// A user's name, `station-UNIT`, or `ais-node`.
        name: String,
    },
}

#[derive(Debug, clap::Args)]
pub struct InitArgs {
    /// The folder to write the site into (created; must be empty or absent).
    pub dir: PathBuf,
    /// The name or address the router is reached by, as many as it has; clients connect to the first.
    #[arg(long = "router-host", default_value = "localhost")]
    pub router_hosts: Vec<String>,
    /// The router's TLS port for clients (operators, observers, the AIS node).
    #[arg(long, default_value_t = 7448)]
    pub port: u16,
    /// The router's TLS port for stations, a listener of their own [default: --port + 1].
    #[arg(long)]
    pub station_port: Option<u16>,
    /// The stations of the site, by unit name.
    #[arg(long = "station", default_value = "apdl-1")]
    pub stations: Vec<String>,
    /// Also the site's AIS node (`ais-node.json5`), the one identity that publishes ships.
    #[arg(long)]
    pub ais: bool,
}

pub fn site(c: SiteCommand) -> anyhow::Result<()> {
    match c {
        SiteCommand::Init(a) => init(a),
        SiteCommand::AddStation { dir, unit } => {
            let (dir, mut site) = open(&dir)?;
            apdl_link::Unit::new(&unit)?;
            anyhow::ensure!(!site.stations.contains(&unit), "the site already has a station `{unit}`");
            site.stations.push(unit.clone());
            add_station(&dir, &site, &unit)?;
            finish(&dir, &site, &format!("station `{unit}`: {}", config_file(&dir, &station_identity(&unit)).display()))
        }
        SiteCommand::AddAis { dir } => {
            let (dir, mut site) = open(&dir)?;
            anyhow::ensure!(!site.ais, "the site already has its AIS node ({})", config_file(&dir, AIS_IDENTITY).display());
            site.ais = true;
            add_user(&dir, &site, AIS_IDENTITY)?;
            finish(&dir, &site, &format!("AIS node: {} (run `apdl ais --udp 0.0.0.0:10110 --zenoh-config` with it)", config_file(&dir, AIS_IDENTITY).display()))
        }
        SiteCommand::AddUser { dir, name, role } => {
            let (dir, mut site) = open(&dir)?;
            check_user_name(&name, &site)?;
            site.users.push(User { name: name.clone(), role });
            add_user(&dir, &site, &name)?;
            finish(&dir, &site, &format!("user `{name}` ({}): {}", role.name(), config_file(&dir, &name).display()))
        }
        SiteCommand::Remove { dir, name } => remove(&dir, &name),
        SiteCommand::Passwd { dir, name } => {
            let (dir, site) = open(&dir)?;
            let config = new_password(&dir, &site, &name)?;
            println!("new password for `{name}` in {} and {}", dir.join("credentials.txt").display(), config.display());
            println!("restart the router to apply it; the old password works until then");
            Ok(())
        }
        SiteCommand::Revoke { dir, name } => revoke(&dir, &name),
    }
}

/// A new password for a user or station, and its file rewritten with it.
fn new_password(dir: &Path, site: &Site, name: &str) -> anyhow::Result<PathBuf> {
    if let Some(unit) = name.strip_prefix("station-").filter(|u| site.stations.iter().any(|s| s == u)) {
        let password = set_password(dir, name)?;
        write_json(&config_file(dir, &station_identity(unit)), &station_config(dir, site, unit, &password), true)
    } else if site.users.iter().any(|u| u.name == name) || (site.ais && name == AIS_IDENTITY) {
        let password = set_password(dir, name)?;
        write_json(&config_file(dir, name), &client_config(dir, site, name, &password), true)
    } else {
        anyhow::bail!("the site has no user or station `{name}` (it has: {})", known(site).join(", "));
    }
}

/// Revokes `name`'s certificate (the site's list of revoked certificates, which the
/// router's listeners refuse in the TLS handshake) and password, and gives it new ones.
fn revoke(dir: &Path, name: &str) -> anyhow::Result<()> {
    let (dir, mut site) = open(dir)?;
    anyhow::ensure!(known(&site).iter().any(|k| k == name), "the site has no user or station `{name}` (it has: {})", known(&site).join(", "));
    let tls = dir.join("tls");
    // The list's path goes into the router's endpoints, whose syntax these would break.
    anyhow::ensure!(!dir.display().to_string().contains([';', '=', '#']), "{}: a site whose path has `;`, `=` or `#` cannot name its revoked certificates to the router; move it", dir.display());
    let serial = pki::serial_of(&tls.join(format!("{name}.pem")))?;
    let at = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    site.revoked.push(Revoked { name: name.to_owned(), serial: serial.clone(), at });
    let revoked = site
        .revoked
        .iter()
        .map(|r| Ok((r.serial.clone(), humantime::parse_rfc3339(&r.at).with_context(|| format!("in site.toml: `{}` (revoked {}) is no RFC 3339 time", r.at, r.name))?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    pki::write_revocations(&tls, &revoked, site.revoked.len() as u64)?;
    pki::new_leaf(&tls, name, &[])?;
    let file = new_password(&dir, &site, name)?;
    finish(
        &dir,
        &site,
        &format!(
            "revoked `{name}`'s certificate (serial {serial}) and password\n\
             to the router's machine: {}, {} and {} (readable by the router's user), then restart the router\n\
             to `{name}`: {} with {} and {}, then restart what uses it",
            dir.join("router.json5").display(),
            dir.join("credentials.txt").display(),
            tls.join(pki::REVOKED_FILE).display(),
            file.display(),
            tls.join(format!("{name}.pem")).display(),
            tls.join(format!("{name}.key")).display(),
        ),
    )
}

/// Takes a user or a station out of the site: password, key, certificate, file, rules.
fn remove(dir: &Path, name: &str) -> anyhow::Result<()> {
    let (dir, mut site) = open(dir)?;
    let before = (site.users.len(), site.stations.len(), site.ais);
    site.users.retain(|u| u.name != name);
    site.stations.retain(|s| station_identity(s) != name);
    site.ais &= name != AIS_IDENTITY;
    if (site.users.len(), site.stations.len(), site.ais) == before {
        anyhow::bail!("the site has no user or station `{name}` (it has: {})", known(&site).join(", "));
    }
    let kept: String = credentials_without(&dir, name)?.iter().map(|l| format!("{l}\n")).collect();
    write(&dir.join("credentials.txt"), &kept, true)?;
    for f in [config_file(&dir, name), dir.join("tls").join(format!("{name}.pem")), dir.join("tls").join(format!("{name}.key"))] {
        let _ = std::fs::remove_file(f);
    }
    finish(&dir, &site, &format!("removed `{name}`: its password, certificate and rules"))
}

fn init(a: InitArgs) -> anyhow::Result<()> {
    anyhow::ensure!(!a.router_hosts.is_empty(), "--router-host needs a name or address");
    anyhow::ensure!(a.port > 0, "--port must be 1 to 65535");
    let station_port = match a.station_port {
        Some(p) => p,
        None => a.port.checked_add(1).ok_or_else(|| anyhow::anyhow!("--port {} leaves no port above it for the stations: give --station-port", a.port))?,
    };
    anyhow::ensure!(station_port > 0 && station_port != a.port, "--station-port must be 1 to 65535 and not --port: stations have a listener of their own");
    for s in &a.stations {
        apdl_link::Unit::new(s)?;
    }
    let units: std::collections::HashSet<&String> = a.stations.iter().collect();
    anyhow::ensure!(units.len() == a.stations.len(), "a station is named twice in --station");
    if a.dir.exists() {
        let empty = std::fs::read_dir(&a.dir).with_context(|| format!("reading {}", a.dir.display()))?.next().is_none();
        anyhow::ensure!(empty, "{} is not empty: a site is written into a new folder (use `apdl site add-station` or `add-user` to change one)", a.dir.display());
    }
    std::fs::create_dir_all(a.dir.join("tls")).with_context(|| format!("creating {}", a.dir.display()))?;
    let dir = std::fs::canonicalize(&a.dir)?;
    let tls = dir.join("tls");
    pki::new_ca(&tls, dir.file_name().and_then(|n| n.to_str()).unwrap_or("apdl"))?;
    pki::new_leaf(&tls, "router", &a.router_hosts)?;
    write(
        &dir.join(".gitignore"),
        "# Private keys and passwords stay on the machines that use them; the router's\n# configuration (the access control) holds neither and may be reviewed in git.\n*.key\ncredentials.txt\n*.json5\n!router.json5\n",
        false,
    )?;
    write(&dir.join("credentials.txt"), "", true)?;
    let site = Site {
        router_hosts: a.router_hosts,
        port: a.port,
        station_port: Some(station_port),
        stations: a.stations,
        users: vec![User { name: "operator".into(), role: Role::Operator }, User { name: "observer".into(), role: Role::Observer }],
        ais: a.ais,
        revoked: Vec::new(),
    };
    if site.ais {
        add_user(&dir, &site, AIS_IDENTITY)?;
    }
    for unit in &site.stations {
        add_station(&dir, &site, unit)?;
    }
    for u in &site.users {
        add_user(&dir, &site, &u.name)?;
    }
    let mut made = vec![format!("router: {}", dir.join("router.json5").display())];
    made.extend(site.stations.iter().map(|u| format!("station `{u}`: {}", config_file(&dir, &station_identity(u)).display())));
    made.extend(site.users.iter().map(|u| format!("user `{}` ({}): {}", u.name, u.role.name(), config_file(&dir, &u.name).display())));
    if site.ais {
        made.push(format!("AIS node: {}", config_file(&dir, AIS_IDENTITY).display()));
    }
    finish(&dir, &site, &made.join("\n"))
}

fn known(site: &Site) -> Vec<String> {
    let ais = site.ais.then(|| AIS_IDENTITY.to_owned());
    site.users.iter().map(|u| u.name.clone()).chain(site.stations.iter().map(|s| station_identity(s))).chain(ais).collect()
}

fn check_user_name(name: &str, site: &Site) -> anyhow::Result<()> {
    let ok = !name.is_empty() && name.len() <= 64 && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    anyhow::ensure!(ok, "`{name}` is not a user name: use letters, digits, - and _ (at most 64)");
    // Certificates are tls/NAME.pem: the CA's and the router's names are taken.
    anyhow::ensure!(!name.starts_with("station-") && !["router", "ca", AIS_IDENTITY].contains(&name), "`{name}` is reserved for the site's own identities");
    anyhow::ensure!(!site.users.iter().any(|u| u.name == name), "the site already has a user `{name}`");
    Ok(())
}

/// Reads the site in `dir`, refusing a folder that is not one.
fn open(dir: &Path) -> anyhow::Result<(PathBuf, Site)> {
    let record = dir.join("site.toml");
    anyhow::ensure!(record.exists(), "{} is not a site (no site.toml): write one with `apdl site init {}`", dir.display(), dir.display());
    let dir = std::fs::canonicalize(dir)?;
    let site: Site = apdl_options::read_toml(&dir.join("site.toml"))?;
    // An edited record is held to the rules its commands keep: names become rules' keys.
    anyhow::ensure!(
        site.router_hosts.iter().any(|h| !h.trim().is_empty()) && site.router_hosts.iter().all(|h| !h.trim().is_empty()),
        "in {}: router_hosts must name the router's hosts (as `--router-host` did), and names none or an empty one",
        record.display()
    );
    anyhow::ensure!(site.port != 0, "in {}: port 0 is no port the router can listen on", record.display());
    anyhow::ensure!(
        site.station_port.is_none_or(|p| p != 0 && p != site.port),
        "in {}: station_port must be a port other than port (0 is none)",
        record.display()
    );
    for unit in &site.stations {
        apdl_link::Unit::new(unit).with_context(|| format!("in {}", record.display()))?;
    }
    for (i, u) in site.users.iter().enumerate() {
        let others = Site { users: site.users[..i].to_vec(), ..site.clone() };
        check_user_name(&u.name, &others).with_context(|| format!("in {}", record.display()))?;
    }
    Ok((dir, site))
}

/// Writes the record and the router's configuration, and says what was made.
fn finish(dir: &Path, site: &Site, made: &str) -> anyhow::Result<()> {
    let new = !dir.join("router.json5").exists();
    if !dir.join(SELF_CHECK_FILE).exists() {
        let password = set_password(dir, SELF_CHECK_IDENTITY)?;
        write_json(&dir.join(SELF_CHECK_FILE), &self_check_config(dir, site, &password), true)?;
    }
    write(&dir.join("site.toml"), &toml::to_string(site)?, false)?;
    write_json(&dir.join("router.json5"), &router_config(dir, site), false)?;
    println!("{made}");
    let how = format!("apdl router --zenoh-config {}", dir.join("router.json5").display());
    if new {
        println!("start the router with: {how}");
    } else {
        println!("restart the router to apply it (`systemctl restart apdl-router`, or stop and start `{how}`)");
    }
    Ok(())
}

fn add_station(dir: &Path, site: &Site, unit: &str) -> anyhow::Result<()> {
    let id = station_identity(unit);
    pki::new_leaf(&dir.join("tls"), &id, &[])?;
    let password = set_password(dir, &id)?;
    write_json(&config_file(dir, &station_identity(unit)), &station_config(dir, site, unit, &password), true)?;
    Ok(())
}

fn add_user(dir: &Path, site: &Site, name: &str) -> anyhow::Result<()> {
    pki::new_leaf(&dir.join("tls"), name, &[])?;
    let password = set_password(dir, name)?;
    write_json(&config_file(dir, name), &client_config(dir, site, name, &password), true)?;
    Ok(())
}

/// A new random password for `name` in the router's dictionary (`user:password` lines).
fn set_password(dir: &Path, name: &str) -> anyhow::Result<String> {
    use rand::distr::{Alphanumeric, SampleString};
    use rand::rngs::OsRng;
    use rand::TryRngCore;
    let password = Alphanumeric.sample_string(&mut OsRng.unwrap_err(), 24);
    let mut lines = credentials_without(dir, name)?;
    lines.push(format!("{name}:{password}"));
    write(&dir.join("credentials.txt"), &(lines.join("\n") + "\n"), true)?;
    Ok(password)
}

fn path_of(p: PathBuf) -> String {
    p.display().to_string()
}

fn connect_endpoints(site: &Site) -> Vec<String> {
    vec![format!("tls/{}:{}", site.router_hosts[0], site.port)]
}

fn station_endpoints(site: &Site) -> Vec<String> {
    vec![format!("tls/{}:{}", site.router_hosts[0], site.station_port.unwrap_or(site.port))]
}

/// The router's ports: clients', then stations' where it has its own.
fn ports(site: &Site) -> Vec<u16> {
    std::iter::once(site.port).chain(site.station_port).collect()
}

/// A TLS handshake not done within this is dropped (Zenoh's default is 10 s): a connection
/// that never speaks holds a descriptor for no longer.
const TLS_HANDSHAKE_TIMEOUT_MS: u64 = 3000;

/// The identity the router opens its own sessions with, to check that it still admits
/// (`apdl router`): its own certificate, a password, and no rule in the access control.
pub const SELF_CHECK_IDENTITY: &str = "router";
/// Beside `router.json5`: the self-check's session, one per listener.
pub const SELF_CHECK_FILE: &str = "router-check.json5";

/// The router's session to itself: a client of each of its listeners on loopback, with
/// its own certificate (its name is not checked: loopback is not a name it carries).
fn self_check_config(dir: &Path, site: &Site, password: &str) -> Value {
    let tls = dir.join("tls");
    let endpoints: Vec<String> = ports(site).iter().map(|p| format!("tls/127.0.0.1:{p}")).collect();
    json!({
        "mode": "client",
        "connect": { "endpoints": endpoints, "timeout_ms": 3000, "exit_on_failure": true },
        "scouting": { "multicast": { "enabled": false } },
        "transport": {
            "link": { "protocols": ["tls"], "tls": {
                "root_ca_certificate": path_of(tls.join("ca.pem")),
                "connect_certificate": path_of(tls.join("router.pem")),
                "connect_private_key": path_of(tls.join("router.key")),
                "enable_mtls": true,
                "verify_name_on_connect": false,
            } },
            "auth": { "usrpwd": { "user": SELF_CHECK_IDENTITY, "password": password } },
        },
    })
}

/// TLS for a session that connects (a station or a client): it verifies the router by
/// the site's CA and shows its own certificate.
fn connecting_tls(dir: &Path, name: &str) -> Value {
    let tls = dir.join("tls");
    json!({
        "root_ca_certificate": path_of(tls.join("ca.pem")),
        "connect_certificate": path_of(tls.join(format!("{name}.pem"))),
        "connect_private_key": path_of(tls.join(format!("{name}.key"))),
        "enable_mtls": true,
        "verify_name_on_connect": true,
    })
}

/// A listener of the router: its port, the handshake's timeout, and the site's revoked
/// certificates if it has any (a key of apdl's patch of Zenoh's TLS link, vendor/; the
/// site's folder has no `;`, `=` or `#`, which `revoke` checks).
fn listen_endpoint(dir: &Path, site: &Site, port: u16) -> String {
    let mut e = format!("tls/0.0.0.0:{port}#tls_handshake_timeout_ms={TLS_HANDSHAKE_TIMEOUT_MS}");
    if !site.revoked.is_empty() {
        e += &format!(";revoked_certificates_file={}", dir.join("tls").join(pki::REVOKED_FILE).display());
    }
    e
}

fn router_config(dir: &Path, site: &Site) -> Value {
    let tls = dir.join("tls");
    let users: Vec<(String, Role)> = site.users.iter().map(|u| (u.name.clone(), u.role)).collect();
    json!({
        "mode": "router",
        "listen": { "endpoints": ports(site).iter().map(|p| listen_endpoint(dir, site, *p)).collect::<Vec<_>>() },
        // Nobody learns another session's address from the router: everyone meets only here.
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": path_of(tls.join("ca.pem")),
                    "listen_certificate": path_of(tls.join("router.pem")),
                    "listen_private_key": path_of(tls.join("router.key")),
                    "enable_mtls": true,
                    "close_link_on_expiration": true,
                },
                "rx": { "max_message_size": apdl_bridge::config::MAX_MESSAGE_BYTES },
            },
            "auth": { "usrpwd": { "dictionary_file": path_of(dir.join("credentials.txt")) } },
        },
        "access_control": access::access_control(&site.stations, &users, site.ais),
    })
}

/// How a station or client that lost the router tries again: from a quarter of a second,
/// at most each second (Zenoh's default backs off to 4 s), so it rejoins a restarted
/// router within about a second.
fn rejoin() -> Value {
    json!({ "period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2 })
}

/// A station's bridge: a peer that listens nowhere and reaches the site only through the router.
fn station_config(dir: &Path, site: &Site, unit: &str, password: &str) -> Value {
    let id = station_identity(unit);
    json!({
        "mode": "peer",
        "connect": { "endpoints": station_endpoints(site), "retry": rejoin() },
        "listen": { "endpoints": [] },
        // No gossip and TLS only: the station never dials a session around the router.
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "link": { "protocols": ["tls"], "tls": connecting_tls(dir, &id) },
            "auth": { "usrpwd": { "user": id, "password": password } },
        },
    })
}

fn client_config(dir: &Path, site: &Site, name: &str, password: &str) -> Value {
    json!({
        "mode": "client",
        "connect": { "endpoints": connect_endpoints(site), "retry": rejoin() },
        "scouting": { "multicast": { "enabled": false } },
        "transport": {
            "link": { "protocols": ["tls"], "tls": connecting_tls(dir, name) },
            "auth": { "usrpwd": { "user": name, "password": password } },
        },
    })
}

fn write_json(path: &Path, v: &Value, private: bool) -> anyhow::Result<PathBuf> {
    write(path, &(serde_json::to_string_pretty(v)? + "\n"), private)?;
    Ok(path.to_owned())
}

/// Writes a file whole or not at all (a new file, then renamed over the old); a private
/// one (a key, a password) is readable by its owner only from the start.
fn write(path: &Path, text: &str, private: bool) -> anyhow::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    let mode = if private { 0o600 } else { 0o644 };
    let fresh = path.with_extension("new");
    let _ = std::fs::remove_file(&fresh);
    let context = || format!("writing {}", path.display());
    let mut f = std::fs::OpenOptions::new().write(true).create_new(true).mode(mode).open(&fresh).with_context(context)?;
    f.write_all(text.as_bytes()).and_then(|()| f.sync_all()).with_context(context)?;
    std::fs::rename(&fresh, path).with_context(context)
}

/// The router's password list without `name`'s line.
fn credentials_without(dir: &Path, name: &str) -> anyhow::Result<Vec<String>> {
    let path = dir.join("credentials.txt");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    Ok(text.lines().filter(|l| l.split_once(':').is_none_or(|(u, _)| u != name)).map(str::to_owned).collect())
}

/// The file a user or station connects with.
fn config_file(dir: &Path, identity: &str) -> PathBuf {
    // A station's identity is `station-UNIT`, its file `station-UNIT.json5`: one rule for both.
    dir.join(format!("{identity}.json5"))
}
