//! Firmware-family conventions: flight modes, the mode that accepts our setpoints, type masks.

use aircap_protocol::{AutopilotFamily, FlightMode};

use super::mav::{MavAutopilot, MavModeFlag};

pub fn family_of(autopilot: MavAutopilot) -> AutopilotFamily {
    match autopilot {
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => AutopilotFamily::ArduPilot,
        MavAutopilot::MAV_AUTOPILOT_PX4 => AutopilotFamily::Px4,
        _ => AutopilotFamily::Other,
    }
}

/// ArduPilot Copter custom modes.
pub mod copter {
    pub const STABILIZE: u32 = 0;
    pub const ALT_HOLD: u32 = 2;
    pub const AUTO: u32 = 3;
    pub const GUIDED: u32 = 4;
    pub const LOITER: u32 = 5;
    pub const RTL: u32 = 6;
    pub const LAND: u32 = 9;
    /// The pilot's position hold (like LOITER).
    pub const POSHOLD: u32 = 16;
    /// Stop and hold (fence breach, some failsafes, a pilot's switch): not ours.
    pub const BRAKE: u32 = 17;
    /// Return along the path flown (the RC/GCS failsafe's first choice when set).
    pub const SMART_RTL: u32 = 21;
}

/// PX4 custom mode = main mode in bits 16..24, sub mode in bits 24..32.
pub mod px4 {
    pub const MAIN_MANUAL: u32 = 1;
    pub const MAIN_ALTCTL: u32 = 2;
    pub const MAIN_POSCTL: u32 = 3;
    pub const MAIN_AUTO: u32 = 4;
    pub const MAIN_OFFBOARD: u32 = 6;
    pub const MAIN_STABILIZED: u32 = 7;
    pub const SUB_AUTO_TAKEOFF: u32 = 2;
    pub const SUB_AUTO_LOITER: u32 = 3;
    pub const SUB_AUTO_MISSION: u32 = 4;
    pub const SUB_AUTO_RTL: u32 = 5;
    pub const SUB_AUTO_LAND: u32 = 6;

    pub fn custom_mode(main: u32, sub: u32) -> u32 {
        (main << 16) | (sub << 24)
    }
    pub fn split(custom_mode: u32) -> (u32, u32) {
        ((custom_mode >> 16) & 0xff, (custom_mode >> 24) & 0xff)
    }
}

pub fn flight_mode(family: AutopilotFamily, custom_mode: u32) -> FlightMode {
    match family {
        AutopilotFamily::ArduPilot => match custom_mode {
            copter::STABILIZE => FlightMode::Stabilize,
            copter::ALT_HOLD => FlightMode::AltHold,
            copter::AUTO => FlightMode::Auto,
            copter::GUIDED => FlightMode::Guided,
            copter::LOITER | copter::POSHOLD => FlightMode::Loiter,
            copter::RTL | copter::SMART_RTL => FlightMode::Rtl,
            // BRAKE has no FlightMode of its own: `Other` (not ours, a takeover); the raw
            // number stays in custom_mode.
            copter::BRAKE => FlightMode::Other,
            copter::LAND => FlightMode::Land,
            _ => FlightMode::Other,
        },
        AutopilotFamily::Px4 => {
            let (main, sub) = px4::split(custom_mode);
            match (main, sub) {
                (px4::MAIN_MANUAL, _) | (px4::MAIN_STABILIZED, _) => FlightMode::Stabilize,
                (px4::MAIN_ALTCTL, _) => FlightMode::AltHold,
                (px4::MAIN_POSCTL, _) => FlightMode::Loiter,
                (px4::MAIN_OFFBOARD, _) => FlightMode::Guided,
                (px4::MAIN_AUTO, px4::SUB_AUTO_LOITER) => FlightMode::Loiter,
                (px4::MAIN_AUTO, px4::SUB_AUTO_RTL) => FlightMode::Rtl,
                (px4::MAIN_AUTO, px4::SUB_AUTO_LAND) => FlightMode::Land,
                (px4::MAIN_AUTO, _) => FlightMode::Auto,
                _ => FlightMode::Other,
            }
        }
        AutopilotFamily::Other => FlightMode::Other,
    }
}

/// Whether the autopilot itself flies a takeoff in this mode, or holds right after one
/// (PX4 AUTO.TAKEOFF → AUTO.LOITER; ArduPilot GUIDED), as opposed to a mode a pilot or a
/// failsafe selects. PX4's POSCTL maps to `Loiter` like AUTO.LOITER: only the raw number
/// tells them apart.
pub fn autopilot_takeoff_mode(family: AutopilotFamily, custom_mode: u32) -> bool {
    match family {
        AutopilotFamily::Px4 => matches!(
            px4::split(custom_mode),
            (px4::MAIN_AUTO, px4::SUB_AUTO_TAKEOFF | px4::SUB_AUTO_LOITER)
        ),
        _ => custom_mode == copter::GUIDED,
    }
}

pub fn is_armed(base_mode: MavModeFlag) -> bool {
    base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

/// MAV_CMD_DO_SET_MODE parameters (param1 base mode, param2, param3) for a flight mode;
/// `None` when the family has no such mode.
pub fn set_mode_params(family: AutopilotFamily, mode: FlightMode) -> Option<(f32, f32, f32)> {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    match family {
        AutopilotFamily::ArduPilot => {
            let m = match mode {
                FlightMode::Guided => copter::GUIDED,
                FlightMode::Land => copter::LAND,
                FlightMode::Rtl => copter::RTL,
                FlightMode::Loiter => copter::LOITER,
                FlightMode::Stabilize => copter::STABILIZE,
                FlightMode::AltHold => copter::ALT_HOLD,
                FlightMode::Auto => copter::AUTO,
                FlightMode::Other => return None,
            };
            Some((custom, m as f32, 0.0))
        }
        AutopilotFamily::Px4 => {
            let (main, sub) = match mode {
                FlightMode::Guided => (px4::MAIN_OFFBOARD, 0),
                FlightMode::Land => (px4::MAIN_AUTO, px4::SUB_AUTO_LAND),
                FlightMode::Rtl => (px4::MAIN_AUTO, px4::SUB_AUTO_RTL),
                FlightMode::Loiter => (px4::MAIN_AUTO, px4::SUB_AUTO_LOITER),
                FlightMode::Stabilize => (px4::MAIN_STABILIZED, 0),
                FlightMode::AltHold => (px4::MAIN_ALTCTL, 0),
                FlightMode::Auto => (px4::MAIN_AUTO, px4::SUB_AUTO_MISSION),
                FlightMode::Other => return None,
            };
            Some((custom, main as f32, sub as f32))
        }
        AutopilotFamily::Other => None,
    }
}

/// Whether the family needs setpoints streaming before the guided mode is entered
/// (PX4 OFFBOARD: > 2 Hz for ≥ 1 s, or the switch is refused).
pub fn needs_setpoints_before_guided(family: AutopilotFamily) -> bool {
    family == AutopilotFamily::Px4
}

/// How long setpoints must have streamed before switching (PX4: ≥ 1 s; margin added).
pub const PX4_PRESTREAM_S: f64 = 1.2;

/// SET_POSITION_TARGET_LOCAL_NED type masks (bit set = field ignored). Same bits for both
/// families; see aircap.md.
pub mod type_mask {
    pub const POSITION: u16 = 0x0DF8;
    pub const VELOCITY: u16 = 0x0DC7;
    pub const POSITION_VELOCITY: u16 = 0x0DC0;
    pub const POSITION_VELOCITY_ACCEL: u16 = 0x0C00;
    /// Yaw angle used, yaw rate ignored.
    pub const YAW_ANGLE_BITS_CLEAR: u16 = 0x0400;
    /// Position + velocity + yaw angle: accelerations and yaw rate ignored.
    pub const POSITION_VELOCITY_YAW: u16 = POSITION_VELOCITY & !YAW_ANGLE_BITS_CLEAR;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_round_trip_through_set_mode_params() {
        for fam in [AutopilotFamily::ArduPilot, AutopilotFamily::Px4] {
            for m in [
                FlightMode::Guided,
                FlightMode::Land,
                FlightMode::Rtl,
                FlightMode::Loiter,
                FlightMode::AltHold,
            ] {
                let (_, p2, p3) = set_mode_params(fam, m).unwrap();
                let custom = match fam {
                    AutopilotFamily::Px4 => px4::custom_mode(p2 as u32, p3 as u32),
                    _ => p2 as u32,
                };
                assert_eq!(flight_mode(fam, custom), m, "{fam:?} {m:?}");
            }
        }
        assert_eq!(set_mode_params(AutopilotFamily::Other, FlightMode::Guided), None);
    }

    #[test]
    fn masks_match_ardupilot_docs() {
        assert_eq!(type_mask::POSITION_VELOCITY, 3520);
        assert_eq!(type_mask::POSITION_VELOCITY_YAW, 0x09C0);
        // yaw used (bit 10 clear), yaw rate ignored (bit 11 set), accelerations ignored.
        assert_eq!(type_mask::POSITION_VELOCITY_YAW & 0x0400, 0);
        assert_ne!(type_mask::POSITION_VELOCITY_YAW & 0x0800, 0);
        assert_eq!(type_mask::POSITION_VELOCITY_YAW & 0x01C0, 0x01C0);
    }
}
