//! 2D keypoints cached per frame and detector, so a re-run (another range, other fit
//! settings) skips the keypoint model: one JSON file per MAV and detector in the cache folder
//! (default `<session>/cache/`). An entry is keyed by the image's time and the crop box
//! (rounded to 0.1 px): a changed ROI is a miss, never a stale hit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use aircap_protocol::{MavId, PixelRect, Timestamp};
use serde::{Deserialize, Serialize};

use super::error::OfflineError;

/// One image's keypoints from one detector: `[x_px, y_px, confidence]` per keypoint in the
/// detector's layout; empty when the model found nobody.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CachedKeypoints {
    pub person_box: [f64; 4],
    pub keypoints: Vec<[f64; 3]>,
    pub presence: f64,
}

#[derive(Debug, Default, Serialize, Deserialize)]
struct CacheFile {
    detector: String,
    layout: String,
    entries: BTreeMap<String, CachedKeypoints>,
}

pub struct KeypointCache {
    path: PathBuf,
    file: CacheFile,
    dirty: bool,
    pub hits: usize,
    pub misses: usize,
}

fn key(stamp: Timestamp, b: &PixelRect) -> String {
    let r = |v: f64| (v * 10.0).round() as i64;
    format!(
        "{}:{}:{}:{}:{}",
        stamp.as_nanos(),
        r(b.x_min_px),
        r(b.y_min_px),
        r(b.x_max_px),
        r(b.y_max_px)
    )
}

impl KeypointCache {
    /// Opens (or starts) the cache of `detector` for `mav`. An unreadable cache file is
    /// ignored with a warning and rebuilt, never trusted.
    pub fn open(dir: &Path, mav: MavId, detector: &str, layout: &str) -> Self {
        let path = dir.join(format!("keypoints-{detector}-mav{}.json", mav.0));
        let file = std::fs::read(&path)
            .ok()
            .and_then(|b| match serde_json::from_slice::<CacheFile>(&b) {
                Ok(f) if f.detector == detector && f.layout == layout => Some(f),
                Ok(_) => None,
                Err(e) => {
                    tracing::warn!(path = %path.display(), %e, "keypoint cache unreadable; rebuilt");
                    None
                }
            })
            .unwrap_or_else(|| CacheFile {
                detector: detector.to_string(),
                layout: layout.to_string(),
                entries: BTreeMap::new(),
            });
        KeypointCache {
            path,
            file,
            dirty: false,
            hits: 0,
            misses: 0,
        }
    }

    pub fn get(&mut self, stamp: Timestamp, b: &PixelRect) -> Option<CachedKeypoints> {
        let hit = self.file.entries.get(&key(stamp, b)).cloned();
        match hit {
            Some(_) => self.hits += 1,
            None => self.misses += 1,
        }
        hit
    }

    pub fn put(&mut self, stamp: Timestamp, b: &PixelRect, k: CachedKeypoints) {
        self.file.entries.insert(key(stamp, b), k);
        self.dirty = true;
    }

    /// Writes the file if anything was added (atomically: temp file, then rename).
    pub fn save(&mut self) -> Result<(), OfflineError> {
        if !self.dirty {
            return Ok(());
        }
        if let Some(d) = self.path.parent() {
            std::fs::create_dir_all(d).map_err(|e| OfflineError::output(d, e))?;
        }
        let tmp = self.path.with_extension("json.tmp");
        let bytes = serde_json::to_vec(&self.file).map_err(|e| OfflineError::output(&self.path, e))?;
        std::fs::write(&tmp, bytes).map_err(|e| OfflineError::output(&tmp, e))?;
        std::fs::rename(&tmp, &self.path).map_err(|e| OfflineError::output(&self.path, e))?;
        self.dirty = false;
        Ok(())
    }
}
