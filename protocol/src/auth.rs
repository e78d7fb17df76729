//! Authenticated operator commands and acks: the signed envelopes and what exactly is signed.
//!
//! The ground station signs each [`OperatorCommand`] (which names its target) together with
//! the fleet name and a strictly increasing `counter` with its Ed25519 key; each companion
//! verifies the signature with the ground station's public key, rejects counters it has
//! already seen (replay) and commands issued too long ago (stale). A companion signs its
//! [`CommandAck`] with its own key over the ack, the fleet and the counter of the command it
//! answers, so an old ack cannot be replayed to confirm a new command.
//!
//! Ed25519 through `ring` (already in the tree for Zenoh's TLS): deterministic signatures,
//! 32-byte keys, no randomness needed to sign. Pure: no I/O, no clocks; key files live in
//! `aircap_transport::keyfile`.

use serde::{Deserialize, Serialize};

use crate::messages::{CommandAck, CommandTarget, MavId, OperatorCommand};
use crate::validate::{Checked, InvalidValue, Validate};

/// Domain separation: a command signature can never be taken for an ack signature.
const COMMAND_DOMAIN: &[u8] = b"aircap/signed-command/v1\0";
const ACK_DOMAIN: &[u8] = b"aircap/signed-ack/v1\0";

pub const SIGNATURE_LEN: usize = 64;
pub const PUBLIC_KEY_LEN: usize = 32;
pub const SEED_LEN: usize = 32;

/// An operator command with the ground station's signature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SignedCommand {
    pub command: OperatorCommand,
    /// Strictly increasing per ground-station key; receivers keep the highest they accepted.
    pub counter: u64,
    /// Ed25519 over [`command_signing_bytes`].
    pub signature: Vec<u8>,
}

/// A companion's ack with its signature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SignedAck {
    pub ack: CommandAck,
    /// The counter of the command answered (0 when the command's own envelope was unusable).
    pub command_counter: u64,
    /// Ed25519 over [`ack_signing_bytes`].
    pub signature: Vec<u8>,
}

fn signature_len(field: &str, s: &[u8]) -> Checked {
    if s.len() != SIGNATURE_LEN {
        return Err(InvalidValue {
            field: field.into(),
            reason: format!("{} bytes, an Ed25519 signature has {SIGNATURE_LEN}", s.len()),
        });
    }
    Ok(())
}

impl Validate for SignedCommand {
    fn validate(&self) -> Checked {
        signature_len("signature", &self.signature)?;
        self.command.validate()
    }
}

impl Validate for SignedAck {
    fn validate(&self) -> Checked {
        signature_len("signature", &self.signature)?;
        self.ack.validate()
    }
}

fn with_fleet(domain: &[u8], fleet: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(128);
    out.extend_from_slice(domain);
    out.extend_from_slice(fleet.as_bytes());
    out.push(0);
    out
}

/// The bytes a command signature covers: domain, fleet, the command (postcard: its target,
/// request id, issue time and kind) and the counter.
pub fn command_signing_bytes(fleet: &str, command: &OperatorCommand, counter: u64) -> Vec<u8> {
    let mut out = with_fleet(COMMAND_DOMAIN, fleet);
    // Plain data serialises infallibly; an empty body would still be covered by the domain.
    out.extend(postcard::to_allocvec(command).unwrap_or_default());
    out.extend_from_slice(&counter.to_le_bytes());
    out
}

/// The bytes an ack signature covers: domain, fleet, the ack and the answered counter.
pub fn ack_signing_bytes(fleet: &str, ack: &CommandAck, command_counter: u64) -> Vec<u8> {
    let mut out = with_fleet(ACK_DOMAIN, fleet);
    out.extend(postcard::to_allocvec(ack).unwrap_or_default());
    out.extend_from_slice(&command_counter.to_le_bytes());
    out
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("an Ed25519 seed has {SEED_LEN} bytes, got {0}")]
    SeedLength(usize),
    #[error("an Ed25519 public key has {PUBLIC_KEY_LEN} bytes, got {0}")]
    PublicKeyLength(usize),
    #[error("ring refused the key: {0}")]
    Rejected(String),
}

/// An Ed25519 signing key (the 32-byte seed is what key files hold).
pub struct SigningKey {
    pair: ring::signature::Ed25519KeyPair,
}

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SigningKey(public {})", hex_of(self.public_key().as_bytes()))
    }
}

impl SigningKey {
    pub fn from_seed(seed: &[u8]) -> Result<Self, KeyError> {
        if seed.len() != SEED_LEN {
            return Err(KeyError::SeedLength(seed.len()));
        }
        let pair = ring::signature::Ed25519KeyPair::from_seed_unchecked(seed)
            .map_err(|e| KeyError::Rejected(e.to_string()))?;
        Ok(SigningKey { pair })
    }

    pub fn public_key(&self) -> PublicKey {
        use ring::signature::KeyPair;
        let mut k = [0u8; PUBLIC_KEY_LEN];
        k.copy_from_slice(self.pair.public_key().as_ref());
        PublicKey(k)
    }

    pub fn sign(&self, msg: &[u8]) -> Vec<u8> {
        self.pair.sign(msg).as_ref().to_vec()
    }
}

/// An Ed25519 public key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PublicKey(pub [u8; PUBLIC_KEY_LEN]);

impl PublicKey {
    pub fn from_bytes(b: &[u8]) -> Result<Self, KeyError> {
        let k: [u8; PUBLIC_KEY_LEN] = b.try_into().map_err(|_| KeyError::PublicKeyLength(b.len()))?;
        Ok(PublicKey(k))
    }

    pub fn as_bytes(&self) -> &[u8; PUBLIC_KEY_LEN] {
        &self.0
    }

    pub fn verify(&self, msg: &[u8], signature: &[u8]) -> bool {
        ring::signature::UnparsedPublicKey::new(&ring::signature::ED25519, &self.0)
            .verify(msg, signature)
            .is_ok()
    }

    /// Short fingerprint for logs (first 8 bytes, hex).
    pub fn fingerprint(&self) -> String {
        hex_of(&self.0[..8])
    }
}

fn hex_of(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Sign a command as the ground station.
pub fn sign_command(key: &SigningKey, fleet: &str, command: OperatorCommand, counter: u64) -> SignedCommand {
    let signature = key.sign(&command_signing_bytes(fleet, &command, counter));
    SignedCommand {
        command,
        counter,
        signature,
    }
}

/// Sign an ack as a companion.
pub fn sign_ack(key: &SigningKey, fleet: &str, ack: CommandAck, command_counter: u64) -> SignedAck {
    let signature = key.sign(&ack_signing_bytes(fleet, &ack, command_counter));
    SignedAck {
        ack,
        command_counter,
        signature,
    }
}

pub fn command_signature_ok(key: &PublicKey, fleet: &str, c: &SignedCommand) -> bool {
    key.verify(&command_signing_bytes(fleet, &c.command, c.counter), &c.signature)
}

pub fn ack_signature_ok(key: &PublicKey, fleet: &str, a: &SignedAck) -> bool {
    key.verify(&ack_signing_bytes(fleet, &a.ack, a.command_counter), &a.signature)
}

/// Whether a command addresses this MAV.
pub fn addresses(target: CommandTarget, mav: MavId) -> bool {
    match target {
        CommandTarget::AllMavs => true,
        CommandTarget::Mav(m) => m == mav,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{AckResult, CommandKind};
    use crate::time::Timestamp;

    fn cmd() -> OperatorCommand {
        OperatorCommand {
            request_id: 7,
            target: CommandTarget::Mav(MavId(2)),
            issued: Timestamp::from_secs_f64(100.0),
            kind: CommandKind::Land,
        }
    }

    #[test]
    fn signatures_bind_fleet_target_counter_and_content() {
        let k = SigningKey::from_seed(&[7; 32]).unwrap();
        let other = SigningKey::from_seed(&[8; 32]).unwrap();
        let s = sign_command(&k, "alpha", cmd(), 5);
        assert!(command_signature_ok(&k.public_key(), "alpha", &s));
        assert!(!command_signature_ok(&other.public_key(), "alpha", &s), "wrong key");
        assert!(!command_signature_ok(&k.public_key(), "beta", &s), "other fleet");
        let mut t = s.clone();
        t.counter = 6;
        assert!(!command_signature_ok(&k.public_key(), "alpha", &t), "counter");
        let mut t = s.clone();
        t.command.target = CommandTarget::AllMavs;
        assert!(!command_signature_ok(&k.public_key(), "alpha", &t), "target");
        let mut t = s;
        t.command.kind = CommandKind::Abort;
        assert!(!command_signature_ok(&k.public_key(), "alpha", &t), "kind");
    }

    #[test]
    fn ack_signatures_bind_the_answered_counter_and_never_pass_as_commands() {
        let k = SigningKey::from_seed(&[9; 32]).unwrap();
        let ack = CommandAck {
            request_id: 7,
            mav: MavId(2),
            stamp: Timestamp::from_secs_f64(101.0),
            result: AckResult::Accepted,
        };
        let a = sign_ack(&k, "alpha", ack, 5);
        assert!(ack_signature_ok(&k.public_key(), "alpha", &a));
        let mut t = a.clone();
        t.command_counter = 4;
        assert!(!ack_signature_ok(&k.public_key(), "alpha", &t));
        let as_cmd = SignedCommand {
            command: cmd(),
            counter: 5,
            signature: a.signature.clone(),
        };
        assert!(!command_signature_ok(&k.public_key(), "alpha", &as_cmd));
    }

    #[test]
    fn bad_key_material_is_a_typed_error() {
        assert_eq!(SigningKey::from_seed(&[1; 31]).unwrap_err(), KeyError::SeedLength(31));
        assert_eq!(
            PublicKey::from_bytes(&[1; 33]).unwrap_err(),
            KeyError::PublicKeyLength(33)
        );
        let pk = SigningKey::from_seed(&[9; 32]).unwrap().public_key();
        assert!(!pk.verify(b"x", &[0; 64]));
        assert!(!pk.verify(b"x", &[0; 3]));
    }
}
