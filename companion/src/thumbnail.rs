//! Camera thumbnails for the operator: about 2 Hz, a small JPEG (≤ 240 px wide) with the
//! newest detections' ROI and boxes, published on `mav<N>/thumbnail`.
//!
//! Off the control path: the daemon's frame loop only asks the rate gate (a comparison) and,
//! twice a second, hands a frame over with `try_send`; scaling and encoding run on a
//! blocking thread, and a busy encoder means a skipped thumbnail, never a delayed frame.

use std::sync::{Arc, Mutex};

use aircap_protocol::keys::{FleetKeys, Topic};
use aircap_protocol::{ImageEncoding, MavId, PersonDetections, Thumbnail, Timestamp};
use aircap_transport::{TypedPublisher, TypedSubscriber};
use tokio::sync::mpsc;

use crate::camera::CapturedFrame;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThumbnailOptions {
    pub period_s: f64,
    pub max_width_px: u32,
    pub jpeg_quality: u8,
}

impl Default for ThumbnailOptions {
    fn default() -> Self {
        ThumbnailOptions {
            period_s: 0.5,
            max_width_px: 240,
            jpeg_quality: 60,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ThumbnailError {
    #[error("frame {seq}: {reason}")]
    Decode { seq: u64, reason: String },
    #[error("frame {seq}: JPEG encoding failed: {reason}")]
    Encode { seq: u64, reason: String },
}

/// Decides which frames become thumbnails, by capture time (pure).
#[derive(Debug, Clone)]
pub struct ThumbnailGate {
    period_s: f64,
    last: Option<Timestamp>,
}

impl ThumbnailGate {
    pub fn new(period_s: f64) -> Self {
        ThumbnailGate {
            period_s: period_s.max(0.0),
            last: None,
        }
    }

    /// Whether a frame captured at `stamp` is due (and if so, counts it as taken).
    pub fn due(&mut self, stamp: Timestamp) -> bool {
        // A stamp earlier than the last one (a source restart) is due too.
        let due = self
            .last
            .is_none_or(|l| stamp.seconds_since(l) >= self.period_s || stamp < l);
        if due {
            self.last = Some(stamp);
        }
        due
    }
}

/// Scale a frame down to at most `max_width_px` and encode it with the detections (pure).
pub fn make_thumbnail(
    mav: MavId,
    f: &CapturedFrame,
    detections: Option<&PersonDetections>,
    o: &ThumbnailOptions,
) -> Result<Thumbnail, ThumbnailError> {
    let bad = |reason: String| ThumbnailError::Decode { seq: f.seq, reason };
    let rgb: image::RgbImage = match f.encoding {
        ImageEncoding::Rgb8 => image::RgbImage::from_raw(f.width_px, f.height_px, f.data.clone()).ok_or_else(|| {
            bad(format!(
                "RGB8 buffer of {} bytes does not match {}×{}",
                f.data.len(),
                f.width_px,
                f.height_px
            ))
        })?,
        ImageEncoding::Jpeg => image::load_from_memory_with_format(&f.data, image::ImageFormat::Jpeg)
            .map_err(|e| bad(format!("JPEG: {e}")))?
            .to_rgb8(),
    };
    let (w, h) = (rgb.width().max(1), rgb.height().max(1));
    let tw = w.min(o.max_width_px.max(16));
    let th = ((h as u64 * tw as u64) / w as u64).max(1) as u32;
    let small = if tw == w {
        rgb
    } else {
        image::imageops::resize(&rgb, tw, th, image::imageops::FilterType::Triangle)
    };
    let mut jpeg = Vec::with_capacity((tw * th) as usize / 4);
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, o.jpeg_quality.clamp(1, 100))
        .encode(small.as_raw(), tw, th, image::ExtendedColorType::Rgb8)
        .map_err(|e| ThumbnailError::Encode {
            seq: f.seq,
            reason: e.to_string(),
        })?;
    // Boxes refer to the detector's image; scale them to this frame's size if they differ.
    let (roi, boxes, det_stamp) = match detections {
        Some(d) => {
            let (sx, sy) = (
                w as f64 / d.image_width_px.max(1) as f64,
                h as f64 / d.image_height_px.max(1) as f64,
            );
            let scale = |r: &aircap_protocol::PixelRect| aircap_protocol::PixelRect {
                x_min_px: r.x_min_px * sx,
                y_min_px: r.y_min_px * sy,
                x_max_px: r.x_max_px * sx,
                y_max_px: r.y_max_px * sy,
            };
            let boxes = d
                .detections
                .iter()
                .map(|b| aircap_protocol::BoxDetection {
                    rect: scale(&b.rect),
                    ..*b
                })
                .collect();
            (Some(scale(&d.roi)), boxes, Some(d.image_stamp))
        }
        None => (None, vec![], None),
    };
    Ok(Thumbnail {
        mav,
        stamp: f.stamp,
        seq: f.seq,
        source_width_px: w,
        source_height_px: h,
        width_px: tw,
        height_px: th,
        jpeg,
        roi,
        detections: boxes,
        detections_stamp: det_stamp,
    })
}

/// The daemon's handle: offer every frame; due ones are copied to the thumbnail task.
pub struct ThumbnailTap {
    gate: ThumbnailGate,
    tx: mpsc::Sender<CapturedFrame>,
}

impl ThumbnailTap {
    pub fn offer(&mut self, f: &CapturedFrame) {
        if self.gate.due(f.stamp) {
            // Full: the encoder is still busy with the previous one; skip this thumbnail.
            let _ = self.tx.try_send(f.clone());
        }
    }
}

/// Start the thumbnail task (its own detections subscriber and publisher).
pub async fn spawn(
    session: &zenoh::Session,
    keys: &FleetKeys,
    mav: MavId,
    options: ThumbnailOptions,
) -> anyhow::Result<ThumbnailTap> {
    let publisher = TypedPublisher::<Thumbnail>::new(session, keys.mav(mav, Topic::Thumbnail)).await?;
    let mut dets =
        TypedSubscriber::<PersonDetections>::with_capacity(session, keys.mav(mav, Topic::Detections), 4).await?;
    let latest: Arc<Mutex<Option<PersonDetections>>> = Arc::new(Mutex::new(None));
    let l = latest.clone();
    tokio::spawn(async move {
        while let Some(r) = dets.recv().await {
            if let Ok(mut g) = l.lock() {
                *g = Some(r.msg);
            }
        }
    });
    let (tx, mut rx) = mpsc::channel::<CapturedFrame>(1);
    tokio::spawn(async move {
        let mut errors = 0u64;
        while let Some(f) = rx.recv().await {
            let d = latest.lock().ok().and_then(|g| g.clone());
            let made = tokio::task::spawn_blocking(move || make_thumbnail(mav, &f, d.as_ref(), &options)).await;
            match made {
                Ok(Ok(t)) => {
                    if let Err(e) = publisher.put(&t).await {
                        tracing::debug!(%e, "thumbnail not published");
                    }
                }
                Ok(Err(e)) => {
                    errors += 1;
                    if errors <= 5 || errors.is_multiple_of(100) {
                        tracing::warn!(errors, "thumbnail skipped: {e}");
                    }
                }
                Err(e) => tracing::warn!("thumbnail task: {e}"),
            }
        }
    });
    Ok(ThumbnailTap {
        gate: ThumbnailGate::new(options.period_s),
        tx,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::frames::{Quat, WirePose};
    use aircap_protocol::{BoxDetection, PixelRect};

    fn frame(w: u32, h: u32) -> CapturedFrame {
        let mut data = vec![0u8; (w * h * 3) as usize];
        for (i, p) in data.chunks_mut(3).enumerate() {
            p[0] = (i % 251) as u8;
            p[1] = 128;
        }
        CapturedFrame {
            stamp: Timestamp::from_secs_f64(1.0),
            seq: 7,
            width_px: w,
            height_px: h,
            encoding: ImageEncoding::Rgb8,
            data,
            truth: None,
        }
    }

    #[test]
    fn gate_passes_one_frame_per_period() {
        let mut g = ThumbnailGate::new(0.5);
        let taken: Vec<bool> = (0..30)
            .map(|i| g.due(Timestamp::from_secs_f64(i as f64 / 30.0)))
            .collect();
        assert_eq!(
            taken.iter().filter(|t| **t).count(),
            2,
            "0 s and 0.5 s of one second at 30 fps"
        );
        assert!(
            g.due(Timestamp::from_secs_f64(0.1)),
            "a restarted source is not starved"
        );
    }

    #[test]
    fn thumbnails_are_small_valid_jpegs_with_scaled_boxes() {
        let f = frame(640, 480);
        let d = PersonDetections {
            mav: MavId(2),
            image_stamp: Timestamp::from_secs_f64(0.9),
            image_seq: 6,
            // Detector ran on a half-size image: boxes scale ×2 to this frame.
            image_width_px: 320,
            image_height_px: 240,
            roi: PixelRect {
                x_min_px: 10.0,
                y_min_px: 20.0,
                x_max_px: 110.0,
                y_max_px: 220.0,
            },
            detections: vec![BoxDetection {
                rect: PixelRect {
                    x_min_px: 50.0,
                    y_min_px: 60.0,
                    x_max_px: 80.0,
                    y_max_px: 140.0,
                },
                score: 0.9,
                corner_var_px2: [1.0; 4],
            }],
            camera_pose: WirePose {
                position_enu_m: [0.0; 3],
                orientation: Quat::IDENTITY,
            },
            detector: "test".into(),
        };
        let t = make_thumbnail(MavId(2), &f, Some(&d), &ThumbnailOptions::default()).unwrap();
        assert_eq!((t.width_px, t.height_px), (240, 180));
        assert_eq!((t.source_width_px, t.source_height_px), (640, 480));
        assert!(t.jpeg.len() < 20_000, "{} bytes", t.jpeg.len());
        assert_eq!(t.roi.unwrap().x_max_px, 220.0);
        assert_eq!(t.detections[0].rect.y_max_px, 280.0);
        assert_eq!(t.detections_stamp, Some(d.image_stamp));
        let img = image::load_from_memory(&t.jpeg).unwrap();
        assert_eq!((img.width(), img.height()), (240, 180));
        let bytes = aircap_protocol::encode(&t).unwrap();
        assert_eq!(aircap_protocol::decode::<Thumbnail>(&bytes).unwrap(), t);
    }

    #[test]
    fn a_bad_frame_is_a_named_error() {
        let mut f = frame(64, 48);
        f.data.truncate(10);
        let e = make_thumbnail(MavId(1), &f, None, &ThumbnailOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("frame 7") && e.to_string().contains("64×48"),
            "{e}"
        );
    }
}
