//! The fleet's X.509 material for Zenoh mutual TLS: one fleet CA, one certificate per member.
//!
//! A member's identity is its certificate's common name, `<role>` as [`Member::common_name`]
//! spells it (`mav1`, `gcs`, `hil`, `router`); the ACL ([`crate::acl`]) binds permissions to
//! it. Only certificates signed by the fleet CA can join, so another fleet's certificate
//! (another CA) fails the TLS handshake.
//!
//! Layout of a fleet directory (what `aircap-gcs certs` writes; docs/security.md):
//! `ca.pem` (public, 0644), `ca.key` (the CA's private key: 0600, keep it off the field
//! machines), and per member `<cn>.pem` (0644) + `<cn>.key` (0600).

use std::path::{Path, PathBuf};

use aircap_protocol::MavId;

/// A fleet member, as far as transport security is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Member {
    Mav(MavId),
    /// The operator's ground station (the only one allowed to command).
    GroundStation,
    /// The simulator (hil): publishes truth and camera topics, relays as the hub.
    Simulator,
    /// A relay-only router (e.g. the field base station's hub): forwards everything.
    Router,
}

impl Member {
    pub fn common_name(self) -> String {
        match self {
            Member::Mav(m) => format!("mav{}", m.0),
            Member::GroundStation => "gcs".into(),
            Member::Simulator => "hil".into(),
            Member::Router => "router".into(),
        }
    }

    pub fn parse(s: &str) -> Option<Member> {
        match s {
            "gcs" => Some(Member::GroundStation),
            "hil" => Some(Member::Simulator),
            "router" => Some(Member::Router),
            _ => s
                .strip_prefix("mav")
                .filter(|n| !n.is_empty() && !n.starts_with('0') || *n == "0")
                .and_then(|n| n.parse().ok())
                .map(|n| Member::Mav(MavId(n))),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CertError {
    #[error("{path}: {reason}")]
    File { path: PathBuf, reason: String },
    #[error("generating {what}: {reason}")]
    Generate { what: String, reason: String },
}

fn file_err(path: &Path, e: impl std::fmt::Display) -> CertError {
    CertError::File {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

fn gen_err(what: &str, e: impl std::fmt::Display) -> CertError {
    CertError::Generate {
        what: what.into(),
        reason: e.to_string(),
    }
}

/// Paths of a member's files in a fleet directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MemberFiles {
    pub ca_certificate: PathBuf,
    pub certificate: PathBuf,
    pub private_key: PathBuf,
}

pub fn member_files(dir: &Path, member: Member) -> MemberFiles {
    let cn = member.common_name();
    MemberFiles {
        ca_certificate: dir.join("ca.pem"),
        certificate: dir.join(format!("{cn}.pem")),
        private_key: dir.join(format!("{cn}.key")),
    }
}

fn write_new(path: &Path, text: &str, mode: u32) -> Result<(), CertError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .map_err(|e| file_err(path, format!("{e} (remove it first to rotate)")))?;
    f.write_all(text.as_bytes())
        .and_then(|_| f.sync_all())
        .map_err(|e| file_err(path, e))
}

fn validity(params: &mut rcgen::CertificateParams, years: i32) {
    // Whole years from the start of last year: tolerant of a field laptop's clock being a
    // little behind, and no date crate needed.
    let now_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let year = 1970 + (now_s / 31_556_952) as i32;
    params.not_before = rcgen::date_time_ymd(year - 1, 1, 1);
    params.not_after = rcgen::date_time_ymd(year + years, 1, 1);
}

/// Create `ca.pem` + `ca.key` for a fleet in `dir` (refuses to overwrite).
pub fn create_fleet_ca(dir: &Path, fleet: &str) -> Result<(), CertError> {
    std::fs::create_dir_all(dir).map_err(|e| file_err(dir, e))?;
    let key = rcgen::KeyPair::generate().map_err(|e| gen_err("the CA key", e))?;
    let mut params = rcgen::CertificateParams::new(Vec::<String>::new()).map_err(|e| gen_err("the CA", e))?;
    params
        .distinguished_name
        .push(rcgen::DnType::CommonName, format!("aircap fleet {fleet} CA"));
    params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Constrained(0));
    params.key_usages = vec![rcgen::KeyUsagePurpose::KeyCertSign, rcgen::KeyUsagePurpose::CrlSign];
    validity(&mut params, 10);
    let cert = params.self_signed(&key).map_err(|e| gen_err("the CA", e))?;
    write_new(&dir.join("ca.key"), &key.serialize_pem(), 0o600)?;
    write_new(&dir.join("ca.pem"), &cert.pem(), 0o644)
}

/// Create a member's certificate, signed by the fleet CA in `dir`. `hosts` become subject
/// alternative names (IP addresses or DNS names the member listens on), besides its CN.
pub fn create_member_certificate(dir: &Path, member: Member, hosts: &[String]) -> Result<MemberFiles, CertError> {
    let files = member_files(dir, member);
    let ca_key_path = dir.join("ca.key");
    let ca_key_pem = std::fs::read_to_string(&ca_key_path).map_err(|e| file_err(&ca_key_path, e))?;
    let ca_key = rcgen::KeyPair::from_pem(&ca_key_pem).map_err(|e| file_err(&ca_key_path, e))?;
    let ca_pem = std::fs::read_to_string(&files.ca_certificate).map_err(|e| file_err(&files.ca_certificate, e))?;
    let issuer = rcgen::Issuer::from_ca_cert_pem(&ca_pem, ca_key).map_err(|e| file_err(&files.ca_certificate, e))?;
    let cn = member.common_name();
    let mut sans = vec![cn.clone()];
    sans.extend(hosts.iter().cloned());
    let mut params = rcgen::CertificateParams::new(sans).map_err(|e| gen_err(&cn, e))?;
    params.distinguished_name.push(rcgen::DnType::CommonName, cn.clone());
    params.is_ca = rcgen::IsCa::ExplicitNoCa;
    params.key_usages = vec![rcgen::KeyUsagePurpose::DigitalSignature];
    params.extended_key_usages = vec![
        rcgen::ExtendedKeyUsagePurpose::ServerAuth,
        rcgen::ExtendedKeyUsagePurpose::ClientAuth,
    ];
    params.use_authority_key_identifier_extension = true;
    validity(&mut params, 2);
    let key = rcgen::KeyPair::generate().map_err(|e| gen_err(&cn, e))?;
    let cert = params.signed_by(&key, &issuer).map_err(|e| gen_err(&cn, e))?;
    write_new(&files.private_key, &key.serialize_pem(), 0o600)?;
    write_new(&files.certificate, &cert.pem(), 0o644)?;
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn member_names_round_trip() {
        for m in [
            Member::Mav(MavId(0)),
            Member::Mav(MavId(12)),
            Member::GroundStation,
            Member::Simulator,
            Member::Router,
        ] {
            assert_eq!(Member::parse(&m.common_name()), Some(m));
        }
        for bad in ["mav", "mav01", "mavx", "GCS", ""] {
            assert_eq!(Member::parse(bad), None, "{bad}");
        }
    }
}
