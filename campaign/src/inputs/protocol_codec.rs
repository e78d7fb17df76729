//! Wire messages from the network (Zenoh payloads).

use aircap_protocol::codec::{AnyMessage, decode_any, encode};

/// `decode_any` on arbitrary bytes; an accepted message re-encodes and decodes to itself.
pub fn protocol_codec(data: &[u8]) {
    let Ok(msg) = decode_any(data) else { return };
    let bytes = reencode(&msg);
    let again = decode_any(&bytes).unwrap_or_else(|e| panic!("re-encoded {:?} does not decode: {e}", msg.kind()));
    assert_eq!(again, msg, "decode(encode(m)) != m for {:?}", msg.kind());
}

fn reencode(msg: &AnyMessage) -> Vec<u8> {
    macro_rules! enc {
        ($($t:ident),*) => {
            match msg {
                $(AnyMessage::$t(m) => encode(m),)*
            }
        };
    }
    enc!(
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
        SimClock
    )
    .unwrap_or_else(|e| panic!("a decoded (validated) message is refused by encode: {e}"))
}
