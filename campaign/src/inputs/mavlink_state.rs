//! MAVLink from the autopilot link: the frame decoder, and arbitrary message contents into the
//! companion's state path (`StateBuilder::on_message`, `interpret_ack`) as the link's read loop
//! feeds them (companion/src/autopilot/link.rs).

use aircap_companion::autopilot::command::interpret_ack;
use aircap_companion::autopilot::mav::{self, MavMessage};
use aircap_companion::autopilot::state::StateBuilder;
use aircap_protocol::geodesy::{FleetOrigin, Geodetic};
use aircap_protocol::validate::Validate;
use aircap_protocol::{LinkHealth, MavId, Timestamp};
use mavlink::{MavlinkVersion, Message};

/// The ids `StateBuilder` and the link act on (others are decoded and ignored there).
const HANDLED: [u32; 10] = [
    0,   // HEARTBEAT
    1,   // SYS_STATUS
    24,  // GPS_RAW_INT
    30,  // ATTITUDE
    32,  // LOCAL_POSITION_NED
    33,  // GLOBAL_POSITION_INT
    49,  // GPS_GLOBAL_ORIGIN
    77,  // COMMAND_ACK
    147, // BATTERY_STATUS
    253, // STATUSTEXT
];

fn origin() -> FleetOrigin {
    FleetOrigin::new(Geodetic::new(47.397742, 8.545594, 488.0))
}

fn link() -> LinkHealth {
    LinkHealth {
        autopilot_link_ok: true,
        autopilot_silence_s: 0.0,
        mavlink_errors: 0,
    }
}

/// Feed one decoded message to a state builder; whatever state comes out must be valid (it
/// is published on Zenoh and read by the safety layer; `encode` refuses an invalid one).
fn feed(b: &mut StateBuilder, origin: &FleetOrigin, msg: &MavMessage, k: u64) {
    if let MavMessage::COMMAND_ACK(a) = msg {
        let _ = interpret_ack(a.command, a, 255, 190);
    }
    let now = Timestamp::from_secs_f64(1_700_000_000.0 + k as f64 * 0.01);
    if let Some(s) = b.on_message(MavId(1), origin, msg, now, link())
        && let Err(e) = s.validate()
    {
        panic!("StateBuilder produced an invalid VehicleState from {msg:?}: {e}\n{s:?}");
    }
    let _ = b.status();
    let _ = b.local_frame();
}

/// Raw bytes as a stream from the link: every CRC-valid frame the decoder finds is fed on.
pub fn mavlink_frames(data: &[u8]) {
    let mut reader = mavlink::MavlinkReader::new(data);
    let mut b = StateBuilder::new();
    let o = origin();
    for k in 0..10_000u64 {
        match reader.read_any_message::<MavMessage>() {
            Ok((_, msg)) => feed(&mut b, &o, &msg, k),
            Err(mavlink::error::MessageReadError::Io(_)) => return, // end of the bytes
            Err(_) => {}
        }
    }
}

/// Structured: a sequence of (message id, payload) pairs with arbitrary contents (what a
/// CRC-valid frame from a faulty autopilot can carry), decoded by the dialect and fed on.
/// Layout per message: 1 byte selecting the id among the handled ones, 1 byte payload length,
/// the payload (MAVLink 2 truncates trailing zeros; the dialect pads them back).
pub fn mavlink_messages(data: &[u8]) {
    let mut b = StateBuilder::new();
    let o = origin();
    let mut rest = data;
    let mut k = 0u64;
    while rest.len() >= 2 {
        let id = HANDLED[rest[0] as usize % HANDLED.len()];
        let len = (rest[1] as usize).min(rest.len() - 2);
        let payload = &rest[2..2 + len];
        rest = &rest[2 + len..];
        if let Ok(msg) = MavMessage::parse(MavlinkVersion::V2, id, payload) {
            feed(&mut b, &o, &msg, k);
        }
        k += 1;
    }
    let _ = mav::MavModeFlag::empty();
}
