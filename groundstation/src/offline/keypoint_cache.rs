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

impl CachedKeypoints {
    /// The keypoints at f32 precision (what the networks give; 6e-5 px at 640 px). A computed
    /// crop and a cached one — whose JSON text may come back one f64 ulp off — are then the
    /// same bits, so a re-run or a shard reading the cache fits exactly what a fresh run fits.
    pub fn at_f32(&self) -> CachedKeypoints {
        let q = |v: f64| v as f32 as f64;
        CachedKeypoints {
            person_box: self.person_box,
            keypoints: self.keypoints.iter().map(|k| [q(k[0]), q(k[1]), q(k[2])]).collect(),
            presence: q(self.presence),
        }
    }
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
        let hit = self.file.entries.get(&key(stamp, b)).map(CachedKeypoints::at_f32);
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
        // Another process (a neighbouring shard on a shared cache) may have saved since we
        // opened: keep its entries too (ours win on a clash: they are the same crop's).
        if let Some(theirs) = std::fs::read(&self.path)
            .ok()
            .and_then(|b| serde_json::from_slice::<CacheFile>(&b).ok())
            .filter(|f| f.detector == self.file.detector && f.layout == self.file.layout)
        {
            for (k, v) in theirs.entries {
                self.file.entries.entry(k).or_insert(v);
            }
        }
        let tmp = self.path.with_extension(format!("json.{}.tmp", std::process::id()));
        let bytes = serde_json::to_vec(&self.file).map_err(|e| OfflineError::output(&self.path, e))?;
        std::fs::write(&tmp, bytes).map_err(|e| OfflineError::output(&tmp, e))?;
        std::fs::rename(&tmp, &self.path).map_err(|e| OfflineError::output(&self.path, e))?;
        self.dirty = false;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x: f64) -> PixelRect {
        PixelRect {
            x_min_px: x,
            y_min_px: 10.0,
            x_max_px: x + 50.0,
            y_max_px: 130.0,
        }
    }

    fn entry(v: f64) -> CachedKeypoints {
        CachedKeypoints {
            person_box: [0.0; 4],
            keypoints: vec![[v, v * 1.7 + 0.123_456_789_123, 0.91]],
            presence: 0.87,
        }
        .at_f32()
    }

    #[test]
    fn two_processes_saving_one_cache_keep_both_and_values_come_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let mav = MavId(2);
        let (t1, t2) = (Timestamp::from_millis(100), Timestamp::from_millis(200));
        // Two shards open the cache before either saves.
        let mut a = KeypointCache::open(dir.path(), mav, "blazepose_full", "mediapipe33");
        let mut b = KeypointCache::open(dir.path(), mav, "blazepose_full", "mediapipe33");
        a.put(t1, &rect(1.0), entry(101.3));
        b.put(t2, &rect(2.0), entry(257.77));
        a.save().unwrap();
        b.save().unwrap();
        let mut c = KeypointCache::open(dir.path(), mav, "blazepose_full", "mediapipe33");
        assert_eq!(
            c.get(t1, &rect(1.0)),
            Some(entry(101.3)),
            "the first saver's entry survived"
        );
        assert_eq!(c.get(t2, &rect(2.0)), Some(entry(257.77)));
        // A moved crop is a miss, never a stale hit.
        assert_eq!(c.get(t1, &rect(1.5)), None);
        assert_eq!((c.hits, c.misses), (2, 1));
    }
}
