//! The fleet's Zenoh access-control policy, generated from [`aircap_protocol::keys`] in this one
//! place so that it cannot drift from the keys the code uses.
//!
//! Who may publish (`put`) what, by certificate common name ([`Member::common_name`]):
//!
//! | key | publisher |
//! |---|---|
//! | `mav<i>/{state,detections,estimate,plan,ack,thumbnail,heartbeat,calibration}` | `mav<i>` |
//! | `mav<i>/cmd`, `all/cmd` | `gcs` |
//! | `gcs/heartbeat` (and every other `gcs/<topic>`) | `gcs` |
//! | `mav<i>/{camera,vehicle_truth}`, `hil/<topic>` | `hil` |
//! | everything of the fleet | relays: `router`, `hil` (hubs forward what they accepted) |
//!
//! Every member may subscribe to everything of its fleet, and receives it (egress allowed):
//! confidentiality against outsiders comes from TLS, not from the ACL. Everything else is
//! denied (`default_permission = deny`). Each router enforces the policy on what arrives over
//! each of its links (ingress), so a hub filters what its leaves inject; a MAV router that
//! relays for another MAV is refused (use a `router`/`hil` hub: star topology).
//!
//! Zenoh 1.10 subjects support `cert_common_names` (the TLS peer certificate's CN, read on
//! both ends of a link), `usernames`, `interfaces`, `link_protocols` and `zids`; we use CNs.

use aircap_protocol::MavId;
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use serde_json::{Value, json};

use crate::certs::{Generations, Member, generation_of};

/// Who publishes a topic for a node segment, or `None` when nobody may.
pub fn publisher(node: Node, topic: Topic) -> Option<Member> {
    match (node, topic) {
        (Node::Mav(_) | Node::AllMavs, Topic::Cmd) => Some(Member::GroundStation),
        (Node::AllMavs, _) => None,
        (Node::Mav(_), Topic::Camera | Topic::VehicleTruth | Topic::PersonTruth | Topic::SimClock) => {
            Some(Member::Simulator)
        }
        (
            Node::Mav(m),
            Topic::State
            | Topic::Detections
            | Topic::Estimate
            | Topic::Plan
            | Topic::Ack
            | Topic::Thumbnail
            | Topic::Heartbeat
            | Topic::Calibration,
        ) => Some(Member::Mav(m)),
        (Node::GroundStation, _) => Some(Member::GroundStation),
        (Node::Simulator, _) => Some(Member::Simulator),
    }
}

/// Members that relay for others and may therefore put anything of the fleet.
pub const RELAYS: [Member; 2] = [Member::Router, Member::Simulator];

/// The keys `member` may put, as concrete keys of this fleet (MAV ids `mavs`).
pub fn allowed_puts(keys: &FleetKeys, mavs: &[MavId], member: Member) -> Vec<String> {
    if RELAYS.contains(&member) {
        return vec![keys.everything()];
    }
    let mut nodes: Vec<Node> = mavs.iter().map(|m| Node::Mav(*m)).collect();
    nodes.extend([Node::AllMavs, Node::GroundStation, Node::Simulator]);
    let mut out = Vec::new();
    for node in nodes {
        for topic in Topic::ALL {
            if publisher(node, topic) == Some(member) {
                out.push(keys.key(node, topic));
            }
        }
    }
    out
}

/// The `access_control` section for a fleet with these MAVs. A member is admitted only by
/// the certificate name of its current generation (`generations`; absent: 1), so a
/// re-issued member's old certificate gets nothing ([`crate::certs`]).
pub fn access_control(keys: &FleetKeys, mavs: &[MavId], generations: &Generations) -> Value {
    let mut members: Vec<Member> = mavs.iter().map(|m| Member::Mav(*m)).collect();
    members.extend([Member::GroundStation, Member::Simulator, Member::Router]);
    let mut rules = vec![
        json!({
            "id": "read-fleet",
            "messages": ["put", "declare_subscriber"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": [keys.everything()],
        }),
        json!({
            "id": "subscribe-fleet",
            "messages": ["declare_subscriber"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [keys.everything()],
        }),
    ];
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for m in &members {
        let cn = m.common_name();
        let puts = allowed_puts(keys, mavs, *m);
        let certificate = m.certificate_name(generation_of(generations, *m));
        subjects.push(json!({ "id": cn, "cert_common_names": [certificate] }));
        let mut policy_rules = vec!["read-fleet".to_string(), "subscribe-fleet".to_string()];
        if !puts.is_empty() {
            let id = format!("put-{cn}");
            rules.push(json!({
                "id": id,
                "messages": ["put", "delete"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": puts,
            }));
            policy_rules.push(id);
        }
        policies.push(json!({ "id": format!("policy-{cn}"), "rules": policy_rules, "subjects": [cn] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// A human-readable table of the policy (for `aircap-gcs acl` and the docs).
pub fn describe(keys: &FleetKeys, mavs: &[MavId]) -> String {
    let mut members: Vec<Member> = mavs.iter().map(|m| Member::Mav(*m)).collect();
    members.extend([Member::GroundStation, Member::Simulator, Member::Router]);
    let mut out = String::new();
    for m in members {
        out += &format!("{} may put:\n", m.common_name());
        for k in allowed_puts(keys, mavs, m) {
            out += &format!("  {k}\n");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_ground_station_commands_and_each_mav_owns_its_keys() {
        let k = FleetKeys::new("f").unwrap();
        let mavs = [MavId(1), MavId(2)];
        let gcs = allowed_puts(&k, &mavs, Member::GroundStation);
        assert!(gcs.contains(&k.key(Node::AllMavs, Topic::Cmd)));
        assert!(gcs.contains(&k.mav(MavId(1), Topic::Cmd)));
        assert!(!gcs.contains(&k.mav(MavId(1), Topic::State)));
        let m2 = allowed_puts(&k, &mavs, Member::Mav(MavId(2)));
        assert!(m2.contains(&k.mav(MavId(2), Topic::State)));
        assert!(
            m2.iter()
                .all(|key| matches!(k.parse(key), Some((Node::Mav(MavId(2)), _)))),
            "{m2:?}"
        );
        assert!(!m2.contains(&k.mav(MavId(2), Topic::Cmd)));
        assert!(!m2.contains(&k.mav(MavId(2), Topic::VehicleTruth)), "truth is hil-only");
        let hil = allowed_puts(&k, &mavs, Member::Simulator);
        assert_eq!(hil, vec![k.everything()]);
        // Every topic of every node has a decided publisher except broadcast non-commands.
        for t in Topic::ALL {
            assert!(publisher(Node::Mav(MavId(1)), t).is_some(), "{t:?}");
        }
        let acl = access_control(&k, &mavs, &Generations::new());
        assert_eq!(acl["default_permission"], "deny");
        assert_eq!(acl["subjects"].as_array().unwrap().len(), 5);
    }

    #[test]
    fn the_policy_is_a_valid_zenoh_config() {
        let k = FleetKeys::new("f").unwrap();
        let mut c = zenoh::Config::default();
        c.insert_json5(
            "access_control",
            &access_control(&k, &[MavId(1), MavId(2)], &Generations::new()).to_string(),
        )
        .unwrap();
    }
}
