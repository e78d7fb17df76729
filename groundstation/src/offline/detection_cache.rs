//! The person detector's boxes cached per MAV and fit block (`<cache>/detections/
//! mav<N>-block<B>.json`), so a re-run — or every shard of a cluster job, which all need Step 2
//! over the whole session — runs the detector on each frame once. One file per block: shards
//! writing different blocks never touch the same file, and a file is written whole (temp file,
//! then rename) or not at all. A block file is used only when it holds exactly the block's
//! images of that recording and was made by the same detector; anything else is recomputed.

use std::path::{Path, PathBuf};

use aircap_protocol::{BoxDetection, MavId, PixelRect, Timestamp};
use serde::{Deserialize, Serialize};

use super::error::OfflineError;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlockDetections {
    pub detector: String,
    /// Image time (ns) → boxes, in time order; an image without a person has no boxes.
    pub images: Vec<(i64, Vec<BoxDetection>)>,
}

/// Boxes at f32 precision (the network's): a computed box and a cached one are the same bits.
pub fn at_f32(boxes: &[BoxDetection]) -> Vec<BoxDetection> {
    let q = |v: f64| v as f32 as f64;
    boxes
        .iter()
        .map(|b| BoxDetection {
            rect: PixelRect {
                x_min_px: q(b.rect.x_min_px),
                y_min_px: q(b.rect.y_min_px),
                x_max_px: q(b.rect.x_max_px),
                y_max_px: q(b.rect.y_max_px),
            },
            score: q(b.score),
            corner_var_px2: b.corner_var_px2.map(q),
        })
        .collect()
}

pub fn block_path(dir: &Path, mav: MavId, block: i64) -> PathBuf {
    dir.join("detections").join(format!("mav{}-block{block}.json", mav.0))
}

/// The cached boxes of `block`, if the file holds exactly `stamps` from `detector`.
pub fn load(
    dir: &Path,
    mav: MavId,
    block: i64,
    detector: &str,
    stamps: &[Timestamp],
) -> Option<Vec<Vec<BoxDetection>>> {
    let bytes = std::fs::read(block_path(dir, mav, block)).ok()?;
    let file: BlockDetections = serde_json::from_slice(&bytes).ok()?;
    if file.detector != detector
        || file.images.len() != stamps.len()
        || file.images.iter().zip(stamps).any(|((t, _), s)| *t != s.as_nanos())
    {
        return None;
    }
    Some(file.images.into_iter().map(|(_, b)| at_f32(&b)).collect())
}

pub fn save(dir: &Path, mav: MavId, block: i64, file: &BlockDetections) -> Result<(), OfflineError> {
    let path = block_path(dir, mav, block);
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| OfflineError::output(d, e))?;
    }
    let tmp = path.with_extension(format!("json.{}.tmp", std::process::id()));
    let bytes = serde_json::to_vec(file).map_err(|e| OfflineError::output(&path, e))?;
    std::fs::write(&tmp, bytes).map_err(|e| OfflineError::output(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| OfflineError::output(&path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxes(x: f64) -> Vec<BoxDetection> {
        at_f32(&[BoxDetection {
            rect: PixelRect {
                x_min_px: x + 0.123_456_789,
                y_min_px: 20.1,
                x_max_px: x + 40.7,
                y_max_px: 150.3,
            },
            score: 0.912_345_678,
            corner_var_px2: [4.1, 4.2, 4.3, 4.4],
        }])
    }

    #[test]
    fn a_block_comes_back_bit_for_bit_only_for_the_same_images_and_detector() {
        let dir = tempfile::tempdir().unwrap();
        let stamps = [Timestamp::from_millis(10), Timestamp::from_millis(40)];
        let file = BlockDetections {
            detector: "ssd".into(),
            images: vec![(stamps[0].as_nanos(), boxes(100.0)), (stamps[1].as_nanos(), Vec::new())],
        };
        save(dir.path(), MavId(1), 3, &file).unwrap();
        assert_eq!(
            load(dir.path(), MavId(1), 3, "ssd", &stamps),
            Some(vec![boxes(100.0), Vec::new()])
        );
        assert_eq!(
            load(dir.path(), MavId(1), 3, "other", &stamps),
            None,
            "another detector"
        );
        assert_eq!(load(dir.path(), MavId(1), 3, "ssd", &stamps[..1]), None, "other images");
        assert_eq!(load(dir.path(), MavId(2), 3, "ssd", &stamps), None, "another MAV");
        std::fs::write(block_path(dir.path(), MavId(1), 3), b"{trunc").unwrap();
        assert_eq!(
            load(dir.path(), MavId(1), 3, "ssd", &stamps),
            None,
            "a damaged file is recomputed"
        );
    }
}
