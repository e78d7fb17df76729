//! Where the prepared models are: `models/cache/` (or `AIRCAP_MODELS_DIR`), checked for the
//! preparation's `manifest.json`, which the preparation removes when a verification fails.

use std::path::{Path, PathBuf};

use aircap_perception::runtime::{default_models_dir, ort_library_path};

use super::error::KeypointError;

pub const SSD_DESCRIPTION: &str = "detectors/ssd_mobilenetv2_oidv4.toml";
pub const POSE_DETECTOR_DESCRIPTION: &str = "detectors/blazepose_detector.toml";
pub const LANDMARK_DESCRIPTION: &str = "detectors/blazepose_landmark_full.toml";
pub const LANDMARK_LITE_DESCRIPTION: &str = "detectors/blazepose_landmark_lite.toml";
pub const LANDMARK_HEAVY_DESCRIPTION: &str = "detectors/blazepose_landmark_heavy.toml";
pub const MOVENET_DESCRIPTION: &str = "detectors/movenet_thunder.toml";

/// The files the keypoint pipeline needs. The BlazePose lite/heavy and MoveNet descriptions
/// are named here but only checked when loaded (a cache prepared before they were added still
/// serves BlazePose full).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelFiles {
    pub models_dir: PathBuf,
    pub ort_library: PathBuf,
    pub pose_detector: PathBuf,
    pub landmarks: PathBuf,
    pub ssd: PathBuf,
    pub landmarks_lite: PathBuf,
    pub landmarks_heavy: PathBuf,
    pub movenet: PathBuf,
}

impl ModelFiles {
    /// The files in a prepared models directory; an error naming the preparation script when
    /// the directory, its manifest or a description is missing.
    pub fn in_dir(models_dir: &Path) -> Result<Self, KeypointError> {
        let manifest = models_dir.join("manifest.json");
        if !manifest.is_file() {
            return Err(KeypointError::ModelsNotPrepared { path: manifest });
        }
        let files = ModelFiles {
            models_dir: models_dir.to_path_buf(),
            ort_library: ort_library_path(models_dir),
            pose_detector: models_dir.join(POSE_DETECTOR_DESCRIPTION),
            landmarks: models_dir.join(LANDMARK_DESCRIPTION),
            ssd: models_dir.join(SSD_DESCRIPTION),
            landmarks_lite: models_dir.join(LANDMARK_LITE_DESCRIPTION),
            landmarks_heavy: models_dir.join(LANDMARK_HEAVY_DESCRIPTION),
            movenet: models_dir.join(MOVENET_DESCRIPTION),
        };
        for p in [&files.pose_detector, &files.landmarks, &files.ssd, &files.ort_library] {
            if !p.is_file() {
                return Err(KeypointError::ModelsNotPrepared { path: p.clone() });
            }
        }
        Ok(files)
    }

    /// [`ModelFiles::in_dir`] of the default models directory (`AIRCAP_MODELS_DIR`, else the
    /// workspace's `models/cache`).
    pub fn default_location() -> Result<Self, KeypointError> {
        Self::in_dir(&default_models_dir())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_or_unverified_cache_names_the_preparation_script() {
        let dir = tempfile::tempdir().unwrap();
        let e = ModelFiles::in_dir(dir.path()).unwrap_err();
        assert!(
            e.to_string().contains("run scripts/prepare-models.sh") && e.to_string().contains("manifest.json"),
            "{e}"
        );
        std::fs::write(dir.path().join("manifest.json"), "{}").unwrap();
        let e = ModelFiles::in_dir(dir.path()).unwrap_err();
        assert!(e.to_string().contains("blazepose_detector.toml"), "{e}");
    }
}
