//! The operator side: send [`OperatorCommand`](aircap_protocol::OperatorCommand)s over Zenoh
//! and follow each targeted MAV's [`CommandAck`](aircap_protocol::CommandAck).
//!
//! [`acks`] is the pure bookkeeping (which MAV answered what, when a command is settled);
//! [`client`] is the async shell used by the `aircap-gcs` binary.

pub mod acks;
pub mod client;
pub mod signer;
