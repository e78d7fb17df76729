//! The MAVLink endpoint scheme of the hil: one UDP endpoint per MAV.
//!
//! Default: the hil *listens* on `udpin:127.0.0.1:<14550 + 10·index>` (14550, 14560, 14570, …)
//! and answers whoever talks to it, like ArduPilot SITL's `--out`-less serial0; a companion
//! connects with `udpout:127.0.0.1:<port>`. The stride of 10 leaves room for a second port per
//! vehicle (e.g. a GCS) without overlaps. Every endpoint is overridable per MAV in the scenario
//! (`mavlink = "…"`) or on the command line.

use std::net::SocketAddr;

pub const BASE_PORT: u16 = 14550;
pub const PORT_STRIDE: u16 = 10;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EndpointError {
    #[error("MAVLink endpoint {0:?} must start with udpin: or udpout:")]
    Scheme(String),
    #[error("MAVLink endpoint {0:?} has no valid HOST:PORT address")]
    Address(String),
}

/// The direction of a UDP endpoint and its socket address.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UdpEndpoint {
    /// Bind and reply to the last sender.
    In(SocketAddr),
    /// Send to a fixed address.
    Out(SocketAddr),
}

pub fn parse_udp_endpoint(s: &str) -> Result<UdpEndpoint, EndpointError> {
    let (ctor, rest): (fn(SocketAddr) -> UdpEndpoint, &str) = if let Some(r) = s.strip_prefix("udpin:") {
        (UdpEndpoint::In, r)
    } else if let Some(r) = s.strip_prefix("udpout:") {
        (UdpEndpoint::Out, r)
    } else {
        return Err(EndpointError::Scheme(s.to_string()));
    };
    rest.parse::<SocketAddr>()
        .map(ctor)
        .map_err(|_| EndpointError::Address(s.to_string()))
}

pub fn default_mavlink_endpoint(index: usize) -> String {
    default_mavlink_endpoint_from(BASE_PORT, index)
}

pub fn default_mavlink_endpoint_from(base_port: u16, index: usize) -> String {
    let port = base_port as usize + PORT_STRIDE as usize * index;
    format!("udpin:127.0.0.1:{port}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_both_directions_and_rejects_junk() {
        assert_eq!(
            parse_udp_endpoint("udpin:127.0.0.1:14550"),
            Ok(UdpEndpoint::In("127.0.0.1:14550".parse().unwrap()))
        );
        assert!(matches!(
            parse_udp_endpoint("udpout:127.0.0.1:9"),
            Ok(UdpEndpoint::Out(_))
        ));
        assert!(matches!(
            parse_udp_endpoint("tcp:127.0.0.1:9"),
            Err(EndpointError::Scheme(_))
        ));
        assert!(matches!(
            parse_udp_endpoint("udpin:localhost"),
            Err(EndpointError::Address(_))
        ));
        assert_eq!(default_mavlink_endpoint(2), "udpin:127.0.0.1:14570");
    }
}
