//! Checking signed operator commands (pure): signature by the ground station's key, target,
//! age and the replay counter. The persisted counter lives in a file the shell
//! ([`crate::command_gate`]) writes crash-safely *before* acting on a command, so a restart
//! never re-opens a window for replaying what was already accepted.
//!
//! Order of checks: signature first (a forged message must not move any state), then the
//! target (commands for other MAVs are not ours to judge), then age, then the counter.

use std::path::PathBuf;

use aircap_protocol::auth::{PublicKey, SignedCommand, addresses, command_signature_ok};
use aircap_protocol::{MavId, OperatorCommand, Timestamp};
use serde::Deserialize;

/// `[command_auth]` of the companion config. Present: only commands signed by the ground
/// station's key are obeyed and acks are signed; absent: unsigned commands are obeyed (tests,
/// bench setups; `--check-config` warns about it for a non-loopback config).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandAuthConfig {
    /// The ground station's public key (`aircap-gcs keys` writes `gcs.pub`).
    pub gcs_public_key: PathBuf,
    /// This MAV's signing key for acks (`mav<N>.key`, mode 0600).
    pub signing_key: PathBuf,
    /// The highest accepted command counter, persisted (e.g. `/var/lib/aircap/command-counter`).
    pub counter_file: PathBuf,
    /// Commands issued longer ago than this are stale (needs clocks within a few seconds:
    /// GPS time or NTP on the field network).
    #[serde(default = "default_max_age_s")]
    pub max_age_s: f64,
    /// Commands stamped further than this in the future are refused (clock skew bound).
    #[serde(default = "default_max_future_s")]
    pub max_future_s: f64,
}

/// Security warnings about a config (for `--check-config`): empty for loopback-only test
/// configs and for TLS + access control + signed commands.
pub fn config_warnings(cfg: &crate::config::CompanionConfig) -> Vec<String> {
    let mut w = cfg.zenoh.security_warnings();
    if cfg.command_auth.is_none() && !cfg.zenoh.is_loopback_only() {
        w.push("command_auth: absent: unsigned operator commands are obeyed".into());
    }
    w
}

fn default_max_age_s() -> f64 {
    30.0
}
fn default_max_future_s() -> f64 {
    5.0
}

/// Why a command was refused (the text goes into the ack's `Rejected { reason }` and the log).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("auth: bad signature (not signed by the ground station key {expected})")]
    BadSignature { expected: String },
    #[error("auth: replayed command (counter {counter} ≤ last accepted {last})")]
    Replayed { counter: u64, last: u64 },
    #[error("auth: stale command (issued {age_s:.1} s ago, limit {max_s:.1} s)")]
    Stale { age_s: f64, max_s: f64 },
    #[error("auth: command issued {ahead_s:.1} s in the future (limit {max_s:.1} s): clocks disagree")]
    FromTheFuture { ahead_s: f64, max_s: f64 },
    #[error("auth: unsigned command refused (this MAV requires signed commands)")]
    Unsigned,
    #[error("auth: cannot persist the replay counter: {0}")]
    PersistFailed(String),
}

#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Obey; persist `counter` first, then [`CommandChecker::commit`].
    Accept { command: OperatorCommand, counter: u64 },
    Reject {
        request_id: u64,
        counter: u64,
        reason: Rejection,
    },
    /// Validly signed but addressed to another MAV.
    NotForUs,
}

/// Decides about signed commands for one MAV.
#[derive(Debug, Clone)]
pub struct CommandChecker {
    fleet: String,
    mav: MavId,
    gcs_key: PublicKey,
    last_counter: u64,
    max_age_s: f64,
    max_future_s: f64,
}

impl CommandChecker {
    /// `last_counter`: what the counter file holds (0 when there is none yet).
    pub fn new(
        fleet: &str,
        mav: MavId,
        gcs_key: PublicKey,
        last_counter: u64,
        max_age_s: f64,
        max_future_s: f64,
    ) -> Self {
        CommandChecker {
            fleet: fleet.to_string(),
            mav,
            gcs_key,
            last_counter,
            max_age_s,
            max_future_s,
        }
    }

    pub fn last_counter(&self) -> u64 {
        self.last_counter
    }

    pub fn check(&self, signed: &SignedCommand, now: Timestamp) -> Verdict {
        self.check_against(signed, now, self.last_counter)
    }

    /// [`Self::check`] against a given highest accepted counter (the intake's pre-check runs
    /// on another thread than the checker, with the counter shared atomically).
    pub fn check_against(&self, signed: &SignedCommand, now: Timestamp, last_counter: u64) -> Verdict {
        let reject = |reason| Verdict::Reject {
            request_id: signed.command.request_id,
            counter: signed.counter,
            reason,
        };
        if !command_signature_ok(&self.gcs_key, &self.fleet, signed) {
            return reject(Rejection::BadSignature {
                expected: self.gcs_key.fingerprint(),
            });
        }
        if !addresses(signed.command.target, self.mav) {
            return Verdict::NotForUs;
        }
        // Saturating: the stamp is the sender's and may be anything.
        let age_s = now.as_nanos().saturating_sub(signed.command.issued.as_nanos()) as f64 * 1e-9;
        if age_s > self.max_age_s {
            return reject(Rejection::Stale {
                age_s,
                max_s: self.max_age_s,
            });
        }
        if -age_s > self.max_future_s {
            return reject(Rejection::FromTheFuture {
                ahead_s: -age_s,
                max_s: self.max_future_s,
            });
        }
        if signed.counter <= last_counter {
            return reject(Rejection::Replayed {
                counter: signed.counter,
                last: last_counter,
            });
        }
        Verdict::Accept {
            command: signed.command.clone(),
            counter: signed.counter,
        }
    }

    /// Record an accepted counter (after it was persisted).
    pub fn commit(&mut self, counter: u64) {
        self.last_counter = self.last_counter.max(counter);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::auth::{SigningKey, sign_command};
    use aircap_protocol::{CommandKind, CommandTarget};

    fn cmd(target: CommandTarget, issued_s: f64) -> OperatorCommand {
        OperatorCommand {
            request_id: 1,
            target,
            issued: Timestamp::from_secs_f64(issued_s),
            kind: CommandKind::Hold,
        }
    }

    #[test]
    fn each_refusal_has_its_reason() {
        let gcs = SigningKey::from_seed(&[1; 32]).unwrap();
        let rogue = SigningKey::from_seed(&[2; 32]).unwrap();
        let mut c = CommandChecker::new("f", MavId(1), gcs.public_key(), 10, 30.0, 5.0);
        let now = Timestamp::from_secs_f64(1000.0);
        let ok = sign_command(&gcs, "f", cmd(CommandTarget::Mav(MavId(1)), 999.0), 11);
        assert!(matches!(c.check(&ok, now), Verdict::Accept { counter: 11, .. }));
        c.commit(11);
        assert!(matches!(
            c.check(&ok, now),
            Verdict::Reject {
                reason: Rejection::Replayed { counter: 11, last: 11 },
                ..
            }
        ));
        let forged = sign_command(&rogue, "f", cmd(CommandTarget::AllMavs, 999.0), 99);
        assert!(matches!(
            c.check(&forged, now),
            Verdict::Reject {
                reason: Rejection::BadSignature { .. },
                ..
            }
        ));
        let other_fleet = sign_command(&gcs, "g", cmd(CommandTarget::AllMavs, 999.0), 99);
        assert!(matches!(
            c.check(&other_fleet, now),
            Verdict::Reject {
                reason: Rejection::BadSignature { .. },
                ..
            }
        ));
        let stale = sign_command(&gcs, "f", cmd(CommandTarget::AllMavs, 900.0), 99);
        assert!(matches!(
            c.check(&stale, now),
            Verdict::Reject {
                reason: Rejection::Stale { .. },
                ..
            }
        ));
        let future = sign_command(&gcs, "f", cmd(CommandTarget::AllMavs, 1010.0), 99);
        assert!(matches!(
            c.check(&future, now),
            Verdict::Reject {
                reason: Rejection::FromTheFuture { .. },
                ..
            }
        ));
        let other = sign_command(&gcs, "f", cmd(CommandTarget::Mav(MavId(2)), 999.0), 99);
        assert_eq!(c.check(&other, now), Verdict::NotForUs);
        assert_eq!(c.last_counter(), 11, "refusals move no state");
    }
}
