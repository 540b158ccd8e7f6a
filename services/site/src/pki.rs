//! The site's certificates (rcgen): a CA of its own, and for the router, each station
//! and each user a key and a certificate the CA signs. Everyone verifies everyone
//! (mutual TLS), so a certificate from another CA cannot connect.

use std::path::Path;

use anyhow::Context;
use rcgen::{
    BasicConstraints, CertificateParams, CertificateRevocationListParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyIdMethod, KeyPair, KeyUsagePurpose, RevocationReason,
    RevokedCertParams, SerialNumber,
};

/// How long certificates are valid, days.
const CA_DAYS: i64 = 10 * 365;
const LEAF_DAYS: i64 = 5 * 365;

fn validity(p: &mut CertificateParams, days: i64) {
    let now = time::OffsetDateTime::now_utc();
    // From a day before, so a clock a little behind still accepts a fresh certificate.
    p.not_before = now - time::Duration::days(1);
    p.not_after = now + time::Duration::days(days);
}

/// Writes `tls/ca.pem` and `tls/ca.key` (the key readable by the owner only).
pub fn new_ca(tls: &Path, site_name: &str) -> anyhow::Result<()> {
    let key = KeyPair::generate()?;
    let mut p = CertificateParams::default();
    p.distinguished_name.push(DnType::CommonName, format!("{site_name} site CA"));
    p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    validity(&mut p, CA_DAYS);
    let cert = p.self_signed(&key)?;
    super::write(&tls.join("ca.pem"), &cert.pem(), false)?;
    super::write(&tls.join("ca.key"), &key.serialize_pem(), true)
}

fn site_ca(tls: &Path) -> anyhow::Result<Issuer<'static, KeyPair>> {
    let ca_key = std::fs::read_to_string(tls.join("ca.key")).with_context(|| format!("reading the site's CA key in {}", tls.display()))?;
    let ca_cert = std::fs::read_to_string(tls.join("ca.pem")).with_context(|| format!("reading the site's CA in {}", tls.display()))?;
    Ok(Issuer::from_ca_cert_pem(&ca_cert, KeyPair::from_pem(&ca_key)?)?)
}

/// The serial number of the certificate in `pem`, in hexadecimal.
pub fn serial_of(pem: &Path) -> anyhow::Result<String> {
    let text = std::fs::read(pem).with_context(|| format!("reading {}", pem.display()))?;
    let (_, pem_block) = x509_parser::pem::parse_x509_pem(&text).map_err(|e| anyhow::anyhow!("{} is no certificate: {e}", pem.display()))?;
    let cert = pem_block.parse_x509().map_err(|e| anyhow::anyhow!("{} is no certificate: {e}", pem.display()))?;
    Ok(cert.raw_serial().iter().map(|b| format!("{b:02x}")).collect())
}

/// Writes `tls/revoked.pem`: the CA's list of the certificates it revoked (a CRL), which
/// the router's listeners refuse (`number` counts the lists the site has issued).
pub fn write_revocations(tls: &Path, revoked: &[(String, std::time::SystemTime)], number: u64) -> anyhow::Result<()> {
    let issuer = site_ca(tls)?;
    let now = time::OffsetDateTime::now_utc();
    let revoked_certs = revoked
        .iter()
        .map(|(hex, at)| {
            let bytes = (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(hex.get(i..i + 2).unwrap_or("x"), 16)).collect::<Result<Vec<u8>, _>>()?;
            let revocation_time = time::OffsetDateTime::from(*at);
            Ok(RevokedCertParams { serial_number: SerialNumber::from_slice(&bytes), revocation_time, reason_code: Some(RevocationReason::KeyCompromise), invalidity_date: None })
        })
        .collect::<anyhow::Result<Vec<_>>>()
        .context("a revoked serial number in site.toml is not hexadecimal")?;
    let crl = CertificateRevocationListParams {
        this_update: now - time::Duration::days(1),
        next_update: now + time::Duration::days(CA_DAYS),
        crl_number: SerialNumber::from(number),
        issuing_distribution_point: None,
        revoked_certs,
        key_identifier_method: KeyIdMethod::Sha256,
    }
    .signed_by(&issuer)?;
    super::write(&tls.join(REVOKED_FILE), &crl.pem()?, false)
}

/// In `tls/`: the certificates the site revoked.
pub const REVOKED_FILE: &str = "revoked.pem";

/// Writes `tls/<name>.pem` and `tls/<name>.key`, signed by the site's CA. `hosts` are the
/// names a server is reached by (its certificate must carry them); a client has none.
pub fn new_leaf(tls: &Path, name: &str, hosts: &[String]) -> anyhow::Result<()> {
    let issuer = site_ca(tls)?;
    let mut p = CertificateParams::new(hosts.to_vec()).with_context(|| format!("`{}` is not a host name or address", hosts.join(", ")))?;
    p.distinguished_name.push(DnType::CommonName, name);
    p.use_authority_key_identifier_extension = true;
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    p.extended_key_usages =
        if hosts.is_empty() { vec![ExtendedKeyUsagePurpose::ClientAuth] } else { vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth] };
    validity(&mut p, LEAF_DAYS);
    let key = KeyPair::generate()?;
    let cert = p.signed_by(&key, &issuer)?;
    super::write(&tls.join(format!("{name}.pem")), &cert.pem(), false)?;
    super::write(&tls.join(format!("{name}.key")), &key.serialize_pem(), true)
}
