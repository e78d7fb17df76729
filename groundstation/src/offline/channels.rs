//! The recorded channels (companion/src/recording) decoded into protocol types. Foxglove
//! messages are JSON with base64 bytes; `aircap.<Type>` channels are the protocol structs as
//! serde JSON.

use aircap_protocol::camera::Intrinsics;
use aircap_protocol::{CameraCalibration, PersonDetections, PersonEstimate, Timestamp, VehicleState};
use base64::Engine;
use serde::Deserialize;

use super::mcap_stream::RawMessage;

/// Topic names, as the companion's recorder writes them.
pub mod topics {
    pub const IMAGE: &str = "/camera/image";
    pub const CALIBRATION: &str = "/camera/calibration";
    pub const CAMERA_MOUNT: &str = "/camera/aircap_calibration";
    pub const STATE: &str = "/vehicle/state";
    pub const DETECTIONS: &str = "/perception/detections";
    pub const ESTIMATE: &str = "/perception/estimate";
    pub const EVENTS: &str = "/mission/events";
}

/// One decoded record of a MAV's recording.
#[derive(Debug, Clone)]
pub enum Record {
    /// A JPEG image (the bytes, still compressed) at its capture time.
    Image {
        stamp: Timestamp,
        jpeg: Vec<u8>,
    },
    /// Intrinsics from the Foxglove calibration (no mount).
    Intrinsics(Intrinsics),
    /// The full calibration with the camera mount.
    Calibration(Box<CameraCalibration>),
    State(Box<VehicleState>),
    Detections(PersonDetections),
    Estimate(Box<PersonEstimate>),
    /// A channel the job does not use.
    Other,
}

#[derive(Deserialize)]
struct FoxTime {
    sec: u64,
    nsec: u32,
}

#[derive(Deserialize)]
struct FoxImage {
    timestamp: FoxTime,
    data: String,
    format: String,
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct FoxCalibration {
    width: u32,
    height: u32,
    D: Vec<f64>,
    K: [f64; 9],
}

fn json<'a, T: Deserialize<'a>>(m: &'a RawMessage) -> Result<T, String> {
    serde_json::from_slice(&m.data).map_err(|e| format!("undecodable JSON: {e}"))
}

/// Decodes a message of a known channel; unknown channels are [`Record::Other`]. The error
/// says what was wrong with the payload.
pub fn decode(m: &RawMessage) -> Result<Record, String> {
    Ok(match m.topic.as_str() {
        topics::IMAGE => {
            let img: FoxImage = json(m)?;
            if !img.format.eq_ignore_ascii_case("jpeg") && !img.format.eq_ignore_ascii_case("jpg") {
                return Err(format!("image format {:?} (only jpeg is recorded)", img.format));
            }
            let jpeg = base64::engine::general_purpose::STANDARD
                .decode(img.data.as_bytes())
                .map_err(|e| format!("image data is not base64: {e}"))?;
            let ns = img.timestamp.sec as i128 * 1_000_000_000 + img.timestamp.nsec as i128;
            let stamp = Timestamp::from_nanos(ns.clamp(0, i64::MAX as i128) as i64);
            Record::Image { stamp, jpeg }
        }
        topics::CALIBRATION => {
            let c: FoxCalibration = json(m)?;
            let mut d = [0.0; 5];
            for (k, v) in c.D.iter().take(5).enumerate() {
                d[k] = *v;
            }
            let i = Intrinsics {
                width_px: c.width,
                height_px: c.height,
                fx_px: c.K[0],
                fy_px: c.K[4],
                cx_px: c.K[2],
                cy_px: c.K[5],
                distortion: d,
            };
            let ok = i.width_px > 0
                && i.height_px > 0
                && i.fx_px > 0.0
                && i.fy_px > 0.0
                && [i.cx_px, i.cy_px].iter().chain(&d).all(|v| v.is_finite());
            if !ok {
                return Err(format!("calibration with unusable intrinsics {i:?}"));
            }
            Record::Intrinsics(i)
        }
        topics::CAMERA_MOUNT => Record::Calibration(Box::new(json(m)?)),
        topics::STATE => Record::State(Box::new(json(m)?)),
        topics::DETECTIONS => Record::Detections(json(m)?),
        topics::ESTIMATE => Record::Estimate(Box::new(json(m)?)),
        _ => Record::Other,
    })
}
