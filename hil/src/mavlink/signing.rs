//! MAVLink 2 message signing on the simulated autopilot's side, as ArduPilot does it: with a
//! key configured, inbound frames must carry a valid signature (HMAC-SHA256 over the frame,
//! a per-stream timestamp that only increases); unsigned or wrongly signed frames are ignored
//! and counted, never applied to the world. Outbound frames are signed with the same key.
//!
//! The `mavlink` crate's own signing drops bad frames silently; we verify here on raw frames
//! to count what was refused (the test and the operator want to see the count).

use ::mavlink::dialects::ardupilotmega::MavMessage;
use ::mavlink::{
    MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, SigningConfig, SigningData,
};

/// What the verifier refused, by reason.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SigningCounters {
    pub accepted: u64,
    pub unsigned: u64,
    pub bad_signature: u64,
    pub undecodable: u64,
}

pub struct LinkSigning {
    data: SigningData,
    pub counters: SigningCounters,
}

impl LinkSigning {
    /// `key`: the 32-byte shared secret; `link_id`: ours for outbound frames.
    pub fn new(key: [u8; 32], link_id: u8) -> Self {
        LinkSigning {
            data: SigningData::from_config(SigningConfig::new(key, link_id, true, false)),
            counters: SigningCounters::default(),
        }
    }

    /// The message inside a raw frame when it is signed correctly; `None` (counted) otherwise.
    pub fn accept(&mut self, raw: &MAVLinkMessageRaw) -> Option<(MavHeader, MavMessage)> {
        let MAVLinkMessageRaw::V2(v2) = raw else {
            self.counters.unsigned += 1;
            return None;
        };
        if v2.incompatibility_flags() & ::mavlink::consts::v2::IFLAG_SIGNED == 0 {
            self.counters.unsigned += 1;
            return None;
        }
        if !self.data.verify_signature(v2) {
            self.counters.bad_signature += 1;
            return None;
        }
        match MavMessage::parse(MavlinkVersion::V2, v2.message_id(), v2.payload()) {
            Ok(msg) => {
                self.counters.accepted += 1;
                let header = MavHeader {
                    system_id: v2.system_id() as _,
                    component_id: v2.component_id(),
                    sequence: v2.sequence(),
                };
                Some((header, msg))
            }
            Err(_) => {
                self.counters.undecodable += 1;
                None
            }
        }
    }

    /// A signed raw frame of `msg`.
    pub fn sign(&self, header: MavHeader, msg: &MavMessage) -> MAVLinkMessageRaw {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        self.data.sign_message(&mut raw);
        MAVLinkMessageRaw::V2(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ::mavlink::dialects::ardupilotmega as ap;

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(ap::HEARTBEAT_DATA::default())
    }

    fn header() -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 191,
            sequence: 0,
        }
    }

    #[test]
    fn only_correctly_signed_fresh_frames_pass_and_refusals_are_counted() {
        let companion = LinkSigning::new([5; 32], 1);
        let stranger = LinkSigning::new([6; 32], 1);
        let mut autopilot = LinkSigning::new([5; 32], 0);
        let good = companion.sign(header(), &heartbeat());
        assert!(autopilot.accept(&good).is_some());
        assert!(
            autopilot.accept(&good).is_none(),
            "a replayed frame (same timestamp) is refused"
        );
        assert!(autopilot.accept(&stranger.sign(header(), &heartbeat())).is_none());
        let mut unsigned = MAVLinkV2MessageRaw::new();
        unsigned.serialize_message(header(), &heartbeat());
        assert!(autopilot.accept(&MAVLinkMessageRaw::V2(unsigned)).is_none());
        assert!(autopilot.accept(&companion.sign(header(), &heartbeat())).is_some());
        assert_eq!(
            autopilot.counters,
            SigningCounters {
                accepted: 2,
                unsigned: 1,
                bad_signature: 2,
                undecodable: 0
            }
        );
    }
}
