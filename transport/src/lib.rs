//! `aircap-transport`: the Zenoh shell shared by companion, hil and ground station.
//!
//! - [`endpoints`]: session configuration that is explicit about where a node listens and
//!   connects; multicast scouting and gossip are off unless a field config opts in.
//! - [`typed`]: publishers and subscribers of protocol messages; undecodable payloads are
//!   counted and logged, never fatal.

pub mod endpoints;
pub mod typed;

pub use endpoints::{SessionMode, TransportError, ZenohEndpoints, free_loopback_port, open_session};
pub use typed::{Received, SubscriberStats, TypedPublisher, TypedSubscriber};
