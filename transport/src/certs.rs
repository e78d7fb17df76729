//! The fleet's X.509 material for Zenoh mutual TLS: one fleet CA, one certificate per member.
//!
//! A member's identity is its certificate's common name, `<role>` as [`Member::common_name`]
//! spells it (`mav1`, `gcs`, `hil`, `router`); the ACL ([`crate::acl`]) binds permissions to
//! it. Only certificates signed by the fleet CA can join, so another fleet's certificate
//! (another CA) fails the TLS handshake.
//!
//! Layout of a fleet directory (what `aircap-gcs certs` writes; docs/security.md):
//! `ca.pem` (public, 0644), `ca.key` (the CA's private key: 0600, keep it off the field
//! machines), and per member `<role>.pem` (0644) + `<role>.key` (0600).
//!
//! Revocation by generation: Zenoh's TLS has no certificate revocation list, but the ACL
//! admits a certificate only by its exact common name. A member's first certificate is
//! named `<role>`; re-issuing it (a lost or stolen MAV, a leaked key) names the new one
//! `<role>.g<N>` and records N in `generations.json`; the ACL of every member then names
//! only generation N, so the old certificate still completes a TLS handshake (same CA) but
//! may neither publish nor subscribe nor receive anything. The old files are moved to
//! `revoked/`.

use std::collections::BTreeMap;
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

    /// The common name of this member's certificate of `generation` (1: the role name).
    pub fn certificate_name(self, generation: u32) -> String {
        match generation {
            0 | 1 => self.common_name(),
            g => format!("{}.g{g}", self.common_name()),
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

/// The current certificate generation per member role name (`mav2` → 2); absent: 1.
pub type Generations = BTreeMap<String, u32>;

/// The generation of `member` in `generations` (1 when absent).
pub fn generation_of(generations: &Generations, member: Member) -> u32 {
    generations.get(&member.common_name()).copied().unwrap_or(1).max(1)
}

const GENERATIONS_FILE: &str = "generations.json";

/// The fleet directory's `generations.json` (empty when there is none yet).
pub fn read_generations(dir: &Path) -> Result<Generations, CertError> {
    let path = dir.join(GENERATIONS_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let g: Generations = serde_json::from_str(&text).map_err(|e| file_err(&path, e))?;
            if let Some(bad) = g.keys().find(|k| Member::parse(k).is_none()) {
                return Err(file_err(
                    &path,
                    format!("{bad:?} is not a member (mav<N>, gcs, hil, router)"),
                ));
            }
            Ok(g)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Generations::new()),
        Err(e) => Err(file_err(&path, e)),
    }
}

fn write_generations(dir: &Path, g: &Generations) -> Result<(), CertError> {
    let path = dir.join(GENERATIONS_FILE);
    let tmp = dir.join(format!("{GENERATIONS_FILE}.tmp"));
    let text = serde_json::to_string_pretty(g).map_err(|e| file_err(&path, e))?;
    std::fs::write(&tmp, text + "\n").map_err(|e| file_err(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| file_err(&path, e))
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

/// Revoke `member`'s current certificate and issue the next generation: the old files go to
/// `dir/revoked/<cn>.{pem,key}`, `generations.json` records the new generation, and the new
/// certificate is written where the old one was. Returns the files and the new generation
/// (every member's `access_control.generations` must name it).
pub fn reissue_member_certificate(
    dir: &Path,
    member: Member,
    hosts: &[String],
) -> Result<(MemberFiles, u32), CertError> {
    let mut generations = read_generations(dir)?;
    let old = generation_of(&generations, member);
    let files = member_files(dir, member);
    let revoked = dir.join("revoked");
    std::fs::create_dir_all(&revoked).map_err(|e| file_err(&revoked, e))?;
    let old_cn = member.certificate_name(old);
    for (from, ext) in [(&files.certificate, "pem"), (&files.private_key, "key")] {
        if from.exists() {
            let to = revoked.join(format!("{old_cn}.{ext}"));
            std::fs::rename(from, &to).map_err(|e| file_err(&to, e))?;
        }
    }
    generations.insert(member.common_name(), old + 1);
    write_generations(dir, &generations)?;
    Ok((create_member_certificate(dir, member, hosts)?, old + 1))
}

/// Create a member's certificate, signed by the fleet CA in `dir`, of the generation that
/// `dir/generations.json` records (1 when none). `hosts` become subject alternative names
/// (IP addresses or DNS names the member listens on), besides its CN.
pub fn create_member_certificate(dir: &Path, member: Member, hosts: &[String]) -> Result<MemberFiles, CertError> {
    let files = member_files(dir, member);
    let generation = generation_of(&read_generations(dir)?, member);
    let ca_key_path = dir.join("ca.key");
    let ca_key_pem = std::fs::read_to_string(&ca_key_path).map_err(|e| file_err(&ca_key_path, e))?;
    let ca_key = rcgen::KeyPair::from_pem(&ca_key_pem).map_err(|e| file_err(&ca_key_path, e))?;
    let ca_pem = std::fs::read_to_string(&files.ca_certificate).map_err(|e| file_err(&files.ca_certificate, e))?;
    let issuer = rcgen::Issuer::from_ca_cert_pem(&ca_pem, ca_key).map_err(|e| file_err(&files.ca_certificate, e))?;
    let cn = member.certificate_name(generation);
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
        assert_eq!(Member::Mav(MavId(2)).certificate_name(1), "mav2");
        assert_eq!(Member::Mav(MavId(2)).certificate_name(3), "mav2.g3");
    }

    #[test]
    fn reissuing_moves_the_old_pair_aside_and_records_the_generation() {
        let dir = std::env::temp_dir().join(format!("aircap-certs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        create_fleet_ca(&dir, "f").unwrap();
        let m2 = Member::Mav(MavId(2));
        let first = create_member_certificate(&dir, m2, &[]).unwrap();
        let old_pem = std::fs::read_to_string(&first.certificate).unwrap();
        assert!(create_member_certificate(&dir, m2, &[]).is_err(), "never overwrites");
        let (files, g) = reissue_member_certificate(&dir, m2, &[]).unwrap();
        assert_eq!(g, 2);
        assert_eq!(generation_of(&read_generations(&dir).unwrap(), m2), 2);
        assert_ne!(std::fs::read_to_string(&files.certificate).unwrap(), old_pem);
        assert_eq!(std::fs::read_to_string(dir.join("revoked/mav2.pem")).unwrap(), old_pem);
        assert!(dir.join("revoked/mav2.key").exists());
        let (_, g) = reissue_member_certificate(&dir, m2, &[]).unwrap();
        assert_eq!(g, 3);
        assert!(dir.join("revoked/mav2.g2.pem").exists());
        std::fs::write(dir.join("generations.json"), "{\"mavx\": 2}").unwrap();
        let e = read_generations(&dir).unwrap_err().to_string();
        assert!(e.contains("generations.json") && e.contains("mavx"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
