//! The command gate's intake (pure): what the Zenoh callback does with a payload before the
//! (slow) signature check and counter persistence. The kind is peeked first: Land, Abort and
//! RTL take a lossless lane that the checks always serve first; ordinary traffic is
//! rate-limited per source and sheds (counted) when its lane is full, so no flood of it can
//! push a Land out.
//!
//! A source is what the gate can tell apart before checking a signature: the key the
//! payload came on (this MAV's or the broadcast one) and its envelope (signed, unsigned,
//! undecodable). With `[command_auth]` an unsigned Land is refused anyway, so it is ordinary
//! traffic here: a stranger's unsigned flood cannot fill the safety lane.
//!
//! No clocks: time comes in as seconds on any monotonic clock.

use std::collections::{HashMap, VecDeque};

use aircap_protocol::{AnyMessage, CommandKind, DecodeError};

/// Ordinary payloads waiting for the checks at most.
pub const ORDINARY_CAPACITY: usize = 64;
/// Per-source rate of ordinary payloads (sustained, per second) and burst.
pub const ORDINARY_RATE_PER_S: f64 = 50.0;
pub const ORDINARY_BURST: f64 = 100.0;
/// Memory guard of the safety lane only: far above any ground station's rate (a handful),
/// reached only by a forged flood of signed-looking safety commands; beyond it the oldest
/// waiting one goes (an error is logged). Forgeries are checked first and go fast (one
/// Ed25519 verification each).
pub const SAFETY_CAPACITY: usize = 4096;

/// Which subscription a payload came on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    ThisMav,
    Broadcast,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Envelope {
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

/// The source of a decoded payload and whether it takes the safety lane.
pub fn classify(channel: Channel, message: &Result<AnyMessage, DecodeError>, auth_required: bool) -> (Source, bool) {
    let (envelope, safety) = match message {
        Ok(AnyMessage::SignedCommand(s)) => (Envelope::Signed, is_safety_kind(&s.command.kind)),
        Ok(AnyMessage::OperatorCommand(c)) => (Envelope::Unsigned, !auth_required && is_safety_kind(&c.kind)),
        _ => (Envelope::Other, false),
    };
    (Source { channel, envelope }, safety)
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
}

#[derive(Debug, Default)]
pub struct Intake {
    auth_required: bool,
    safety: VecDeque<Item>,
    ordinary: VecDeque<Item>,
    buckets: HashMap<Source, Bucket>,
}

impl Intake {
    pub fn new(auth_required: bool) -> Self {
        Intake {
            auth_required,
            ..Default::default()
        }
    }

    pub fn push(&mut self, channel: Channel, message: Result<AnyMessage, DecodeError>, now_s: f64) -> Pushed {
        let (source, safety) = classify(channel, &message, self.auth_required);
        let item = Item { source, message };
        if safety {
            let overflow = self.safety.len() >= SAFETY_CAPACITY;
            if overflow {
                self.safety.pop_front();
            }
            self.safety.push_back(item);
            return if overflow {
                Pushed::SafetyOverflow
            } else {
                Pushed::Safety
            };
        }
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

    /// The next payload to check: the safety lane first.
    pub fn pop(&mut self) -> Option<Item> {
        self.safety.pop_front().or_else(|| self.ordinary.pop_front())
    }

    pub fn len(&self) -> usize {
        self.safety.len() + self.ordinary.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
