//! Configuration of the perception task (the `[perception]` table of the companion config).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use aircap_perception::cdt::CdtParams;
use aircap_perception::projection::PersonModel;
use aircap_perception::roi::RoiPolicy;
use aircap_perception::runtime::default_models_dir;
use aircap_perception::sim_detector::SimDetectorParams;

/// The default model description, relative to the model cache.
pub const DEFAULT_MODEL_DESCRIPTION: &str = "detectors/ssd_mobilenetv2_oidv4.toml";

/// Which detector runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DetectorChoice {
    /// The SSD/YOLO detector in ONNX Runtime; `model` is the description TOML, relative paths
    /// are relative to the models directory (`AIRCAP_MODELS_DIR`, default `models/cache` of the
    /// workspace the binary was built in).
    Onnx {
        model: PathBuf,
        #[serde(default = "default_threads")]
        threads: usize,
    },
    /// Ground-truth boxes with an error model (hil frames only).
    Sim {
        #[serde(default)]
        seed: u64,
        #[serde(default)]
        noise: SimDetectorParams,
    },
}

fn default_threads() -> usize {
    1
}

impl DetectorChoice {
    /// The real detector with the default model from the model cache.
    pub fn default_onnx() -> Self {
        DetectorChoice::Onnx {
            model: default_models_dir().join(DEFAULT_MODEL_DESCRIPTION),
            threads: default_threads(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {
    pub detector: DetectorChoice,
    /// Person boxes at or above this score are kept (the original: 0.3).
    pub score_threshold: f64,
    pub cdt: CdtParams,
    pub roi: RoiPolicy,
    pub person: PersonModel,
    /// The ROI is the tracked person's head–feet span widened by this many σ.
    pub roi_sigma_scale: f64,
    /// A teammate silent for this long leaves the team.
    pub team_silence_timeout_s: f64,
    /// Vehicle poses kept for interpolation at capture time.
    pub pose_history_s: f64,
    /// A frame newer than the newest pose by at most this is given that pose.
    pub max_pose_extrapolation_s: f64,
    /// Publish the camera calibration from here (off: the daemon already does).
    pub publish_calibration: bool,
}

impl Default for PerceptionConfig {
    /// The real ONNX detector when the default model is prepared, else the sim detector (which
    /// only works on hil frames; the task logs which one it runs).
    fn default() -> Self {
        let onnx = DetectorChoice::default_onnx();
        let detector = match &onnx {
            DetectorChoice::Onnx { model, .. } if model.is_file() => onnx,
            _ => DetectorChoice::Sim {
                seed: 0,
                noise: SimDetectorParams::default(),
            },
        };
        PerceptionConfig {
            detector,
            score_threshold: 0.3,
            cdt: CdtParams::default(),
            roi: RoiPolicy::default(),
            person: PersonModel::default(),
            roi_sigma_scale: 2.0,
            team_silence_timeout_s: 3.0,
            pose_history_s: 5.0,
            max_pose_extrapolation_s: 0.2,
            publish_calibration: false,
        }
    }
}
