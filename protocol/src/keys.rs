//! Zenoh key expressions — the only place any key is spelled.
//!
//! `aircap/<fleet>/<node>/<topic>` where `<node>` is `mav<N>`, `all` (broadcast commands),
//! `gcs` (ground station) or `hil` (simulator).

use crate::messages::MavId;

pub const ROOT: &str = "aircap";

/// Per-node topics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// [`VehicleState`](crate::messages::VehicleState)
    State,
    /// [`PersonDetections`](crate::messages::PersonDetections)
    Detections,
    /// [`PersonEstimate`](crate::messages::PersonEstimate)
    Estimate,
    /// [`PlannedTrajectory`](crate::messages::PlannedTrajectory)
    Plan,
    /// [`OperatorCommand`](crate::messages::OperatorCommand)
    Cmd,
    /// [`CommandAck`](crate::messages::CommandAck)
    Ack,
    /// [`Thumbnail`](crate::messages::Thumbnail): small low-rate JPEG with ROI and boxes, for the operator.
    Thumbnail,
    /// [`Heartbeat`](crate::messages::Heartbeat)
    Heartbeat,
    /// [`CameraCalibration`](crate::messages::CameraCalibration)
    Calibration,
    /// Full-rate [`CameraFrame`](crate::messages::CameraFrame) from the hil camera.
    Camera,
    /// [`VehicleTruth`](crate::messages::VehicleTruth) (hil only).
    VehicleTruth,
    /// [`PersonTruth`](crate::messages::PersonTruth) (hil only, node `hil`).
    PersonTruth,
    /// [`SimClock`](crate::messages::SimClock) (hil only, node `hil`: `aircap/<fleet>/hil/sim_clock`).
    SimClock,
}

impl Topic {
    pub const ALL: [Topic; 13] = [
        Topic::State,
        Topic::Detections,
        Topic::Estimate,
        Topic::Plan,
        Topic::Cmd,
        Topic::Ack,
        Topic::Thumbnail,
        Topic::Heartbeat,
        Topic::Calibration,
        Topic::Camera,
        Topic::VehicleTruth,
        Topic::PersonTruth,
        Topic::SimClock,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Detections => "detections",
            Topic::Estimate => "estimate",
            Topic::Plan => "plan",
            Topic::Cmd => "cmd",
            Topic::Ack => "ack",
            Topic::Thumbnail => "thumbnail",
            Topic::Heartbeat => "heartbeat",
            Topic::Calibration => "calibration",
            Topic::Camera => "camera",
            Topic::VehicleTruth => "vehicle_truth",
            Topic::PersonTruth => "person_truth",
            Topic::SimClock => "sim_clock",
        }
    }

    pub fn parse(s: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.as_str() == s)
    }
}

/// A key's node segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Node {
    Mav(MavId),
    AllMavs,
    GroundStation,
    Simulator,
}

impl Node {
    fn segment(self) -> String {
        match self {
            Node::Mav(id) => format!("mav{}", id.0),
            Node::AllMavs => "all".into(),
            Node::GroundStation => "gcs".into(),
            Node::Simulator => "hil".into(),
        }
    }

    fn parse(s: &str) -> Option<Node> {
        match s {
            "all" => Some(Node::AllMavs),
            "gcs" => Some(Node::GroundStation),
            "hil" => Some(Node::Simulator),
            _ => {
                let n = s.strip_prefix("mav")?;
                if n.is_empty() || !n.bytes().all(|b| b.is_ascii_digit()) || (n.len() > 1 && n.starts_with('0')) {
                    return None;
                }
                n.parse().ok().map(|id| Node::Mav(MavId(id)))
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid fleet name {0:?}: use 1–64 characters from a-z A-Z 0-9 - _")]
pub struct BadFleetName(pub String);

/// Key builder for one fleet.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct FleetKeys {
    fleet: String,
}

impl FleetKeys {
    pub fn new(fleet: &str) -> Result<Self, BadFleetName> {
        let ok = !fleet.is_empty()
            && fleet.len() <= 64
            && fleet
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if ok {
            Ok(FleetKeys {
                fleet: fleet.to_string(),
            })
        } else {
            Err(BadFleetName(fleet.to_string()))
        }
    }

    pub fn fleet(&self) -> &str {
        &self.fleet
    }

    /// The key one node publishes a topic on.
    pub fn key(&self, node: Node, topic: Topic) -> String {
        format!("{ROOT}/{}/{}/{}", self.fleet, node.segment(), topic.as_str())
    }

    pub fn mav(&self, mav: MavId, topic: Topic) -> String {
        self.key(Node::Mav(mav), topic)
    }

    /// Subscription expression matching a topic from every MAV (`aircap/<fleet>/*/<topic>`;
    /// also matches `all`, `gcs`, `hil`, so check [`FleetKeys::parse`]'s node).
    pub fn every_node(&self, topic: Topic) -> String {
        format!("{ROOT}/{}/*/{}", self.fleet, topic.as_str())
    }

    /// Everything of this fleet.
    pub fn everything(&self) -> String {
        format!("{ROOT}/{}/**", self.fleet)
    }

    /// Split a concrete key of this fleet into node and topic.
    pub fn parse(&self, key: &str) -> Option<(Node, Topic)> {
        let mut parts = key.split('/');
        if parts.next()? != ROOT || parts.next()? != self.fleet {
            return None;
        }
        let node = Node::parse(parts.next()?)?;
        let topic = Topic::parse(parts.next()?)?;
        if parts.next().is_some() {
            return None;
        }
        Some((node, topic))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        let k = FleetKeys::new("alpha").unwrap();
        assert_eq!(k.mav(MavId(2), Topic::Detections), "aircap/alpha/mav2/detections");
        assert_eq!(k.every_node(Topic::State), "aircap/alpha/*/state");
        for node in [
            Node::Mav(MavId(0)),
            Node::Mav(MavId(65535)),
            Node::AllMavs,
            Node::GroundStation,
            Node::Simulator,
        ] {
            for topic in Topic::ALL {
                assert_eq!(k.parse(&k.key(node, topic)), Some((node, topic)));
            }
        }
    }

    #[test]
    fn foreign_or_malformed_keys_do_not_parse() {
        let k = FleetKeys::new("alpha").unwrap();
        for bad in [
            "aircap/beta/mav1/state",
            "aircap/alpha/mav1/state/extra",
            "aircap/alpha/mav/state",
            "aircap/alpha/mav01/state",
            "aircap/alpha/mav99999/state",
            "aircap/alpha/mav1/nope",
            "other/alpha/mav1/state",
            "",
        ] {
            assert_eq!(k.parse(bad), None, "{bad}");
        }
        assert!(FleetKeys::new("").is_err());
        assert!(FleetKeys::new("a/b").is_err());
        assert!(FleetKeys::new("a*").is_err());
        assert!(FleetKeys::new("ok-fleet_1").is_ok());
    }
}
