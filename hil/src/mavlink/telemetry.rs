//! Builds ArduCopter telemetry messages from an autopilot report (its *estimate*).

use ::mavlink::dialects::ardupilotmega as ap;
use ap::{MavMessage, MavModeFlag, MavSysStatusSensor};
use nalgebra::Vector3;

use super::LinkState;
use super::streams::*;
use crate::world::World;
use crate::world::vehicle::autopilot::{StatusText, TextSeverity};
use crate::world::vehicle::land_detector::LandedState;
use crate::world::vehicle::modes::CopterMode;

fn time_boot_ms(stamp_ns: i64, boot_ns: i64) -> u32 {
    ((stamp_ns - boot_ns).max(0) / 1_000_000) as u32
}

fn deg_e7(d: f64) -> i32 {
    (d * 1e7).round() as i32
}

fn mm(m: f64) -> i32 {
    (m * 1000.0).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

fn cm_s(v: f64) -> i16 {
    (v * 100.0).round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

/// Heading in centidegrees 0..35999.
fn cdeg(rad: f64) -> u16 {
    (rad.to_degrees().rem_euclid(360.0) * 100.0).round() as u16 % 36000
}

pub fn statustext(t: &StatusText) -> MavMessage {
    let severity = match t.severity {
        TextSeverity::Critical => ap::MavSeverity::MAV_SEVERITY_CRITICAL,
        TextSeverity::Warning => ap::MavSeverity::MAV_SEVERITY_WARNING,
        TextSeverity::Info => ap::MavSeverity::MAV_SEVERITY_INFO,
    };
    // STATUSTEXT holds 50 bytes; cut on a character boundary.
    let mut text = t.text.clone();
    while text.len() > 50 {
        text.pop();
    }
    MavMessage::STATUSTEXT(ap::STATUSTEXT_DATA {
        severity,
        text: text.as_str().into(),
    })
}

/// One message of id `msg_id` describing MAV `link.mav_index` now; `None` when it has nothing
/// to say yet (no position before the EKF origin, no home).
pub fn build(world: &mut World, link: &LinkState, msg_id: u32) -> Option<MavMessage> {
    let i = link.mav_index;
    let r = world.report(i);
    let e = r.estimate;
    let boot_ms = time_boot_ms(r.stamp_ns, r.boot_ns);
    let v_ned = World::ned(&e.velocity_enu_mps);
    Some(match msg_id {
        HEARTBEAT => {
            let mut base =
                MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
            if matches!(r.mode, CopterMode::Guided | CopterMode::Rtl | CopterMode::Land) {
                base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
            }
            if r.armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            let system_status = if r.failed {
                ap::MavState::MAV_STATE_CRITICAL
            } else if r.armed {
                ap::MavState::MAV_STATE_ACTIVE
            } else {
                ap::MavState::MAV_STATE_STANDBY
            };
            // PX4: its custom-mode encoding, and AUTO modes flag AUTO_ENABLED.
            let (custom_mode, autopilot) = match r.px4_mode {
                Some(m) => {
                    if m.main_sub().0 == crate::world::vehicle::px4::MAIN_AUTO {
                        base |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
                    }
                    (m.custom_mode(), ap::MavAutopilot::MAV_AUTOPILOT_PX4)
                }
                None => (r.mode.custom_mode(), ap::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA),
            };
            MavMessage::HEARTBEAT(ap::HEARTBEAT_DATA {
                custom_mode,
                mavtype: ap::MavType::MAV_TYPE_QUADROTOR,
                autopilot,
                base_mode: base,
                system_status,
                mavlink_version: 3,
            })
        }
        SYS_STATUS => {
            let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY;
            let mut health = sensors;
            if !r.gps.is_some_and(|g| g.fix_3d) {
                health.remove(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS);
            }
            MavMessage::SYS_STATUS(ap::SYS_STATUS_DATA {
                onboard_control_sensors_present: sensors,
                onboard_control_sensors_enabled: sensors,
                onboard_control_sensors_health: health,
                load: 250,
                voltage_battery: (r.battery_voltage_v * 1000.0).round().clamp(0.0, 65535.0) as u16,
                current_battery: (r.battery_current_a * 100.0).round().clamp(0.0, 32767.0) as i16,
                battery_remaining: (r.battery_remaining_frac * 100.0).round() as i8,
                drop_rate_comm: 0,
                errors_comm: 0,
                errors_count1: 0,
                errors_count2: 0,
                errors_count3: 0,
                errors_count4: 0,
            })
        }
        ATTITUDE => MavMessage::ATTITUDE(ap::ATTITUDE_DATA {
            time_boot_ms: boot_ms,
            roll: e.roll_rad as f32,
            pitch: e.pitch_rad as f32,
            yaw: e.yaw_rad as f32,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: e.yaw_rate_radps as f32,
        }),
        GLOBAL_POSITION_INT => {
            if !r.position_valid {
                return None;
            }
            let g = world.geodetic_of(&e.position_enu_m);
            let home_alt = r.home_enu_m.map(|h| world.geodetic_of(&h).alt_m).unwrap_or(g.alt_m);
            MavMessage::GLOBAL_POSITION_INT(ap::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: boot_ms,
                lat: deg_e7(g.lat_deg),
                lon: deg_e7(g.lon_deg),
                alt: mm(g.alt_m),
                relative_alt: mm(g.alt_m - home_alt),
                vx: cm_s(v_ned.x),
                vy: cm_s(v_ned.y),
                vz: cm_s(v_ned.z),
                hdg: cdeg(e.yaw_rad),
            })
        }
        LOCAL_POSITION_NED => {
            let p = world.local_ned_of(i, &e.position_enu_m)?;
            MavMessage::LOCAL_POSITION_NED(ap::LOCAL_POSITION_NED_DATA {
                time_boot_ms: boot_ms,
                x: p.x as f32,
                y: p.y as f32,
                z: p.z as f32,
                vx: v_ned.x as f32,
                vy: v_ned.y as f32,
                vz: v_ned.z as f32,
            })
        }
        GPS_RAW_INT => {
            let gps = r.gps;
            let fix = gps.filter(|g| g.fix_3d);
            let (lat, lon, alt, vel, cog) = match fix {
                Some(g) => {
                    let geo = world.geodetic_of(&g.position_enu_m);
                    let v = g.velocity_enu_mps;
                    let speed = v.xy().norm();
                    (
                        deg_e7(geo.lat_deg),
                        deg_e7(geo.lon_deg),
                        mm(geo.alt_m),
                        (speed * 100.0).round() as u16,
                        cdeg(v.x.atan2(v.y)),
                    )
                }
                None => (0, 0, 0, 0, 0),
            };
            MavMessage::GPS_RAW_INT(ap::GPS_RAW_INT_DATA {
                time_usec: gps.map_or(0, |g| (g.stamp_ns / 1000).max(0) as u64),
                lat,
                lon,
                alt,
                // HDOP/VDOP × 100, from the accuracy (≈ 1 m per unit of DOP here).
                eph: gps.map_or(u16::MAX, |g| (g.h_acc_m * 100.0).round().min(65534.0) as u16),
                epv: gps.map_or(u16::MAX, |g| (g.v_acc_m * 100.0).round().min(65534.0) as u16),
                vel,
                cog,
                fix_type: if fix.is_some() {
                    ap::GpsFixType::GPS_FIX_TYPE_3D_FIX
                } else {
                    ap::GpsFixType::GPS_FIX_TYPE_NO_FIX
                },
                satellites_visible: gps.map_or(0, |g| g.satellites),
            })
        }
        HOME_POSITION => {
            let h = r.home_enu_m?;
            let g = world.geodetic_of(&h);
            let local = world.local_ned_of(i, &h).unwrap_or_else(Vector3::zeros);
            MavMessage::HOME_POSITION(ap::HOME_POSITION_DATA {
                latitude: deg_e7(g.lat_deg),
                longitude: deg_e7(g.lon_deg),
                altitude: mm(g.alt_m),
                x: local.x as f32,
                y: local.y as f32,
                z: local.z as f32,
                q: [1.0, 0.0, 0.0, 0.0],
                approach_x: 0.0,
                approach_y: 0.0,
                approach_z: 0.0,
            })
        }
        GPS_GLOBAL_ORIGIN => {
            let o = world.ekf_origin(i)?;
            MavMessage::GPS_GLOBAL_ORIGIN(ap::GPS_GLOBAL_ORIGIN_DATA {
                latitude: deg_e7(o.lat_deg),
                longitude: deg_e7(o.lon_deg),
                altitude: mm(o.alt_m),
            })
        }
        BATTERY_STATUS => {
            let mut voltages = [u16::MAX; 10];
            let cell_mv = (r.battery_voltage_v / 4.0 * 1000.0).round().clamp(0.0, 65534.0) as u16;
            voltages[..4].fill(cell_mv);
            MavMessage::BATTERY_STATUS(ap::BATTERY_STATUS_DATA {
                current_consumed: r.battery_consumed_mah.round() as i32,
                energy_consumed: -1,
                temperature: i16::MAX,
                voltages,
                current_battery: (r.battery_current_a * 100.0).round().clamp(0.0, 32767.0) as i16,
                id: 0,
                battery_function: ap::MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                mavtype: ap::MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                battery_remaining: (r.battery_remaining_frac * 100.0).round() as i8,
            })
        }
        EXTENDED_SYS_STATE => MavMessage::EXTENDED_SYS_STATE(ap::EXTENDED_SYS_STATE_DATA {
            vtol_state: ap::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            // The land detector's verdict (world::vehicle::land_detector): ON_GROUND through
            // spool-up, TAKEOFF in a takeoff's climb, LANDING in a descent.
            landed_state: match r.landed_state {
                LandedState::OnGround => ap::MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                LandedState::Takeoff => ap::MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                LandedState::InAir => ap::MavLandedState::MAV_LANDED_STATE_IN_AIR,
                LandedState::Landing => ap::MavLandedState::MAV_LANDED_STATE_LANDING,
            },
        }),
        _ => return None,
    })
}
