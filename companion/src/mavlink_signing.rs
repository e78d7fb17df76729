//! MAVLink 2 message signing on the companion↔autopilot link (`[autopilot.signing]`).
//!
//! The 32-byte shared secret lives in a key file (64 hex digits, mode 0600; refused when group
//! or others may read it). The `mavlink` crate signs every outbound frame and, with
//! `require_signed`, drops inbound frames that are unsigned or wrongly signed. Timestamps:
//! MAVLink's are 10 µs ticks since 2015-01-01 and must only increase per stream; the crate
//! takes them from the wall clock, so we persist the last one used and refuse to start the
//! link when the clock is behind it (a companion without RTC that booted in 1970 would
//! otherwise be rejected by the autopilot, or, worse, replay a window of old timestamps).
//! The timestamp is persisted at each link start and then every
//! [`TIMESTAMP_PERSIST_INTERVAL_S`] while the process runs, so a restart knows the last one
//! used to within that interval.

use std::path::{Path, PathBuf};

use mavlink::dialects::ardupilotmega as ap;
use serde::Deserialize;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MavlinkSigningConfig {
    /// The shared secret, 64 hex digits (`aircap-gcs keys` style file, 0600).
    pub key_file: PathBuf,
    /// Our link id in the signature (distinct per link to the same autopilot).
    #[serde(default)]
    pub link_id: u8,
    /// Drop unsigned inbound frames (default). Off only while migrating an autopilot.
    #[serde(default = "yes")]
    pub require_signed: bool,
    /// The last signing timestamp used, persisted (e.g. `/var/lib/aircap/mavlink-timestamp`).
    pub timestamp_file: PathBuf,
    /// Send SETUP_SIGNING with the key on connect (autopilots that accept it, e.g. ArduPilot
    /// over a secure link such as USB). Off by default: the key crosses the link in clear.
    #[serde(default)]
    pub send_setup_signing: bool,
}

fn yes() -> bool {
    true
}

#[derive(Debug, thiserror::Error)]
pub enum SigningSetupError {
    #[error(transparent)]
    Key(#[from] aircap_transport::keyfile::KeyFileError),
    #[error("{0}")]
    Timestamp(String),
    #[error(
        "the clock is behind the last MAVLink signing timestamp ({now} < {persisted} in 10 µs ticks since 2015): set the time before starting the link"
    )]
    ClockBehind { now: u64, persisted: u64 },
}

/// MAVLink's signing timestamp for a Unix time in µs.
pub fn mavlink_timestamp(unix_us: u64) -> u64 {
    unix_us.saturating_sub(1_420_070_400 * 1_000_000) / 10
}

fn now_unix_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// Check the clock against the persisted timestamp and persist the current one.
pub fn check_and_persist_timestamp(path: &Path, now_ts: u64) -> Result<(), SigningSetupError> {
    let persisted = aircap_transport::durable::read_counter(path).map_err(SigningSetupError::Timestamp)?;
    if let Some(p) = persisted
        && now_ts < p
    {
        return Err(SigningSetupError::ClockBehind {
            now: now_ts,
            persisted: p,
        });
    }
    aircap_transport::durable::write_counter(path, now_ts).map_err(|e| SigningSetupError::Timestamp(e.to_string()))
}

/// How often the signing timestamp is persisted while the link runs.
pub const TIMESTAMP_PERSIST_INTERVAL_S: u64 = 10;

/// Persist the signing timestamp every [`TIMESTAMP_PERSIST_INTERVAL_S`] (one thread per file
/// for the life of the process; link restarts reuse it). A clock that went behind the
/// persisted value is logged, not persisted over.
fn keep_timestamp_persisted(path: &Path) {
    use std::sync::{Mutex, OnceLock};
    static KEPT: OnceLock<Mutex<std::collections::HashSet<PathBuf>>> = OnceLock::new();
    let kept = KEPT.get_or_init(Default::default);
    let mut kept = kept.lock().unwrap_or_else(|p| p.into_inner());
    if !kept.insert(path.to_path_buf()) {
        return;
    }
    let path = path.to_path_buf();
    let spawned = std::thread::Builder::new()
        .name("mavlink-timestamp".into())
        .spawn(move || {
            loop {
                std::thread::sleep(std::time::Duration::from_secs(TIMESTAMP_PERSIST_INTERVAL_S));
                if let Err(e) = check_and_persist_timestamp(&path, mavlink_timestamp(now_unix_us())) {
                    tracing::error!(path = %path.display(), "MAVLink signing timestamp not persisted: {e}");
                }
            }
        });
    if let Err(e) = spawned {
        tracing::error!("cannot start the MAVLink timestamp keeper: {e}");
    }
}

/// The key and the crate's signing config, after the timestamp check.
pub fn prepare(cfg: &MavlinkSigningConfig) -> Result<([u8; 32], mavlink::SigningConfig), SigningSetupError> {
    let key = aircap_transport::keyfile::load_secret_32(&cfg.key_file)?;
    check_and_persist_timestamp(&cfg.timestamp_file, mavlink_timestamp(now_unix_us()))?;
    Ok((
        key,
        mavlink::SigningConfig::new(key, cfg.link_id, true, !cfg.require_signed),
    ))
}

/// Apply `[autopilot.signing]` to a fresh connection; returns the SETUP_SIGNING message to
/// send when configured to.
pub fn configure(
    conn: &mut mavlink::AsyncConnection<ap::MavMessage>,
    cfg: &crate::config::AutopilotConfig,
) -> Result<Option<ap::MavMessage>, SigningSetupError> {
    use mavlink::AsyncMavConnection;
    let Some(s) = &cfg.signing else { return Ok(None) };
    let (key, sc) = prepare(s)?;
    keep_timestamp_persisted(&s.timestamp_file);
    conn.setup_signing(Some(sc));
    Ok(s.send_setup_signing
        .then(|| setup_signing_message(key, cfg.system_id, 1)))
}

/// SETUP_SIGNING for an autopilot that accepts its key over MAVLink.
pub fn setup_signing_message(key: [u8; 32], target_system: u8, target_component: u8) -> ap::MavMessage {
    ap::MavMessage::SETUP_SIGNING(ap::SETUP_SIGNING_DATA {
        initial_timestamp: mavlink_timestamp(now_unix_us()),
        target_system,
        target_component,
        secret_key: key,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clock_behind_the_persisted_timestamp_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("ts");
        check_and_persist_timestamp(&p, 1000).unwrap();
        check_and_persist_timestamp(&p, 2000).unwrap();
        assert!(matches!(
            check_and_persist_timestamp(&p, 1500),
            Err(SigningSetupError::ClockBehind {
                now: 1500,
                persisted: 2000
            })
        ));
        assert_eq!(mavlink_timestamp(1_420_070_400 * 1_000_000 + 100), 10);
    }
}
