//! Ed25519 key files for signed operator commands and acks.
//!
//! A key pair `NAME` is two files: `NAME.key` (the 32-byte seed, hex, mode 0600: refused when
//! group or others may read it, as ssh does) and `NAME.pub` (the public key, hex, 0644).
//! Locations are documented in docs/security.md (`/etc/aircap/keys/` on field machines).

use std::path::{Path, PathBuf};

use aircap_protocol::auth::{PUBLIC_KEY_LEN, PublicKey, SEED_LEN, SigningKey};

#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    #[error("key file {path}: {reason}")]
    Bad { path: PathBuf, reason: String },
    #[error("key file {path} is readable by group or others (mode {mode:o}); chmod 600 it")]
    TooOpen { path: PathBuf, mode: u32 },
    #[error("key file {path} exists; refusing to overwrite it (remove it first to rotate)")]
    Exists { path: PathBuf },
}

fn bad(path: &Path, reason: impl Into<String>) -> KeyFileError {
    KeyFileError::Bad {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn hex_decode(path: &Path, s: &str, want: usize) -> Result<Vec<u8>, KeyFileError> {
    let s = s.trim();
    if s.len() != 2 * want || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad(
            path,
            format!("expected {} hex digits, found {:?}…", 2 * want, s.get(..8).unwrap_or(s)),
        ));
    }
    (0..want)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).map_err(|e| bad(path, e.to_string())))
        .collect()
}

fn hex_encode(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// `dir/NAME.key` and `dir/NAME.pub`.
pub fn key_paths(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    (dir.join(format!("{name}.key")), dir.join(format!("{name}.pub")))
}

/// Load a signing key, refusing a file others may read.
pub fn load_signing_key(path: &Path) -> Result<SigningKey, KeyFileError> {
    let seed = load_secret_32(path)?;
    SigningKey::from_seed(&seed).map_err(|e| bad(path, e.to_string()))
}

/// Load a 32-byte secret (64 hex digits), refusing a file others may read (Ed25519 seeds,
/// the MAVLink signing key).
pub fn load_secret_32(path: &Path) -> Result<[u8; 32], KeyFileError> {
    use std::os::unix::fs::PermissionsExt;
    let meta = std::fs::metadata(path).map_err(|e| bad(path, e.to_string()))?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(KeyFileError::TooOpen {
            path: path.to_path_buf(),
            mode,
        });
    }
    let text = std::fs::read_to_string(path).map_err(|e| bad(path, e.to_string()))?;
    let seed = hex_decode(path, &text, SEED_LEN)?;
    let mut out = [0u8; 32];
    out.copy_from_slice(&seed);
    Ok(out)
}

pub fn load_public_key(path: &Path) -> Result<PublicKey, KeyFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| bad(path, e.to_string()))?;
    let b = hex_decode(path, &text, PUBLIC_KEY_LEN)?;
    PublicKey::from_bytes(&b).map_err(|e| bad(path, e.to_string()))
}

fn write_new(p: &Path, text: String, mode: u32) -> Result<(), KeyFileError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(p)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => KeyFileError::Exists { path: p.to_path_buf() },
            _ => bad(p, e.to_string()),
        })?;
    f.write_all(text.as_bytes())
        .and_then(|_| f.sync_all())
        .map_err(|e| bad(p, e.to_string()))
}

fn random_32(path: &Path) -> Result<[u8; 32], KeyFileError> {
    use ring::rand::SecureRandom;
    let mut out = [0u8; 32];
    ring::rand::SystemRandom::new()
        .fill(&mut out)
        .map_err(|_| bad(path, "the OS random source failed"))?;
    Ok(out)
}

/// Create a fresh 32-byte secret file (64 hex digits, 0600; the MAVLink signing key) from the
/// OS random source; never overwrites. [`load_secret_32`] reads it back.
pub fn generate_secret_32(path: &Path) -> Result<(), KeyFileError> {
    if path.exists() {
        return Err(KeyFileError::Exists {
            path: path.to_path_buf(),
        });
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| bad(dir, e.to_string()))?;
    }
    let mut secret = random_32(path)?;
    let r = write_new(path, format!("{}\n", hex_encode(&secret)), 0o600);
    secret.fill(0);
    r
}

/// Create a fresh key pair `dir/NAME.{key,pub}` from the OS random source; never overwrites.
pub fn generate_key_pair(dir: &Path, name: &str) -> Result<PublicKey, KeyFileError> {
    let (key_path, pub_path) = key_paths(dir, name);
    for p in [&key_path, &pub_path] {
        if p.exists() {
            return Err(KeyFileError::Exists { path: p.clone() });
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| bad(dir, e.to_string()))?;
    let mut seed: [u8; SEED_LEN] = random_32(&key_path)?;
    let key = SigningKey::from_seed(&seed).map_err(|e| bad(&key_path, e.to_string()))?;
    write_new(&key_path, format!("{}\n", hex_encode(&seed)), 0o600)?;
    seed.fill(0);
    let public = key.public_key();
    write_new(&pub_path, format!("{}\n", hex_encode(public.as_bytes())), 0o644)?;
    Ok(public)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn a_generated_mavlink_key_loads_and_is_never_overwritten() {
        let dir = std::env::temp_dir().join(format!("aircap-secret-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let p = dir.join("mavlink-mav1.key");
        generate_secret_32(&p).unwrap();
        assert_eq!(std::fs::metadata(&p).unwrap().permissions().mode() & 0o777, 0o600);
        let a = load_secret_32(&p).unwrap();
        assert_ne!(a, [0u8; 32]);
        assert!(matches!(generate_secret_32(&p), Err(KeyFileError::Exists { .. })));
        assert_eq!(load_secret_32(&p).unwrap(), a, "unchanged");
        let q = dir.join("mavlink-mav2.key");
        generate_secret_32(&q).unwrap();
        assert_ne!(load_secret_32(&q).unwrap(), a, "fresh randomness per key");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn generated_pairs_load_and_match_and_open_files_are_refused() {
        let dir = std::env::temp_dir().join(format!("aircap-keyfile-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let public = generate_key_pair(&dir, "gcs").unwrap();
        let (k, p) = key_paths(&dir, "gcs");
        assert_eq!(std::fs::metadata(&k).unwrap().permissions().mode() & 0o777, 0o600);
        assert_eq!(load_signing_key(&k).unwrap().public_key(), public);
        assert_eq!(load_public_key(&p).unwrap(), public);
        assert!(matches!(
            generate_key_pair(&dir, "gcs"),
            Err(KeyFileError::Exists { .. })
        ));
        std::fs::set_permissions(&k, std::fs::Permissions::from_mode(0o644)).unwrap();
        assert!(matches!(
            load_signing_key(&k),
            Err(KeyFileError::TooOpen { mode: 0o644, .. })
        ));
        std::fs::write(&p, "abcd\n").unwrap();
        let e = load_public_key(&p).unwrap_err().to_string();
        assert!(e.contains("gcs.pub") && e.contains("hex digits"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
