//! The site's certificates (rcgen): a CA of its own, and for the router, each station
//! and each user a key and a certificate the CA signs. Everyone verifies everyone
//! (mutual TLS), so a certificate from another CA cannot connect.

use std::path::Path;

use anyhow::Context;
use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose};

/// How long certificates are valid, years.
const CA_YEARS: i32 = 10;
const LEAF_YEARS: i32 = 5;

fn today() -> (i32, u8, u8) {
    let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    let n = |r: std::ops::Range<usize>| now[r].parse::<i32>().expect("an RFC 3339 date");
    (n(0..4), n(5..7) as u8, n(8..10) as u8)
}

fn validity(p: &mut CertificateParams, years: i32) {
    let (y, m, d) = today();
    // From a day before, so a clock a little behind still accepts a fresh certificate.
    p.not_before = rcgen::date_time_ymd(y, m, d) - std::time::Duration::from_secs(86_400);
    p.not_after = rcgen::date_time_ymd(y + years, m, d.min(28));
}

/// Writes `tls/ca.pem` and `tls/ca.key` (the key readable by the owner only).
pub fn new_ca(tls: &Path, site_name: &str) -> anyhow::Result<()> {
    let key = KeyPair::generate()?;
    let mut p = CertificateParams::default();
    p.distinguished_name.push(DnType::CommonName, format!("{site_name} site CA"));
    p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    validity(&mut p, CA_YEARS);
    let cert = p.self_signed(&key)?;
    super::write(&tls.join("ca.pem"), &cert.pem(), false)?;
    super::write(&tls.join("ca.key"), &key.serialize_pem(), true)
}

/// Writes `tls/<name>.pem` and `tls/<name>.key`, signed by the site's CA. `hosts` are the
/// names a server is reached by (its certificate must carry them); a client has none.
pub fn new_leaf(tls: &Path, name: &str, hosts: &[String]) -> anyhow::Result<()> {
    let ca_key = std::fs::read_to_string(tls.join("ca.key")).with_context(|| format!("reading the site's CA key in {}", tls.display()))?;
    let ca_cert = std::fs::read_to_string(tls.join("ca.pem")).with_context(|| format!("reading the site's CA in {}", tls.display()))?;
    let issuer = Issuer::from_ca_cert_pem(&ca_cert, KeyPair::from_pem(&ca_key)?)?;
    let mut p = CertificateParams::new(hosts.to_vec()).with_context(|| format!("`{}` is not a host name or address", hosts.join(", ")))?;
    p.distinguished_name.push(DnType::CommonName, name);
    p.use_authority_key_identifier_extension = true;
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    p.extended_key_usages =
        if hosts.is_empty() { vec![ExtendedKeyUsagePurpose::ClientAuth] } else { vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth] };
    validity(&mut p, LEAF_YEARS);
    let key = KeyPair::generate()?;
    let cert = p.signed_by(&key, &issuer)?;
    super::write(&tls.join(format!("{name}.pem")), &cert.pem(), false)?;
    super::write(&tls.join(format!("{name}.key")), &key.serialize_pem(), true)
}
