//! Well-formed sample messages for tests, benchmarks and examples, so that each of them does
//! not spell out every field of a message (and all of them follow a message's changes).

use crate::frames::Quat;
use crate::geodesy::Geodetic;
use crate::messages::{
    AutopilotFamily, AutopilotStatus, BatteryStatus, FlightMode, GpsFix, GpsStatus, LinkHealth, VehicleState,
};
use crate::{MavId, Timestamp};

/// An armed ArduPilot copter in GUIDED with a good 3D fix (0.5 m / 1 m accuracy, matching
/// covariances), at rest, a healthy link and a full-ish battery. Edit the fields a test cares
/// about after the call.
pub fn vehicle_state(mav: MavId, stamp: Timestamp, position_enu_m: [f64; 3], attitude: Quat) -> VehicleState {
    VehicleState {
        mav,
        stamp,
        position_enu_m,
        geodetic: Geodetic::new(47.0, 8.0, 500.0),
        velocity_enu_mps: [0.0; 3],
        attitude,
        position_cov_m2: [[0.25, 0.0, 0.0], [0.0, 0.25, 0.0], [0.0, 0.0, 1.0]],
        velocity_cov_m2ps2: [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]],
        autopilot: AutopilotStatus {
            family: AutopilotFamily::ArduPilot,
            mode: FlightMode::Guided,
            custom_mode: 4,
            armed: true,
        },
        battery: BatteryStatus {
            voltage_v: 16.0,
            remaining_frac: Some(0.8),
        },
        gps: GpsStatus {
            fix: GpsFix::Fix3d,
            satellites: 12,
            h_acc_m: Some(0.5),
            v_acc_m: Some(1.0),
        },
        link: LinkHealth {
            autopilot_link_ok: true,
            autopilot_silence_s: 0.0,
            mavlink_errors: 0,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::Validate;

    #[test]
    fn the_sample_state_is_valid_and_round_trips() {
        let s = vehicle_state(
            MavId(2),
            Timestamp::from_secs_f64(10.0),
            [1.0, 2.0, 8.0],
            Quat::IDENTITY,
        );
        assert!(s.validate().is_ok());
        let bytes = crate::encode(&s).unwrap();
        assert_eq!(crate::decode::<VehicleState>(&bytes).unwrap(), s);
    }
}
