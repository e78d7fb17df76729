//! `aircap-transport`: the Zenoh shell shared by companion, hil and ground station.
//!
//! - [`endpoints`]: session configuration that is explicit about where a node listens and
//!   connects; multicast scouting and gossip are off unless a field config opts in.
//! - [`typed`]: publishers and subscribers of protocol messages; undecodable payloads are
//!   counted and logged, never fatal.

pub mod acl;
pub mod certs;
pub mod durable;
pub mod endpoints;
pub mod keyfile;
pub mod typed;

pub use endpoints::{
    AccessControl, SessionMode, TlsFiles, TransportError, ZenohEndpoints, free_loopback_port, open_session,
};
pub use typed::{Received, SubscriberStats, TypedPublisher, TypedSubscriber};
