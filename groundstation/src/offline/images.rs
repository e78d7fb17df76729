//! The image pass: streams one MAV's images in a time range, decoding one JPEG at a time.

use std::ops::ControlFlow;
use std::path::Path;

use aircap_protocol::Timestamp;

use super::channels::{Record, decode, topics};
use super::error::OfflineError;
use super::mcap_stream::{Skipped, for_each_message};
use super::range::TimeRange;

/// One decoded image.
pub struct DecodedImage {
    pub stamp: Timestamp,
    pub width_px: u32,
    pub height_px: u32,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
}

/// Calls `visit` for every image of `path` whose capture time `wanted` accepts; images that
/// do not decode are reported in the returned list and skipped.
pub fn for_each_image(
    path: &Path,
    range: &TimeRange,
    wanted: impl FnMut(Timestamp) -> bool,
    mut visit: impl FnMut(DecodedImage),
) -> Result<Vec<Skipped>, OfflineError> {
    for_each_jpeg(
        path,
        range,
        wanted,
        |stamp, jpeg| match image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg) {
            Ok(img) => {
                let rgb = img.to_rgb8();
                visit(DecodedImage {
                    stamp,
                    width_px: rgb.width(),
                    height_px: rgb.height(),
                    rgb: rgb.into_raw(),
                });
                Ok(())
            }
            Err(e) => Err(format!("JPEG does not decode: {e}")),
        },
    )
}

/// The undecoded pass: `visit` gets every wanted image's log time and JPEG bytes and may
/// refuse one (its reason goes to the returned list).
pub fn for_each_jpeg(
    path: &Path,
    range: &TimeRange,
    mut wanted: impl FnMut(Timestamp) -> bool,
    mut visit: impl FnMut(Timestamp, &[u8]) -> Result<(), String>,
) -> Result<Vec<Skipped>, OfflineError> {
    let mut skipped = Vec::new();
    let end = for_each_message(path, |m| {
        if m.topic != topics::IMAGE || !range.contains(m.log_time) || !wanted(m.log_time) {
            return ControlFlow::Continue(());
        }
        let skip = |reason: String| Skipped {
            file: path.to_path_buf(),
            channel: Some(m.topic.clone()),
            time: Some(m.log_time),
            reason,
        };
        match decode(&m) {
            // The log time: the index pass keyed everything on it.
            Ok(Record::Image { jpeg, .. }) => {
                if let Err(reason) = visit(m.log_time, &jpeg) {
                    skipped.push(skip(reason));
                }
            }
            Ok(_) => {}
            Err(reason) => skipped.push(skip(reason)),
        }
        ControlFlow::Continue(())
    })?;
    // The damage (if any) was already reported by the index pass.
    let _ = end;
    Ok(skipped)
}
