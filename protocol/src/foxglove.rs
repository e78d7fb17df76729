//! The recordings' channel schemas and the Foxglove message bodies (JSON encoding): the
//! contract between the recorder (companion) and every reader (the offline job, its result
//! MCAP, Foxglove itself), so it lives here, once.
//!
//! Foxglove schemas follow https://github.com/foxglove/schemas (JSON Schema flavour; bytes
//! as base64 strings). `aircap.<Type>` channels carry the protocol struct of that name
//! serialised with serde_json: field names and units exactly as in protocol/src/messages.rs,
//! `Timestamp` as integer UNIX nanoseconds, enums in serde's externally-tagged form.

use std::borrow::Cow;

use crate::Timestamp;
use crate::camera::Intrinsics;
use crate::frames::Quat;
use base64::Engine;
use serde::Serialize;

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Schema {
    pub name: Cow<'static, str>,
    /// MCAP schema encoding (`jsonschema`).
    pub encoding: &'static str,
    pub data: Cow<'static, str>,
}

macro_rules! fox {
    ($name:literal, $props:literal) => {
        Schema {
            name: Cow::Borrowed($name),
            encoding: "jsonschema",
            data: Cow::Borrowed(concat!(
                r#"{"title":""#,
                $name,
                r#"","type":"object","properties":"#,
                $props,
                "}"
            )),
        }
    };
}

pub const COMPRESSED_IMAGE: Schema = fox!(
    "foxglove.CompressedImage",
    r#"{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"data":{"type":"string","contentEncoding":"base64"},"format":{"type":"string"}}"#
);

pub const CAMERA_CALIBRATION: Schema = fox!(
    "foxglove.CameraCalibration",
    r#"{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"width":{"type":"integer","minimum":0},"height":{"type":"integer","minimum":0},"distortion_model":{"type":"string"},"D":{"type":"array","items":{"type":"number"}},"K":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9},"R":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9},"P":{"type":"array","items":{"type":"number"},"minItems":12,"maxItems":12}}"#
);

pub const POSE_IN_FRAME: Schema = fox!(
    "foxglove.PoseInFrame",
    r#"{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"pose":{"type":"object","title":"foxglove.Pose","properties":{"position":{"type":"object","title":"foxglove.Vector3","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","title":"foxglove.Quaternion","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}"#
);

/// The schema of a protocol struct recorded as JSON.
// The subsets of foxglove.SceneUpdate / foxglove.FrameTransforms the offline job's result
// MCAP writes (skeleton lines and joint spheres, camera frames); Foxglove matches schemas by
// name, the JSON Schema documents the fields.
const FOX_TIME: &str = r#"{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;
const FOX_POSE: &str = r#"{"type":"object","title":"foxglove.Pose","properties":{"position":{"type":"object","title":"foxglove.Vector3","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","title":"foxglove.Quaternion","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#;

pub fn scene_update_schema() -> Schema {
    let color = r#"{"type":"object","title":"foxglove.Color","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}}}"#;
    let point = r#"{"type":"object","title":"foxglove.Point3","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
    let line = format!(
        r#"{{"type":"object","title":"foxglove.LinePrimitive","properties":{{"type":{{"type":"integer","description":"0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"}},"pose":{FOX_POSE},"thickness":{{"type":"number"}},"scale_invariant":{{"type":"boolean"}},"points":{{"type":"array","items":{point}}},"color":{color},"colors":{{"type":"array","items":{color}}},"indices":{{"type":"array","items":{{"type":"integer"}}}}}}}}"#
    );
    let sphere = format!(
        r#"{{"type":"object","title":"foxglove.SpherePrimitive","properties":{{"pose":{FOX_POSE},"size":{{"type":"object","title":"foxglove.Vector3","properties":{{"x":{{"type":"number"}},"y":{{"type":"number"}},"z":{{"type":"number"}}}}}},"color":{color}}}}}"#
    );
    let any = r#"{"type":"array","items":{"type":"object"}}"#;
    let entity = format!(
        r#"{{"type":"object","title":"foxglove.SceneEntity","properties":{{"timestamp":{FOX_TIME},"frame_id":{{"type":"string"}},"id":{{"type":"string"}},"lifetime":{{"type":"object","title":"duration","properties":{{"sec":{{"type":"integer"}},"nsec":{{"type":"integer"}}}}}},"frame_locked":{{"type":"boolean"}},"metadata":{any},"arrows":{any},"cubes":{any},"spheres":{{"type":"array","items":{sphere}}},"cylinders":{any},"lines":{{"type":"array","items":{line}}},"triangles":{any},"texts":{any},"models":{any}}}}}"#
    );
    Schema {
        name: Cow::Borrowed("foxglove.SceneUpdate"),
        encoding: "jsonschema",
        data: Cow::Owned(format!(
            r#"{{"title":"foxglove.SceneUpdate","type":"object","properties":{{"deletions":{any},"entities":{{"type":"array","items":{entity}}}}}}}"#
        )),
    }
}

pub fn frame_transforms_schema() -> Schema {
    let v3 = r#"{"type":"object","title":"foxglove.Vector3","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
    let q = r#"{"type":"object","title":"foxglove.Quaternion","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;
    Schema {
        name: Cow::Borrowed("foxglove.FrameTransforms"),
        encoding: "jsonschema",
        data: Cow::Owned(format!(
            r#"{{"title":"foxglove.FrameTransforms","type":"object","properties":{{"transforms":{{"type":"array","items":{{"type":"object","title":"foxglove.FrameTransform","properties":{{"timestamp":{FOX_TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{v3},"rotation":{q}}}}}}}}}}}"#
        )),
    }
}

pub fn aircap(type_name: &str) -> Schema {
    Schema {
        name: Cow::Owned(format!("aircap.{type_name}")),
        encoding: "jsonschema",
        data: Cow::Owned(format!(
            r#"{{"title":"aircap.{type_name}","type":"object","description":"aircap_protocol::{type_name} serialised by serde_json; fields, units and frames as documented in protocol/src/messages.rs","additionalProperties":true}}"#
        )),
    }
}

/// A free-form event record (`/mission/events`).
pub fn event_schema() -> Schema {
    aircap("Event")
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FoxTime {
    pub sec: u64,
    pub nsec: u32,
}

/// The frame id of a MAV's camera in its recording (images and calibration): unique across
/// the fleet, so a session's recordings opened together in Foxglove keep the cameras apart.
pub fn camera_frame_id(mav: crate::MavId, camera: &str) -> String {
    format!("{mav}_{camera}")
}

pub fn fox_time(t: Timestamp) -> FoxTime {
    let ns = t.as_nanos().max(0);
    FoxTime {
        sec: (ns / 1_000_000_000) as u64,
        nsec: (ns % 1_000_000_000) as u32,
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct CompressedImage {
    pub timestamp: FoxTime,
    pub frame_id: String,
    pub data: String,
    pub format: String,
}

pub fn compressed_image(stamp: Timestamp, frame_id: &str, jpeg: &[u8]) -> CompressedImage {
    CompressedImage {
        timestamp: fox_time(stamp),
        frame_id: frame_id.to_string(),
        data: base64::engine::general_purpose::STANDARD.encode(jpeg),
        format: "jpeg".into(),
    }
}

#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct CameraCalibrationMsg {
    pub timestamp: FoxTime,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub distortion_model: String,
    pub D: Vec<f64>,
    pub K: [f64; 9],
    pub R: [f64; 9],
    pub P: [f64; 12],
}

pub fn camera_calibration(stamp: Timestamp, frame_id: &str, i: &Intrinsics) -> CameraCalibrationMsg {
    CameraCalibrationMsg {
        timestamp: fox_time(stamp),
        frame_id: frame_id.to_string(),
        width: i.width_px,
        height: i.height_px,
        distortion_model: "plumb_bob".into(),
        D: i.distortion.to_vec(),
        K: [i.fx_px, 0.0, i.cx_px, 0.0, i.fy_px, i.cy_px, 0.0, 0.0, 1.0],
        R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P: [
            i.fx_px, 0.0, i.cx_px, 0.0, 0.0, i.fy_px, i.cy_px, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct FoxVector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct FoxQuaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct FoxPose {
    pub position: FoxVector3,
    pub orientation: FoxQuaternion,
}

#[derive(Debug, Clone, Serialize)]
pub struct PoseInFrame {
    pub timestamp: FoxTime,
    pub frame_id: String,
    pub pose: FoxPose,
}

pub fn pose_in_frame(stamp: Timestamp, frame_id: &str, p: &[f64; 3], q: &Quat) -> PoseInFrame {
    PoseInFrame {
        timestamp: fox_time(stamp),
        frame_id: frame_id.to_string(),
        pose: FoxPose {
            position: FoxVector3 {
                x: p[0],
                y: p[1],
                z: p[2],
            },
            orientation: FoxQuaternion {
                x: q.x,
                y: q.y,
                z: q.z,
                w: q.w,
            },
        },
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct FoxColor {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

/// `foxglove.FrameTransform`: `child` expressed in `parent` (the child's origin and axes).
#[derive(Debug, Clone, Serialize)]
pub struct FrameTransform {
    pub timestamp: FoxTime,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: FoxVector3,
    pub rotation: FoxQuaternion,
}

#[derive(Debug, Clone, Serialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_valid_json_with_titles() {
        for s in [
            COMPRESSED_IMAGE,
            CAMERA_CALIBRATION,
            POSE_IN_FRAME,
            aircap("VehicleState"),
            scene_update_schema(),
            frame_transforms_schema(),
        ] {
            let v: serde_json::Value = serde_json::from_str(&s.data).unwrap_or_else(|e| panic!("{}: {e}", s.name));
            assert_eq!(v["title"], serde_json::Value::String(s.name.to_string()));
        }
    }

    #[test]
    fn fox_time_splits_nanoseconds() {
        let t = fox_time(Timestamp::from_nanos(1_700_000_000_123_456_789));
        assert_eq!((t.sec, t.nsec), (1_700_000_000, 123_456_789));
    }
}
