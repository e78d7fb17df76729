//! `aircap-protocol`: the single definition of every message and convention shared by AirCap
//! processes — time, frames and geodesy, the camera model, messages, Zenoh keys, the codec.
//!
//! Invariant: this crate depends on no other crate of ours, does no I/O and reads no clock.

pub mod auth;
pub mod camera;
pub mod codec;
pub mod fixtures;
pub mod foxglove;
pub mod frames;
pub mod geodesy;
pub mod keys;
pub mod messages;
pub mod time;
pub mod validate;

pub use codec::{AnyMessage, DecodeError, EncodeError, MessageKind, WireMessage, decode, decode_any, encode};
pub use messages::*;
pub use time::Timestamp;
