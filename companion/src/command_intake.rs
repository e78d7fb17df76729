//! The command gate's intake (pure): what happens to a payload before the checker task
//! persists its counter and obeys it. Two lanes: Land, Abort and RTL take a lossless lane
//! that the checker always serves first; ordinary traffic is rate-limited per source and
//! sheds (counted) when its lane is full, so no flood of it can push a Land out.
//!
//! With `[command_auth]` every signed payload is pre-checked ([`precheck`]) before it takes
//! any lane (review S1), on the gate's own pre-check thread, not on Zenoh's receive thread
//! and without holding the intake's lock:
//! * a forgery (bad signature) is dropped, counted and never answered (an answer signed by
//!   this MAV over the forger's counter could be believed by the ground station, review s3);
//! * a genuine, fresh Land/Abort/RTL with a counter above the last accepted one enters the
//!   safety lane, once per (request, counter) however often it is copied, until the checker
//!   has finished with it;
//! * genuine ordinary commands take the `Signed` bucket — the ground station's alone, since
//!   nothing forged, replayed or stale gets there;
//! * genuine but replayed, stale or future-stamped commands take their own small
//!   `SignedRefused` bucket: the checker answers them with the reason, and a flood of copies
//!   of one captured command cannot use up the ground station's budget.
//!
//! Without `[command_auth]` (bench setups: anyone may command) unsigned and signed payloads
//! are sorted by kind alone. A source is the key the payload came on (this MAV's or the
//! broadcast one) and its envelope.
//!
//! No clocks: time comes in as seconds on any monotonic clock and as the wall time the
//! command stamps are compared with (kept with the item, so that the checker judges its age
//! at the same instant).

use std::collections::{HashMap, HashSet, VecDeque};

use aircap_protocol::{AnyMessage, CommandKind, DecodeError, Timestamp};

use crate::command_auth::{CommandChecker, Rejection, Verdict};

/// Ordinary payloads waiting for the checks at most.
pub const ORDINARY_CAPACITY: usize = 64;
/// Per-source rate of ordinary payloads (sustained, per second) and burst.
pub const ORDINARY_RATE_PER_S: f64 = 50.0;
pub const ORDINARY_BURST: f64 = 100.0;
/// Rate and burst of genuine but refused (replayed, stale) payloads: enough to tell an
/// operator why, not enough for copies of one captured command to cost much.
pub const REFUSED_RATE_PER_S: f64 = 5.0;
pub const REFUSED_BURST: f64 = 10.0;
/// Memory guard of the safety lane. With `[command_auth]` it holds only distinct genuine
/// commands not yet accepted (a handful); without it (bench setups, anyone may command) a
/// flood of distinct unsigned Lands could reach it, and then the oldest waiting one goes.
pub const SAFETY_CAPACITY: usize = 512;

/// Which subscription a payload came on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    ThisMav,
    Broadcast,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Envelope {
    /// Signed; with `[command_auth]` genuine, fresh and not replayed.
    Signed,
    /// Genuine but replayed, stale or from the future (`[command_auth]` only).
    SignedRefused,
    Unsigned,
    /// Undecodable or not a command.
    Other,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Source {
    pub channel: Channel,
    pub envelope: Envelope,
}

/// A payload waiting for the checks, decoded once.
#[derive(Debug)]
pub struct Item {
    pub source: Source,
    pub message: Result<AnyMessage, DecodeError>,
    /// The wall time of the pre-check: the checker judges age at this instant too.
    pub wall_at_intake: Timestamp,
    /// Waits in (and holds its place in) the safety lane until [`Intake::finished`].
    pub safety: bool,
}

/// Land, Abort and RTL: never shed. (The operator protocol has no separate Disarm; Abort is
/// the command that disarms on the ground.)
pub fn is_safety_kind(kind: &CommandKind) -> bool {
    matches!(
        kind,
        CommandKind::Land | CommandKind::Abort | CommandKind::ReturnToLaunch
    )
}

/// Where a payload goes, decided from the payload alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    Safety { request_id: u64, counter: u64 },
    Ordinary(Envelope),
    Drop(Pushed),
}

/// Decide a payload's lane. `checker`: `Some` when commands must be signed; `last_counter`:
/// the highest counter accepted so far. Verifies the signature of signed payloads (the one
/// expensive step: call it without holding the intake's lock).
pub fn precheck(
    checker: Option<&CommandChecker>,
    last_counter: u64,
    message: &Result<AnyMessage, DecodeError>,
    wall_now: Timestamp,
) -> Decision {
    match (message, checker) {
        (Ok(AnyMessage::SignedCommand(s)), Some(checker)) => match checker.check_against(s, wall_now, last_counter) {
            Verdict::Reject {
                reason: Rejection::BadSignature { .. },
                ..
            } => Decision::Drop(Pushed::Forged),
            Verdict::NotForUs => Decision::Drop(Pushed::NotForUs),
            Verdict::Accept { command, counter } if is_safety_kind(&command.kind) => Decision::Safety {
                request_id: command.request_id,
                counter,
            },
            Verdict::Accept { .. } => Decision::Ordinary(Envelope::Signed),
            Verdict::Reject { .. } => Decision::Ordinary(Envelope::SignedRefused),
        },
        (Ok(AnyMessage::SignedCommand(s)), None) if is_safety_kind(&s.command.kind) => Decision::Safety {
            request_id: s.command.request_id,
            counter: s.counter,
        },
        (Ok(AnyMessage::SignedCommand(_)), None) => Decision::Ordinary(Envelope::Signed),
        (Ok(AnyMessage::OperatorCommand(c)), None) if is_safety_kind(&c.kind) => Decision::Safety {
            request_id: c.request_id,
            counter: 0,
        },
        (Ok(AnyMessage::OperatorCommand(_)), _) => Decision::Ordinary(Envelope::Unsigned),
        _ => Decision::Ordinary(Envelope::Other),
    }
}

#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at_s: f64,
}

/// What [`Intake::push`] did with a payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pushed {
    Safety,
    Ordinary,
    /// Over its source's rate: shed before any check.
    ShedRate,
    /// The ordinary lane was full: shed.
    ShedFull,
    /// The safety lane hit its memory guard: the oldest waiting one was dropped.
    SafetyOverflow,
    /// A copy of a safety command already waiting or being checked: dropped.
    Duplicate,
    /// Not signed by the ground station's key: dropped without an answer.
    Forged,
    /// Validly signed for another MAV: not ours.
    NotForUs,
}

#[derive(Debug, Default)]
pub struct Intake {
    safety: VecDeque<Item>,
    /// (request id, counter) of safety commands waiting or being checked: copies are dropped.
    safety_held: HashSet<(u64, u64)>,
    ordinary: VecDeque<Item>,
    buckets: HashMap<Source, Bucket>,
}

fn safety_key(item: &Item) -> (u64, u64) {
    match &item.message {
        Ok(AnyMessage::SignedCommand(s)) => (s.command.request_id, s.counter),
        Ok(AnyMessage::OperatorCommand(c)) => (c.request_id, 0),
        _ => (0, 0),
    }
}

impl Intake {
    pub fn new() -> Self {
        Self::default()
    }

    /// Queue a payload by its [`precheck`] decision.
    pub fn push(
        &mut self,
        channel: Channel,
        message: Result<AnyMessage, DecodeError>,
        decision: Decision,
        now_s: f64,
        wall_at_intake: Timestamp,
    ) -> Pushed {
        match decision {
            Decision::Drop(why) => why,
            Decision::Safety { request_id, counter } => {
                if !self.safety_held.insert((request_id, counter)) {
                    return Pushed::Duplicate;
                }
                let overflow = self.safety.len() >= SAFETY_CAPACITY;
                if overflow && let Some(old) = self.safety.pop_front() {
                    self.safety_held.remove(&safety_key(&old));
                }
                let envelope = match &message {
                    Ok(AnyMessage::OperatorCommand(_)) => Envelope::Unsigned,
                    _ => Envelope::Signed,
                };
                self.safety.push_back(Item {
                    source: Source { channel, envelope },
                    message,
                    wall_at_intake,
                    safety: true,
                });
                if overflow {
                    Pushed::SafetyOverflow
                } else {
                    Pushed::Safety
                }
            }
            Decision::Ordinary(envelope) => {
                let source = Source { channel, envelope };
                let (rate, burst) = match envelope {
                    Envelope::SignedRefused => (REFUSED_RATE_PER_S, REFUSED_BURST),
                    _ => (ORDINARY_RATE_PER_S, ORDINARY_BURST),
                };
                let b = self.buckets.entry(source).or_insert(Bucket {
                    tokens: burst,
                    at_s: now_s,
                });
                let dt = (now_s - b.at_s).max(0.0);
                b.tokens = (b.tokens + dt * rate).min(burst);
                b.at_s = b.at_s.max(now_s);
                if b.tokens < 1.0 {
                    return Pushed::ShedRate;
                }
                b.tokens -= 1.0;
                if self.ordinary.len() >= ORDINARY_CAPACITY {
                    return Pushed::ShedFull;
                }
                self.ordinary.push_back(Item {
                    source,
                    message,
                    wall_at_intake,
                    safety: false,
                });
                Pushed::Ordinary
            }
        }
    }

    /// The next payload to check: the safety lane first. A safety item keeps its place in
    /// the duplicate set until [`Intake::finished`] (copies arriving while it is persisted
    /// are dropped).
    pub fn pop(&mut self) -> Option<Item> {
        self.safety.pop_front().or_else(|| self.ordinary.pop_front())
    }

    /// The checker is done with `item` (accepted, refused or failed).
    pub fn finished(&mut self, item: &Item) {
        if item.safety {
            self.safety_held.remove(&safety_key(item));
        }
    }

    pub fn len(&self) -> usize {
        self.safety.len() + self.ordinary.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
