//! The ground station's side of signed commands: signs each command with a fresh counter
//! (persisted crash-safely before the command leaves, so a restarted ground station never
//! reuses one) and verifies each MAV's signed acks.
//!
//! Counter: `max(last + 1, wall clock in µs)`. The clock term keeps counters increasing even
//! when the counter file is lost (a new laptop): companions compare against the highest
//! counter they accepted, which is at most "now" in µs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use aircap_protocol::auth::{PublicKey, SignedAck, SignedCommand, SigningKey, ack_signature_ok, sign_command};
use aircap_protocol::{CommandAck, MavId, OperatorCommand};
use aircap_transport::durable::{read_counter, write_counter};
use aircap_transport::keyfile::{key_paths, load_public_key, load_signing_key};

/// Why an ack was not believed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AckRefusal {
    #[error("ack from {0} refused: no public key for that MAV")]
    UnknownMav(MavId),
    #[error("ack from {0} refused: bad signature")]
    BadSignature(MavId),
    #[error("ack from {0} refused: it answers counter {1}, which this ground station did not send")]
    WrongCounter(MavId, u64),
    #[error("unsigned ack from {0} refused: acks must be signed")]
    Unsigned(MavId),
}

pub struct CommandSigner {
    fleet: String,
    key: SigningKey,
    counter_file: PathBuf,
    last: u64,
    mav_keys: BTreeMap<MavId, PublicKey>,
}

impl CommandSigner {
    /// `key_dir` holds `gcs.key` and `mav<N>.pub` for every MAV whose acks are verified
    /// (what `aircap-gcs keys` writes); the counter lives in `counter_file`.
    pub fn load(fleet: &str, key_dir: &Path, counter_file: &Path) -> anyhow::Result<Self> {
        let key = load_signing_key(&key_paths(key_dir, "gcs").0)?;
        let mut mav_keys = BTreeMap::new();
        for entry in std::fs::read_dir(key_dir).map_err(|e| anyhow::anyhow!("{}: {e}", key_dir.display()))? {
            let path = entry?.path();
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if let Some(n) = name.strip_prefix("mav").and_then(|r| r.strip_suffix(".pub"))
                && let Ok(id) = n.parse::<u16>()
            {
                mav_keys.insert(MavId(id), load_public_key(&path)?);
            }
        }
        let last = read_counter(counter_file).map_err(anyhow::Error::msg)?.unwrap_or(0);
        Ok(CommandSigner {
            fleet: fleet.to_string(),
            key,
            counter_file: counter_file.to_path_buf(),
            last,
            mav_keys,
        })
    }

    pub fn from_parts(
        fleet: &str,
        key: SigningKey,
        counter_file: PathBuf,
        mav_keys: BTreeMap<MavId, PublicKey>,
    ) -> Self {
        let last = read_counter(&counter_file).ok().flatten().unwrap_or(0);
        CommandSigner {
            fleet: fleet.to_string(),
            key,
            counter_file,
            last,
            mav_keys,
        }
    }

    pub fn public_key(&self) -> PublicKey {
        self.key.public_key()
    }

    /// Sign with the next counter, persisted first.
    pub fn sign(&mut self, command: OperatorCommand, now_us: u64) -> anyhow::Result<SignedCommand> {
        let counter = (self.last + 1).max(now_us);
        write_counter(&self.counter_file, counter)?;
        self.last = counter;
        Ok(sign_command(&self.key, &self.fleet, command, counter))
    }

    /// The ack's content when `mav`'s key signed it over one of `sent` counters.
    pub fn verify_ack(&self, a: &SignedAck, sent: &[u64]) -> Result<CommandAck, AckRefusal> {
        let mav = a.ack.mav;
        let key = self.mav_keys.get(&mav).ok_or(AckRefusal::UnknownMav(mav))?;
        if !ack_signature_ok(key, &self.fleet, a) {
            return Err(AckRefusal::BadSignature(mav));
        }
        if !sent.contains(&a.command_counter) {
            return Err(AckRefusal::WrongCounter(mav, a.command_counter));
        }
        Ok(a.ack.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::auth::sign_ack;
    use aircap_protocol::{AckResult, CommandKind, CommandTarget, Timestamp};

    #[test]
    fn counters_increase_across_restarts_and_acks_are_checked() {
        let dir = std::env::temp_dir().join(format!("aircap-signer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("counter");
        let _ = std::fs::remove_file(&file);
        let gcs = || SigningKey::from_seed(&[3; 32]).unwrap();
        let mav = SigningKey::from_seed(&[4; 32]).unwrap();
        let keys: BTreeMap<_, _> = [(MavId(1), mav.public_key())].into();
        let cmd = OperatorCommand {
            request_id: 9,
            target: CommandTarget::AllMavs,
            issued: Timestamp::from_secs_f64(1.0),
            kind: CommandKind::Hold,
        };
        let mut s = CommandSigner::from_parts("f", gcs(), file.clone(), keys.clone());
        let a = s.sign(cmd.clone(), 0).unwrap().counter;
        let b = s.sign(cmd.clone(), 0).unwrap().counter;
        assert!(b > a);
        let mut restarted = CommandSigner::from_parts("f", gcs(), file.clone(), keys);
        assert!(restarted.sign(cmd.clone(), 0).unwrap().counter > b, "persisted");
        assert_eq!(
            restarted.sign(cmd, 5_000_000).unwrap().counter,
            5_000_000,
            "clock floor"
        );

        let ack = CommandAck {
            request_id: 9,
            mav: MavId(1),
            stamp: Timestamp::from_secs_f64(2.0),
            result: AckResult::Accepted,
        };
        assert!(restarted.verify_ack(&sign_ack(&mav, "f", ack.clone(), b), &[b]).is_ok());
        assert_eq!(
            restarted.verify_ack(&sign_ack(&mav, "f", ack.clone(), a), &[b]),
            Err(AckRefusal::WrongCounter(MavId(1), a))
        );
        assert_eq!(
            restarted.verify_ack(&sign_ack(&gcs(), "f", ack.clone(), b), &[b]),
            Err(AckRefusal::BadSignature(MavId(1)))
        );
        let stranger = CommandAck { mav: MavId(7), ..ack };
        assert_eq!(
            restarted.verify_ack(&sign_ack(&mav, "f", stranger, b), &[b]),
            Err(AckRefusal::UnknownMav(MavId(7)))
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
