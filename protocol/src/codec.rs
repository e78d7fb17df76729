//! The wire codec: one compact binary encoding for everything that crosses the network.
//!
//! Layout: `b"AC"`, format version (u8), message kind (u8), then the message in
//! [postcard](https://docs.rs/postcard) (varint integers, little-endian floats, length-prefixed
//! sequences). Postcard was chosen because it is compact (a detection message is ~100 bytes),
//! has a stable, documented wire format (1.0 spec), is serde-driven so messages are defined
//! once, and its decoder is bounds-checked: arbitrary bytes give an error, never a panic.
//!
//! Encoding refuses invalid content (NaN, unnormalised quaternions, …) so that a bad value is
//! caught at its source; decoding checks the same and names the field.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::auth::{SignedAck, SignedCommand};
use crate::messages::*;
use crate::validate::{InvalidValue, Validate};

pub const MAGIC: [u8; 2] = *b"AC";
/// Bumped on any incompatible change of a message.
pub const WIRE_VERSION: u8 = 1;
pub const HEADER_LEN: usize = 4;

/// Every kind of message, with its stable wire code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum MessageKind {
    VehicleState = 1,
    PersonDetections = 2,
    PersonEstimate = 3,
    PlannedTrajectory = 4,
    OperatorCommand = 5,
    CommandAck = 6,
    CameraCalibration = 7,
    Heartbeat = 8,
    CameraFrame = 9,
    PersonTruth = 10,
    VehicleTruth = 11,
    FormationSettings = 12,
    SignedCommand = 13,
    SignedAck = 14,
    Thumbnail = 15,
    SimClock = 16,
}

impl MessageKind {
    pub const ALL: [MessageKind; 16] = [
        MessageKind::VehicleState,
        MessageKind::PersonDetections,
        MessageKind::PersonEstimate,
        MessageKind::PlannedTrajectory,
        MessageKind::OperatorCommand,
        MessageKind::CommandAck,
        MessageKind::CameraCalibration,
        MessageKind::Heartbeat,
        MessageKind::CameraFrame,
        MessageKind::PersonTruth,
        MessageKind::VehicleTruth,
        MessageKind::FormationSettings,
        MessageKind::SignedCommand,
        MessageKind::SignedAck,
        MessageKind::Thumbnail,
        MessageKind::SimClock,
    ];

    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u8 == code)
    }
}

/// A message type that can cross the wire.
pub trait WireMessage: Serialize + DeserializeOwned + Validate {
    const KIND: MessageKind;
}

macro_rules! wire {
    ($($t:ident),* $(,)?) => {
        $(impl WireMessage for $t { const KIND: MessageKind = MessageKind::$t; })*

        /// Any decoded message, for consumers that take several kinds on one channel.
        #[derive(Debug, Clone, PartialEq)]
        pub enum AnyMessage { $($t($t)),* }

        impl AnyMessage {
            pub fn kind(&self) -> MessageKind {
                match self { $(AnyMessage::$t(_) => MessageKind::$t),* }
            }
        }

        /// Decode a message of whatever kind the header names.
        pub fn decode_any(bytes: &[u8]) -> Result<AnyMessage, DecodeError> {
            match peek_kind(bytes)? {
                $(MessageKind::$t => decode::<$t>(bytes).map(AnyMessage::$t)),*
            }
        }
    };
}

wire!(
    VehicleState,
    PersonDetections,
    PersonEstimate,
    PlannedTrajectory,
    OperatorCommand,
    CommandAck,
    CameraCalibration,
    Heartbeat,
    CameraFrame,
    PersonTruth,
    VehicleTruth,
    FormationSettings,
    SignedCommand,
    SignedAck,
    Thumbnail,
    SimClock,
);

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    #[error("refusing to encode {kind:?}: {source}")]
    Invalid { kind: MessageKind, source: InvalidValue },
    #[error("serialising {kind:?} failed: {reason}")]
    Serialize { kind: MessageKind, reason: String },
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("truncated message: {got} bytes, header needs {HEADER_LEN}")]
    TooShort { got: usize },
    #[error("not an AirCap message (magic {got:02x?}, want {MAGIC:02x?})")]
    BadMagic { got: [u8; 2] },
    #[error("wire format version {got} is not supported (this build speaks {WIRE_VERSION})")]
    UnsupportedVersion { got: u8 },
    #[error("unknown message kind code {0}")]
    UnknownKind(u8),
    #[error("expected a {expected:?} message, got {got:?}")]
    WrongKind { expected: MessageKind, got: MessageKind },
    #[error("{kind:?} payload is truncated")]
    Truncated { kind: MessageKind },
    #[error("{kind:?} payload is malformed: {reason}")]
    Malformed { kind: MessageKind, reason: String },
    #[error("{kind:?} payload has {extra} unexpected trailing bytes")]
    TrailingBytes { kind: MessageKind, extra: usize },
    #[error("{kind:?} message carries an invalid value: {source}")]
    Invalid { kind: MessageKind, source: InvalidValue },
    #[error("{kind:?} message of {got} bytes exceeds the cap of {cap} bytes")]
    TooLarge { kind: MessageKind, got: usize, cap: usize },
}

/// Largest payload (header included) accepted for a kind, checked before decoding so that the
/// decoder never works on (or allocates for) more: camera frames up to 64 MiB (a 4K RGB8
/// image is 25 MiB), everything else 256 KiB (the largest real one, a heartbeat full of
/// alerts, stays under 50 KiB with the [`caps`](crate::validate::caps)).
pub const fn max_payload_bytes(kind: MessageKind) -> usize {
    match kind {
        MessageKind::CameraFrame => 64 << 20,
        _ => 256 << 10,
    }
}

/// Encode with header; fails if the content is invalid.
pub fn encode<M: WireMessage>(msg: &M) -> Result<Vec<u8>, EncodeError> {
    msg.validate()
        .map_err(|source| EncodeError::Invalid { kind: M::KIND, source })?;
    let mut out = vec![MAGIC[0], MAGIC[1], WIRE_VERSION, M::KIND as u8];
    let body = postcard::to_allocvec(msg).map_err(|e| EncodeError::Serialize {
        kind: M::KIND,
        reason: e.to_string(),
    })?;
    out.extend_from_slice(&body);
    Ok(out)
}

/// Read and check the header only.
pub fn peek_kind(bytes: &[u8]) -> Result<MessageKind, DecodeError> {
    if bytes.len() < HEADER_LEN {
        return Err(DecodeError::TooShort { got: bytes.len() });
    }
    if bytes[0..2] != MAGIC {
        return Err(DecodeError::BadMagic {
            got: [bytes[0], bytes[1]],
        });
    }
    if bytes[2] != WIRE_VERSION {
        return Err(DecodeError::UnsupportedVersion { got: bytes[2] });
    }
    MessageKind::from_code(bytes[3]).ok_or(DecodeError::UnknownKind(bytes[3]))
}

/// Decode a message of a known kind; checks header, length and content.
pub fn decode<M: WireMessage>(bytes: &[u8]) -> Result<M, DecodeError> {
    let got = peek_kind(bytes)?;
    if got != M::KIND {
        return Err(DecodeError::WrongKind { expected: M::KIND, got });
    }
    let kind = M::KIND;
    let cap = max_payload_bytes(kind);
    if bytes.len() > cap {
        return Err(DecodeError::TooLarge {
            kind,
            got: bytes.len(),
            cap,
        });
    }
    let (msg, rest) = postcard::take_from_bytes::<M>(&bytes[HEADER_LEN..]).map_err(|e| match e {
        postcard::Error::DeserializeUnexpectedEnd => DecodeError::Truncated { kind },
        other => DecodeError::Malformed {
            kind,
            reason: other.to_string(),
        },
    })?;
    if !rest.is_empty() {
        return Err(DecodeError::TrailingBytes {
            kind,
            extra: rest.len(),
        });
    }
    msg.validate().map_err(|source| DecodeError::Invalid { kind, source })?;
    Ok(msg)
}
