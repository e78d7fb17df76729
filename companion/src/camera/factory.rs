//! The camera source a config asks for: the daemon's one call.

use aircap_protocol::MavId;
use aircap_protocol::keys::FleetKeys;

#[cfg(feature = "gstreamer")]
use super::gst::{GstCamera, GstSpec};
use super::hil::HilCamera;
use super::image_dir::ImageDirCamera;
use super::v4l2::{DeviceRequest, V4l2Camera};
use super::{CameraError, CameraSource};
use crate::config::{CameraConfig, CameraSourceConfig};

/// Build the configured source (`None` for `kind = "none"`). Nothing is opened yet: devices
/// and pipelines start in `CameraSource::run`, whose error names what failed.
pub fn source_from_config(
    camera: &CameraConfig,
    session: &zenoh::Session,
    keys: &FleetKeys,
    mav: MavId,
) -> Result<Option<Box<dyn CameraSource>>, CameraError> {
    let source: Box<dyn CameraSource> = match &camera.source {
        CameraSourceConfig::None => return Ok(None),
        CameraSourceConfig::Hil => Box::new(HilCamera {
            session: session.clone(),
            keys: keys.clone(),
            mav,
        }),
        CameraSourceConfig::ImageDir { path, fps, looped } => Box::new(ImageDirCamera {
            dir: path.clone(),
            fps: *fps,
            looped: *looped,
        }),
        CameraSourceConfig::V4l2 {
            device,
            width_px,
            height_px,
            fps,
            format,
            buffers,
        } => Box::new(V4l2Camera {
            device: device.clone(),
            request: DeviceRequest {
                width_px: *width_px,
                height_px: *height_px,
                fps: *fps,
                format: *format,
                buffer_count: *buffers,
            },
        }),
        #[cfg(feature = "gstreamer")]
        CameraSourceConfig::Gstreamer { pipeline } => Box::new(GstCamera {
            spec: GstSpec::Launch(pipeline.clone()),
            expected_size_px: Some(calibrated_size(camera)),
        }),
        #[cfg(feature = "gstreamer")]
        CameraSourceConfig::VideoFile { path, realtime } => Box::new(GstCamera {
            spec: GstSpec::VideoFile {
                path: path.clone(),
                realtime: *realtime,
            },
            expected_size_px: Some(calibrated_size(camera)),
        }),
        #[cfg(not(feature = "gstreamer"))]
        CameraSourceConfig::Gstreamer { .. } | CameraSourceConfig::VideoFile { .. } => {
            return Err(CameraError::Source {
                source_name: camera.name.clone(),
                reason: "gstreamer/video_file sources are not built into this binary (built without the `gstreamer` feature)"
                    .into(),
            });
        }
    };
    Ok(Some(source))
}

#[cfg(feature = "gstreamer")]
fn calibrated_size(camera: &CameraConfig) -> (u32, u32) {
    (camera.intrinsics.width_px, camera.intrinsics.height_px)
}
