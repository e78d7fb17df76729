//! `result.mcap`: the fitted motion for Foxglove (and any MCAP reader), in the recordings'
//! own frame (`fleet_enu`) and clock (UNIX time), so it plays next to the session's recordings
//! (Foxglove opens several files at once: the MAVs' images, poses and detections beside the fit).
//!
//! Channels (JSON encoding, Foxglove schemas from `aircap_protocol::foxglove`):
//! * `/fit/skeleton` — `foxglove.SceneUpdate` per fitted frame: entity `person0` with the bones
//!   as one LINE_LIST and a sphere per joint (ENU metres);
//! * `/tf` — `foxglove.FrameTransforms` per fitted frame: each camera's refined optical frame
//!   `mav<N>_camera<C>_refined` in `fleet_enu` (x right, y down, z forward, as the recorder's);
//! * `/fit/camera<C>/calibration` — `foxglove.CameraCalibration` of each camera, once, in that
//!   frame (Foxglove draws the frustums from it);
//! * `/fit/camera<C>/image` — `foxglove.CompressedImage`: the recorded JPEG of every fitted
//!   view, unchanged, in the refined frame — Foxglove's image panel draws the skeleton over it.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::foxglove::{
    CAMERA_CALIBRATION, COMPRESSED_IMAGE, FoxQuaternion, FoxVector3, FrameTransform, FrameTransforms, Schema,
    camera_calibration, compressed_image, fox_time, frame_transforms_schema, scene_update_schema,
};
use serde::Serialize;

use super::error::OfflineError;
use super::images::for_each_jpeg;
use super::mcap_stream::Skipped;
use super::outputs::FrameOut;
use super::range::TimeRange;

/// The frame of the recordings' vehicle poses (the recorder's `fleet_enu`).
pub const WORLD_FRAME: &str = "fleet_enu";
pub const SKELETON_TOPIC: &str = "/fit/skeleton";
pub const TF_TOPIC: &str = "/tf";

/// The refined optical frame of camera `camera` on MAV `mav`.
pub fn camera_frame_id(mav: u16, camera: usize) -> String {
    format!("mav{mav}_camera{camera}_refined")
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct ResultMcapStats {
    pub skeleton_messages: usize,
    pub transform_messages: usize,
    pub calibration_messages: usize,
    pub image_messages: usize,
    /// Images that could not be copied (their reason).
    pub skipped: Vec<Skipped>,
}

/// Where camera `camera`'s images come from: its MAV's recording, and the capture times of
/// the views the fit used.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageSource {
    pub camera: usize,
    pub mav: u16,
    pub file: PathBuf,
    pub stamps: BTreeSet<Timestamp>,
}

/// Writes `path` from the fitted frames (non-finite frames are left out: a viewer cannot
/// draw them), the model's joint parents, each camera's intrinsics (index = camera) and the
/// images of `images` (copied from the recordings, not re-encoded).
pub fn write_result_mcap(
    path: &Path,
    frames: &[FrameOut],
    parents: &[Option<usize>],
    intrinsics: &[Intrinsics],
    images: &[ImageSource],
    range: &TimeRange,
) -> Result<ResultMcapStats, OfflineError> {
    let file = std::fs::File::create(path).map_err(|e| OfflineError::output(path, e))?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .library(format!("aircap-gs fit {}", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|e| OfflineError::output(path, e))?;
    let mut channels = Channels::default();
    let mut stats =
        write_fit(&mut w, &mut channels, frames, parents, intrinsics).map_err(|e| OfflineError::output(path, e))?;
    for src in images {
        let topic = format!("/fit/camera{}/image", src.camera);
        let frame_id = camera_frame_id(src.mav, src.camera);
        let mut failure: Option<mcap::McapError> = None;
        let skipped = for_each_jpeg(
            &src.file,
            range,
            |t| src.stamps.contains(&t),
            |stamp, jpeg| {
                if failure.is_some() {
                    return Ok(());
                }
                let msg = compressed_image(stamp, &frame_id, jpeg);
                match channels.write(&mut w, &topic, &COMPRESSED_IMAGE, stamp.as_nanos(), &msg) {
                    Ok(()) => stats.image_messages += 1,
                    Err(e) => failure = Some(e),
                }
                Ok(())
            },
        )?;
        if let Some(e) = failure {
            return Err(OfflineError::output(path, e));
        }
        stats.skipped.extend(skipped);
    }
    w.finish().map_err(|e| OfflineError::output(path, e))?;
    Ok(stats)
}

fn write_fit<W: Write + Seek>(
    w: &mut mcap::Writer<W>,
    channels: &mut Channels,
    frames: &[FrameOut],
    parents: &[Option<usize>],
    intrinsics: &[Intrinsics],
) -> Result<ResultMcapStats, mcap::McapError> {
    let mut stats = ResultMcapStats::default();
    let drawable: Vec<&FrameOut> = frames
        .iter()
        .filter(|f| f.cost.is_finite() && f.joints_enu_m.iter().flatten().all(|x| x.is_finite()))
        .collect();
    // Calibrations first, at the first fitted frame's time, for every camera seen in the fit.
    if let Some(first) = drawable.first() {
        let stamp = Timestamp::from_nanos(first.stamp_ns);
        let mut seen = BTreeMap::new();
        for c in drawable.iter().flat_map(|f| &f.cameras) {
            seen.entry(c.camera).or_insert(c.mav);
        }
        for (&camera, &mav) in &seen {
            let Some(k) = intrinsics.get(camera) else { continue };
            let msg = camera_calibration(stamp, &camera_frame_id(mav, camera), k);
            let topic = format!("/fit/camera{camera}/calibration");
            channels.write(w, &topic, &CAMERA_CALIBRATION, first.stamp_ns, &msg)?;
            stats.calibration_messages += 1;
        }
    }
    let skeleton = scene_update_schema();
    let tf = frame_transforms_schema();
    for f in drawable {
        channels.write(w, SKELETON_TOPIC, &skeleton, f.stamp_ns, &skeleton_update(f, parents))?;
        stats.skeleton_messages += 1;
        let transforms = FrameTransforms {
            transforms: f
                .cameras
                .iter()
                .map(|c| FrameTransform {
                    timestamp: fox_time(Timestamp::from_nanos(f.stamp_ns)),
                    parent_frame_id: WORLD_FRAME.into(),
                    child_frame_id: camera_frame_id(c.mav, c.camera),
                    translation: FoxVector3 {
                        x: c.position_enu_m[0],
                        y: c.position_enu_m[1],
                        z: c.position_enu_m[2],
                    },
                    rotation: FoxQuaternion {
                        w: c.orientation_wxyz[0],
                        x: c.orientation_wxyz[1],
                        y: c.orientation_wxyz[2],
                        z: c.orientation_wxyz[3],
                    },
                })
                .collect(),
        };
        if !transforms.transforms.is_empty() {
            channels.write(w, TF_TOPIC, &tf, f.stamp_ns, &transforms)?;
            stats.transform_messages += 1;
        }
    }
    Ok(stats)
}

/// One `foxglove.SceneUpdate`: the person as bone lines and joint spheres. Every array field
/// of the entity is present (empty where unused) so viewers need not default them.
fn skeleton_update(f: &FrameOut, parents: &[Option<usize>]) -> serde_json::Value {
    let point = |p: &[f64; 3]| serde_json::json!({"x": p[0], "y": p[1], "z": p[2]});
    let identity = serde_json::json!({"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}});
    let mut bones = Vec::new();
    for (j, p) in parents.iter().enumerate() {
        if let (Some(p), Some(a)) = (p, f.joints_enu_m.get(j))
            && let Some(b) = f.joints_enu_m.get(*p)
        {
            bones.push(point(b));
            bones.push(point(a));
        }
    }
    let spheres: Vec<_> = f
        .joints_enu_m
        .iter()
        .map(|p| {
            serde_json::json!({
                "pose": {"position": point(p), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                "size": {"x": 0.06, "y": 0.06, "z": 0.06},
                "color": {"r": 1.0, "g": 0.85, "b": 0.2, "a": 1.0},
            })
        })
        .collect();
    serde_json::json!({
        "deletions": [],
        "entities": [{
            "timestamp": fox_time(Timestamp::from_nanos(f.stamp_ns)),
            "frame_id": WORLD_FRAME,
            "id": "person0",
            // Replaced by the next frame's update (same id); zero = until then.
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": false,
            "metadata": [],
            "arrows": [], "cubes": [], "cylinders": [], "triangles": [], "texts": [], "models": [],
            "spheres": spheres,
            "lines": [{
                "type": 2,
                "pose": identity,
                "thickness": 0.03,
                "scale_invariant": false,
                "points": bones,
                "color": {"r": 0.9, "g": 0.1, "b": 0.1, "a": 1.0},
                "colors": [],
                "indices": [],
            }],
        }],
    })
}

#[derive(Default)]
struct Channels {
    schemas: BTreeMap<String, u16>,
    channels: BTreeMap<String, (u16, u32)>,
}

impl Channels {
    fn write<W: Write + Seek, T: Serialize>(
        &mut self,
        w: &mut mcap::Writer<W>,
        topic: &str,
        schema: &Schema,
        stamp_ns: i64,
        body: &T,
    ) -> Result<(), mcap::McapError> {
        let schema_id = match self.schemas.get(schema.name.as_ref()) {
            Some(&s) => s,
            None => {
                let s = w.add_schema(&schema.name, schema.encoding, schema.data.as_bytes())?;
                self.schemas.insert(schema.name.to_string(), s);
                s
            }
        };
        let (channel_id, seq) = match self.channels.get_mut(topic) {
            Some(c) => c,
            None => {
                let c = w.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
                self.channels.entry(topic.to_string()).or_insert((c, 0))
            }
        };
        *seq += 1;
        let data = serde_json::to_vec(body).map_err(|e| mcap::McapError::Io(std::io::Error::other(e)))?;
        let t = stamp_ns.max(0) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: *channel_id,
                sequence: *seq,
                log_time: t,
                publish_time: t,
            },
            &data,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::offline::outputs::CameraOut;

    fn frame(k: usize, cost: f64) -> FrameOut {
        FrameOut {
            stamp_ns: 1_700_000_000_000_000_000 + k as i64 * 40_000_000,
            time_s: k as f64 * 0.04,
            root_translation_m: [0.0; 3],
            pose_axis_angle: vec![[0.0; 3]; 3],
            shape: vec![],
            joints_enu_m: vec![[k as f64, 0.0, 1.0], [k as f64, 0.1, 0.5], [k as f64, 0.0, 1.5]],
            cameras: vec![CameraOut {
                camera: 1,
                mav: 2,
                image_stamp_ns: 0,
                position_enu_m: [5.0, 0.0, 8.0],
                orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
                correction_translation_m: [0.0; 3],
                correction_rotation_rad: [0.0; 3],
            }],
            keypoints: 10,
            informative_views: 1,
            low_confidence: false,
            cost,
        }
    }

    #[test]
    fn the_result_reads_back_with_every_fitted_frame_and_the_bones() {
        let frames = vec![frame(0, 1.0), frame(1, f64::INFINITY), frame(2, 2.0)];
        let parents = [None, Some(0), Some(0)];
        let k = Intrinsics::from_hfov(640, 480, 1.2);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("result.mcap");
        // A recording with three images, two of them views of the fit.
        let rec = dir.path().join("s_mav2.mcap");
        let jpeg_at = |i: i64| format!("jpeg bytes {i}").into_bytes();
        {
            let mut w = mcap::Writer::new(BufWriter::new(std::fs::File::create(&rec).unwrap())).unwrap();
            let s = w.add_schema("foxglove.CompressedImage", "jsonschema", b"{}").unwrap();
            let c = w
                .add_channel(s, super::super::channels::topics::IMAGE, "json", &BTreeMap::new())
                .unwrap();
            for i in 0..3i64 {
                let t = 1_000_000_000 + i * 100_000_000;
                let body = compressed_image(Timestamp::from_nanos(t), "mav2_cam0", &jpeg_at(i));
                let header = mcap::records::MessageHeader {
                    channel_id: c,
                    sequence: i as u32,
                    log_time: t as u64,
                    publish_time: t as u64,
                };
                w.write_to_known_channel(&header, &serde_json::to_vec(&body).unwrap())
                    .unwrap();
            }
            w.finish().unwrap();
        }
        let images = [ImageSource {
            camera: 1,
            mav: 2,
            file: rec,
            stamps: [0i64, 2]
                .iter()
                .map(|i| Timestamp::from_nanos(1_000_000_000 + i * 100_000_000))
                .collect(),
        }];
        let stats = write_result_mcap(&path, &frames, &parents, &[k, k], &images, &TimeRange::ALL).unwrap();
        assert_eq!(
            stats,
            ResultMcapStats {
                skeleton_messages: 2,
                transform_messages: 2,
                calibration_messages: 1,
                image_messages: 2,
                skipped: vec![],
            }
        );
        let bytes = std::fs::read(&path).unwrap();
        let mut by_topic: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            by_topic
                .entry(m.channel.topic.clone())
                .or_default()
                .push(serde_json::from_slice(&m.data).unwrap());
            if m.channel.topic == SKELETON_TOPIC {
                assert_eq!(m.channel.schema.as_ref().unwrap().name, "foxglove.SceneUpdate");
            }
        }
        let skel = &by_topic[SKELETON_TOPIC];
        assert_eq!(skel.len(), 2, "the non-finite frame is left out");
        let e = &skel[1]["entities"][0];
        assert_eq!(e["frame_id"], WORLD_FRAME);
        let pts = e["lines"][0]["points"].as_array().unwrap();
        assert_eq!(pts.len(), 4, "two bones, two points each");
        assert_eq!(pts[1]["z"], 0.5);
        assert_eq!(pts[0]["x"], 2.0, "frame 2's joints");
        assert_eq!(e["spheres"].as_array().unwrap().len(), 3);
        let tf = &by_topic[TF_TOPIC][0]["transforms"][0];
        assert_eq!(tf["child_frame_id"], "mav2_camera1_refined");
        assert_eq!(tf["translation"]["z"], 8.0);
        let cal = &by_topic["/fit/camera1/calibration"][0];
        assert_eq!(cal["frame_id"], "mav2_camera1_refined");
        assert_eq!(cal["width"], 640);
        let imgs = &by_topic["/fit/camera1/image"];
        assert_eq!(imgs.len(), 2, "only the fit's views");
        assert_eq!(imgs[1]["frame_id"], "mav2_camera1_refined", "in the refined frame");
        let want =
            serde_json::to_value(compressed_image(Timestamp::from_nanos(1_200_000_000), "x", &jpeg_at(2))).unwrap();
        assert_eq!(imgs[1]["data"], want["data"], "the JPEG copied unchanged");
        assert_eq!(imgs[1]["timestamp"], want["timestamp"]);
    }
}
