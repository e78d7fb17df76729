//! The command gate's intake (pure): what the Zenoh callback does with a payload before the
//! checker task persists its counter and obeys it. Two lanes: Land, Abort and RTL take a
//! lossless lane that the checker always serves first; ordinary traffic is rate-limited per
//! source and sheds (counted) when its lane is full, so no flood of it can push a Land out.
//!
//! With `[command_auth]` a signed payload is checked *here*, before it takes any lane
//! (review S1): a forgery (bad signature) is dropped, counted and never answered (an answer
//! signed by this MAV over the forger's counter could be believed by the ground station,
//! review s3); only a genuine, fresh Land/Abort/RTL with a counter above the last accepted
//! one enters the safety lane, once per (request, counter) however often it is replayed.
//! Genuine but stale or replayed commands go to the ordinary lane, where the checker
//! refuses them with the reason. So the safety lane holds only what the ground station's
//! key signed and this MAV has not yet seen, and the one "signed" rate bucket is the ground
//! station's alone: forged signed traffic cannot use it up.
//!
//! A source is what the gate can tell apart: the key the payload came on (this MAV's or the
//! broadcast one) and its envelope (verified signed, unsigned, undecodable). With
//! `[command_auth]` an unsigned Land is refused anyway, so it is ordinary traffic here: a
//! stranger's unsigned flood cannot fill the safety lane.
//!
//! No clocks: time comes in as seconds on any monotonic clock and as the wall time the
//! command stamps are compared with.

use std::collections::{HashMap, HashSet, VecDeque};

use aircap_protocol::{AnyMessage, CommandKind, DecodeError, Timestamp};

use crate::command_auth::{CommandChecker, Rejection, Verdict};

/// Ordinary payloads waiting for the checks at most.
pub const ORDINARY_CAPACITY: usize = 64;
/// Per-source rate of ordinary payloads (sustained, per second) and burst.
pub const ORDINARY_RATE_PER_S: f64 = 50.0;
pub const ORDINARY_BURST: f64 = 100.0;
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
    /// Signed; with `[command_auth]` the signature was verified before the payload got here.
    Signed,
    Unsigned,
    /// Undecodable or not a command.
    Other,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Source {
    pub channel: Channel,
    pub envelope: Envelope,
}

/// A payload waiting for the checks, decoded once (in the callback).
#[derive(Debug)]
pub struct Item {
    pub source: Source,
    pub message: Result<AnyMessage, DecodeError>,
}

/// Land, Abort and RTL: never shed. (The operator protocol has no separate Disarm; Abort is
/// the command that disarms on the ground.)
pub fn is_safety_kind(kind: &CommandKind) -> bool {
    matches!(
        kind,
        CommandKind::Land | CommandKind::Abort | CommandKind::ReturnToLaunch
    )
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
    /// A copy of a safety command already waiting: dropped (the waiting one will be obeyed).
    Duplicate,
    /// Not signed by the ground station's key: dropped without an answer.
    Forged,
    /// Validly signed for another MAV: not ours.
    NotForUs,
}

/// Where a payload goes, decided from the payload alone (and the checker's state).
enum Lane {
    Safety { request_id: u64, counter: u64 },
    Ordinary,
    Drop(Pushed),
}

#[derive(Debug)]
pub struct Intake {
    /// `[command_auth]`: the checker (a copy of the gate task's; its counter moves by
    /// [`Intake::commit`]).
    checker: Option<CommandChecker>,
    safety: VecDeque<Item>,
    /// (request id, counter) of what waits in the safety lane: copies are dropped.
    safety_waiting: HashSet<(u64, u64)>,
    ordinary: VecDeque<Item>,
    buckets: HashMap<Source, Bucket>,
}

impl Intake {
    /// `checker`: `Some` when commands must be signed (`[command_auth]`).
    pub fn new(checker: Option<CommandChecker>) -> Self {
        Intake {
            checker,
            safety: VecDeque::new(),
            safety_waiting: HashSet::new(),
            ordinary: VecDeque::new(),
            buckets: HashMap::new(),
        }
    }

    /// The checker task accepted (and persisted) `counter`: older copies are replays now.
    pub fn commit(&mut self, counter: u64) {
        if let Some(c) = self.checker.as_mut() {
            c.commit(counter);
        }
    }

    fn lane(&self, message: &Result<AnyMessage, DecodeError>, wall_now: Timestamp) -> (Envelope, Lane) {
        match (message, &self.checker) {
            (Ok(AnyMessage::SignedCommand(s)), Some(checker)) => match checker.check(s, wall_now) {
                Verdict::Reject {
                    reason: Rejection::BadSignature { .. },
                    ..
                } => (Envelope::Signed, Lane::Drop(Pushed::Forged)),
                Verdict::NotForUs => (Envelope::Signed, Lane::Drop(Pushed::NotForUs)),
                Verdict::Accept { command, counter } if is_safety_kind(&command.kind) => (
                    Envelope::Signed,
                    Lane::Safety {
                        request_id: command.request_id,
                        counter,
                    },
                ),
                // Genuine ordinary commands, and genuine but stale/replayed ones of any kind
                // (refused with their reason by the checker task, rate-limited here).
                _ => (Envelope::Signed, Lane::Ordinary),
            },
            (Ok(AnyMessage::SignedCommand(s)), None) if is_safety_kind(&s.command.kind) => (
                Envelope::Signed,
                Lane::Safety {
                    request_id: s.command.request_id,
                    counter: s.counter,
                },
            ),
            (Ok(AnyMessage::SignedCommand(_)), None) => (Envelope::Signed, Lane::Ordinary),
            (Ok(AnyMessage::OperatorCommand(c)), None) if is_safety_kind(&c.kind) => (
                Envelope::Unsigned,
                Lane::Safety {
                    request_id: c.request_id,
                    counter: 0,
                },
            ),
            (Ok(AnyMessage::OperatorCommand(_)), _) => (Envelope::Unsigned, Lane::Ordinary),
            _ => (Envelope::Other, Lane::Ordinary),
        }
    }

    pub fn push(
        &mut self,
        channel: Channel,
        message: Result<AnyMessage, DecodeError>,
        now_s: f64,
        wall_now: Timestamp,
    ) -> Pushed {
        let (envelope, lane) = self.lane(&message, wall_now);
        let source = Source { channel, envelope };
        let item = Item { source, message };
        match lane {
            Lane::Drop(why) => why,
            Lane::Safety { request_id, counter } => {
                if !self.safety_waiting.insert((request_id, counter)) {
                    return Pushed::Duplicate;
                }
                let overflow = self.safety.len() >= SAFETY_CAPACITY;
                if overflow && let Some(old) = self.safety.pop_front() {
                    self.safety_waiting.remove(&safety_key(&old));
                }
                self.safety.push_back(item);
                if overflow {
                    Pushed::SafetyOverflow
                } else {
                    Pushed::Safety
                }
            }
            Lane::Ordinary => {
                let b = self.buckets.entry(source).or_insert(Bucket {
                    tokens: ORDINARY_BURST,
                    at_s: now_s,
                });
                let dt = (now_s - b.at_s).max(0.0);
                b.tokens = (b.tokens + dt * ORDINARY_RATE_PER_S).min(ORDINARY_BURST);
                b.at_s = b.at_s.max(now_s);
                if b.tokens < 1.0 {
                    return Pushed::ShedRate;
                }
                b.tokens -= 1.0;
                if self.ordinary.len() >= ORDINARY_CAPACITY {
                    return Pushed::ShedFull;
                }
                self.ordinary.push_back(item);
                Pushed::Ordinary
            }
        }
    }

    /// The next payload to check: the safety lane first.
    pub fn pop(&mut self) -> Option<Item> {
        if let Some(item) = self.safety.pop_front() {
            self.safety_waiting.remove(&safety_key(&item));
            return Some(item);
        }
        self.ordinary.pop_front()
    }

    pub fn len(&self) -> usize {
        self.safety.len() + self.ordinary.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn safety_key(item: &Item) -> (u64, u64) {
    match &item.message {
        Ok(AnyMessage::SignedCommand(s)) => (s.command.request_id, s.counter),
        Ok(AnyMessage::OperatorCommand(c)) => (c.request_id, 0),
        _ => (0, 0),
    }
}
