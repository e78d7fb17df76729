//! A directory of JPEG/PNG images played back in file-name order at a fixed rate; each
//! frame is stamped with the wall-clock time it is emitted (a stand-in for capture).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::time::Duration;

use aircap_protocol::ImageEncoding;

use super::{CameraError, CameraSource, CameraTask, CapturedFrame, offer};
use crate::autopilot::link::wall_now;

pub struct ImageDirCamera {
    pub dir: PathBuf,
    pub fps: f64,
    pub looped: bool,
}

/// The images in a directory, sorted by name.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>, CameraError> {
    let err = |reason: String| CameraError::Source {
        source_name: dir.display().to_string(),
        reason,
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| err(e.to_string()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| matches!(x.to_ascii_lowercase().as_str(), "jpg" | "jpeg" | "png"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(err("no .jpg/.jpeg/.png files".into()));
    }
    Ok(files)
}

/// Load one file: JPEG passes through (already what we record); PNG is decoded to RGB8.
pub fn load_image(path: &Path) -> Result<(u32, u32, ImageEncoding, Vec<u8>), CameraError> {
    let err = |reason: String| CameraError::Source {
        source_name: path.display().to_string(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
    let is_jpeg = path
        .extension()
        .and_then(|x| x.to_str())
        .is_some_and(|x| x.eq_ignore_ascii_case("jpg") || x.eq_ignore_ascii_case("jpeg"));
    if is_jpeg {
        let (w, h) = image::ImageReader::new(std::io::Cursor::new(&bytes))
            .with_guessed_format()
            .map_err(|e| err(e.to_string()))?
            .into_dimensions()
            .map_err(|e| err(e.to_string()))?;
        Ok((w, h, ImageEncoding::Jpeg, bytes))
    } else {
        let img = image::load_from_memory(&bytes)
            .map_err(|e| err(e.to_string()))?
            .to_rgb8();
        Ok((img.width(), img.height(), ImageEncoding::Rgb8, img.into_raw()))
    }
}

impl CameraSource for ImageDirCamera {
    fn name(&self) -> String {
        format!("image_dir:{}", self.dir.display())
    }

    fn run(self: Box<Self>, tx: tokio::sync::mpsc::Sender<CapturedFrame>, dropped: Arc<AtomicU64>) -> CameraTask {
        Box::pin(async move {
            let files = list_images(&self.dir)?;
            let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / self.fps));
            let mut seq = 0u64;
            loop {
                for f in &files {
                    tick.tick().await;
                    let path = f.clone();
                    let loaded = tokio::task::spawn_blocking(move || load_image(&path))
                        .await
                        .map_err(|e| CameraError::Source {
                            source_name: f.display().to_string(),
                            reason: e.to_string(),
                        })?;
                    let (w, h, encoding, data) = match loaded {
                        Ok(x) => x,
                        Err(e) => {
                            tracing::warn!(%e, "skipping unreadable image");
                            continue;
                        }
                    };
                    let frame = CapturedFrame {
                        stamp: wall_now(),
                        seq,
                        width_px: w,
                        height_px: h,
                        encoding,
                        data,
                        truth: None,
                    };
                    seq += 1;
                    if !offer(&tx, frame, &dropped) {
                        return Ok(());
                    }
                }
                if !self.looped {
                    return Ok(());
                }
            }
        })
    }
}
