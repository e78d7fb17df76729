//! The run folder's overlay videos: `overlay_mav<N>.gif`, one per camera — every fitted frame
//! of a window of the session (default 10 s around the middle of the fitted span) with the
//! fitted skeleton and the keypoints drawn over the camera's image, at the images' own
//! timing. An animated GIF plays in any browser, viewer and slide deck with no codec. A shell:
//! streams each MAV's images once, encodes frame by frame (memory: one image).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use aircap_body::BodyModel;
use aircap_protocol::Timestamp;
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};

use crate::fit::{FrameFit, FrameObservation};

use super::error::OfflineError;
use super::images::for_each_image;
use super::mcap_stream::Skipped;
use super::overlay_images::draw_fit;
use super::range::TimeRange;
use super::session::MavRecording;

/// Images wider than this are halved (GIF size; the skeleton stays visible).
const MAX_WIDTH_PX: u32 = 480;
/// NeuQuant speed (1 best … 30 fastest).
const GIF_SPEED: i32 = 20;

/// One written video.
#[derive(Debug, Clone, PartialEq)]
pub struct OverlayVideo {
    pub path: PathBuf,
    pub mav: u16,
    pub frames: usize,
    pub duration_s: f64,
}

/// The window of fitted frames a video shows: `length_s` around the middle of the fitted span
/// (all of it when shorter). Indices into `frames`, in time order.
pub fn video_frames(frames: &[FrameObservation], fitted: &[bool], length_s: f64) -> Vec<usize> {
    let good: Vec<usize> = (0..frames.len()).filter(|&i| fitted.get(i) == Some(&true)).collect();
    let (Some(&first), Some(&last)) = (good.first(), good.last()) else {
        return Vec::new();
    };
    if length_s.is_nan() || length_s <= 0.0 {
        return Vec::new();
    }
    let (t0, t1) = (frames[first].timestamp, frames[last].timestamp);
    let span_s = t1.seconds_since(t0);
    let start_s = ((span_s - length_s) / 2.0).max(0.0);
    good.into_iter()
        .filter(|&i| {
            let t = frames[i].timestamp.seconds_since(t0);
            t >= start_s && t <= start_s + length_s
        })
        .collect()
}

/// GIF frame delays from the images' times: each frame lasts until the next; the last as
/// long as the one before (10 ms resolution, at least 20 ms: players clamp shorter ones).
pub fn frame_delays_ms(stamps: &[Timestamp]) -> Vec<u32> {
    let mut out: Vec<u32> = stamps
        .windows(2)
        .map(|w| ((w[1].seconds_since(w[0]) * 100.0).round() as u32 * 10).max(20))
        .collect();
    if !stamps.is_empty() {
        out.push(out.last().copied().unwrap_or(100));
    }
    out
}

/// Writes one GIF per camera that has views in the window; returns them and what could not
/// be read.
pub fn write_overlay_videos(
    dir: &Path,
    model: &BodyModel,
    mavs: &[MavRecording],
    frames: &[FrameObservation],
    fits: &[FrameFit],
    length_s: f64,
    range: &TimeRange,
) -> Result<(Vec<OverlayVideo>, Vec<Skipped>), OfflineError> {
    let fitted: Vec<bool> = fits.iter().map(|f| f.cost.is_finite()).collect();
    let picked = video_frames(frames, &fitted, length_s);
    // Per camera: image time → (frame index, view index).
    let mut wanted: BTreeMap<usize, BTreeMap<Timestamp, (usize, usize)>> = BTreeMap::new();
    for &fi in &picked {
        for (vi, v) in frames[fi].views.iter().enumerate() {
            wanted.entry(v.camera).or_default().insert(v.timestamp, (fi, vi));
        }
    }
    let mut videos = Vec::new();
    let mut skipped = Vec::new();
    if wanted.is_empty() {
        return Ok((videos, skipped));
    }
    std::fs::create_dir_all(dir).map_err(|e| OfflineError::output(dir, e))?;
    for (camera, times) in &wanted {
        let Some(m) = mavs.get(*camera) else { continue };
        let path = dir.join(format!("overlay_mav{}.gif", m.mav.0));
        let stamps: Vec<Timestamp> = times.keys().copied().collect();
        let delays: BTreeMap<Timestamp, u32> = stamps.iter().copied().zip(frame_delays_ms(&stamps)).collect();
        let file = File::create(&path).map_err(|e| OfflineError::output(&path, e))?;
        let mut gif = GifEncoder::new_with_speed(BufWriter::new(file), GIF_SPEED);
        gif.set_repeat(Repeat::Infinite)
            .map_err(|e| OfflineError::output(&path, std::io::Error::other(e)))?;
        let mut failure: Option<std::io::Error> = None;
        let (mut written, mut shown_ms) = (0usize, 0u64);
        let s = for_each_image(
            &m.file,
            range,
            |t| times.contains_key(&t),
            |mut img| {
                if failure.is_some() {
                    return;
                }
                let Some(&(fi, vi)) = times.get(&img.stamp) else { return };
                draw_fit(&mut img, model, &frames[fi].views[vi], &fits[fi]);
                let Some(rgb) = image::RgbImage::from_raw(img.width_px, img.height_px, std::mem::take(&mut img.rgb))
                else {
                    failure = Some(std::io::Error::other("image size mismatch"));
                    return;
                };
                let rgb = if rgb.width() > MAX_WIDTH_PX {
                    image::imageops::resize(
                        &rgb,
                        rgb.width() / 2,
                        rgb.height() / 2,
                        image::imageops::FilterType::Triangle,
                    )
                } else {
                    rgb
                };
                let rgba: RgbaImage = image::DynamicImage::ImageRgb8(rgb).to_rgba8();
                let ms = delays.get(&img.stamp).copied().unwrap_or(100);
                let frame = Frame::from_parts(rgba, 0, 0, Delay::from_numer_denom_ms(ms, 1));
                match gif.encode_frame(frame) {
                    Ok(()) => {
                        written += 1;
                        shown_ms += u64::from(ms);
                    }
                    Err(e) => failure = Some(std::io::Error::other(e)),
                }
            },
        )?;
        drop(gif);
        if let Some(e) = failure {
            return Err(OfflineError::output(&path, e));
        }
        skipped.extend(s);
        if written == 0 {
            // Every image of the window failed to decode (listed in `skipped`): no empty GIF.
            let _ = std::fs::remove_file(&path);
            continue;
        }
        videos.push(OverlayVideo {
            path,
            mav: m.mav.0,
            frames: written,
            duration_s: shown_ms as f64 / 1000.0,
        });
    }
    Ok((videos, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_at(t_s: f64) -> FrameObservation {
        FrameObservation {
            timestamp: Timestamp::from_secs_f64(t_s),
            views: Vec::new(),
        }
    }

    #[test]
    fn the_window_is_centred_on_the_fitted_span_and_skips_unfitted_frames() {
        let frames: Vec<FrameObservation> = (0..=40).map(|i| frame_at(100.0 + i as f64 * 0.5)).collect();
        let mut fitted = vec![true; frames.len()];
        fitted[20] = false;
        // Fitted span 20 s; a 4 s window is 8..12 s → frames 16..=24 less the unfitted one.
        let w = video_frames(&frames, &fitted, 4.0);
        assert_eq!(w, vec![16, 17, 18, 19, 21, 22, 23, 24]);
        // Longer than the span: everything fitted.
        assert_eq!(video_frames(&frames, &fitted, 60.0).len(), 40);
        assert!(video_frames(&frames, &fitted, 0.0).is_empty());
        assert!(video_frames(&frames, &[false; 41], 4.0).is_empty());
    }

    #[test]
    fn delays_follow_the_image_times() {
        let t = |s: f64| Timestamp::from_secs_f64(s);
        assert_eq!(
            frame_delays_ms(&[t(1.0), t(1.033), t(1.1), t(1.105)]),
            vec![30, 70, 20, 20]
        );
        assert_eq!(frame_delays_ms(&[t(1.0)]), vec![100]);
        assert!(frame_delays_ms(&[]).is_empty());
    }
}
