//! Weights and scales of the objective (defaults follow the original code where it has them).

use super::keypoint_offsets::DetectorOffsets;
use super::observation::PoseAccuracy;

/// Form of the camera-extrinsic prior.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraPriorModel {
    /// The original code's: a bounded Geman–McClure term on the norm of each correction, fixed
    /// weights (`weight_camera_*`, `sigma_camera_*`). Kept to reproduce the old behaviour.
    GemanMcClure,
    /// A Gaussian (quadratic) prior per camera from its reported accuracy (`View::accuracy`, else
    /// `default_camera_accuracy`), in the reprojection term's units (see `keypoint_noise_px`) and
    /// grown with the camera's keypoint count beyond `camera_prior_reference_keypoints`.
    Gaussian,
}

/// Parameters of the per-frame objective and the solvers.
#[derive(Debug, Clone, PartialEq)]
pub struct FitConfig {
    /// Geman–McClure scale of the reprojection term, pixels (paper σ₁ = 40 px).
    pub sigma_2d_px: f64,
    /// Weight of the reprojection term (code: 10).
    pub weight_2d: f64,
    /// Keypoints below this confidence are ignored.
    pub min_confidence: f64,
    /// Camera-extrinsic prior: weights and Geman–McClure scales on the norm of the rotation
    /// (rad) and translation (m) corrections (code: weights 10, σ₂ = 1).
    pub weight_camera_rotation: f64,
    pub sigma_camera_rotation_rad: f64,
    pub weight_camera_translation: f64,
    pub sigma_camera_translation_m: f64,
    /// Whether camera extrinsics are refined at all (false: logged poses are trusted).
    pub refine_cameras: bool,
    /// Pose prior weight (multiplies the prior's own normalised residuals).
    pub weight_pose: f64,
    /// Joint-limit hinge weight.
    pub weight_joint_limits: f64,
    /// Shape prior weight on ‖β‖² (code: 0.1).
    pub weight_shape: f64,
    /// Whether β is estimated (false: held at the state's value).
    pub estimate_shape: bool,
    /// A view needs this many usable keypoints to count as informative.
    pub min_keypoints_per_view: usize,
    /// Levenberg–Marquardt iterations per frame (first frame / later frames).
    pub lm_iterations_first: usize,
    pub lm_iterations: usize,
    /// LM stops when a step lowers the cost by less than this fraction.
    pub lm_relative_tolerance: f64,
    /// Temporal weights used when a frame is stabilised by its neighbours (sequence mode, or a
    /// weak view count in per-frame mode): per radian of joint rotation, per metre of root, per
    /// unit of camera correction, per frame.
    pub weight_temporal_pose: f64,
    pub weight_temporal_root: f64,
    pub weight_temporal_camera: f64,
    /// Per-frame mode: multiplier of `weight_temporal_camera` pulling each frame's camera
    /// corrections toward the previous frame's (GPS error is a slowly varying bias; without it the
    /// weakly observed common shift of cameras and body wanders from frame to frame).
    pub camera_continuity: f64,
    /// Height of the ground the person stands on (ENU up, metres; e.g. the take-off point's), or
    /// `None` when unknown: then no ground-contact term. It pins the vertical of the camera error
    /// the whole fleet shares, which the images cannot see.
    pub ground_height_enu_m: Option<f64>,
    /// Ground-contact weight λ (bounded cost when the lowest sole is far above the ground) and
    /// Geman–McClure scale σ (metres).
    pub weight_ground: f64,
    pub sigma_ground_m: f64,
    /// Which camera prior (see [`CameraPriorModel`]).
    pub camera_prior: CameraPriorModel,
    /// Accuracy assumed for a view that reports none (1-σ per axis).
    pub default_camera_accuracy: PoseAccuracy,
    /// Detector error the Gaussian camera prior is balanced against (pixels, 1-σ per coordinate):
    /// the prior of `(δ/σ)²` gets weight `weight_2d · noise² / sigma_2d²`, the same units as the
    /// reprojection term near zero, i.e. a MAP estimate for that noise.
    pub keypoint_noise_px: f64,
    /// Detector errors are mostly systematic (the same bias in every detector, frame and
    /// keypoint set), so a camera's evidence does not grow with redundant keypoints: its prior is
    /// multiplied by `max(1, keypoints of the camera / this)`. 0 turns the growth off.
    pub camera_prior_reference_keypoints: f64,
    /// Gauge on the rig's scale: the mean distance of the refined cameras from their centroid is
    /// held at the logged rig's (the images cannot see a scale change of rig and body together;
    /// without it the scale follows the body model's landmark offsets). Off when `known_shape` or
    /// `known_height_m` is set: a body of known size shows the scale.
    pub rig_scale_gauge: bool,
    /// Weight of the rig-scale gauge per (relative scale change)².
    pub weight_rig_scale: f64,
    /// Sequence mode: the shared β's prior is counted once per frame (as in per-frame mode)
    /// instead of once against all frames' data.
    pub shape_prior_per_frame: bool,
    /// A known body shape (e.g. from a scan or a previous session): β is held at it.
    pub known_shape: Option<Vec<f64>>,
    /// A known standing height (rest mesh, head top to soles, metres): a prior on β (`height.rs`)
    /// with 1-σ `sigma_known_height_m` and weight `weight_known_height`; turns the scale gauge off.
    pub known_height_m: Option<f64>,
    pub sigma_known_height_m: f64,
    pub weight_known_height: f64,
    /// With a free β, mesh-regressed landmarks (nose, eyes, ears, toes, heels on models with
    /// regressors) follow the current β in the objective, with their β-Jacobian; false: their
    /// β = 0 offsets (the behaviour before issue 12). No effect on models without regressors.
    pub landmarks_follow_shape: bool,
    /// Per-detector keypoint offsets applied in the objective (`fit/keypoint_offsets.rs`): a 3D
    /// offset per keypoint in its carrier joint's frame; held in every frame's fit. Empty: the
    /// model's keypoints as they are.
    pub keypoint_offsets: Vec<DetectorOffsets>,
    /// Sequence mode estimates `keypoint_offsets` (shared by all frames; per-frame mode never
    /// does: one frame cannot tell them from its pose and cameras).
    pub estimate_keypoint_offsets: bool,
    /// 1-σ per axis of the offsets' zero-mean Gaussian prior (metres).
    pub sigma_keypoint_offset_m: f64,
}

impl FitConfig {
    /// The camera prior and gauges before issue 12 (bounded prior, no scale gauge, β prior once
    /// per sequence): what the regression tests compare against.
    pub fn legacy_camera_prior() -> Self {
        FitConfig {
            camera_prior: CameraPriorModel::GemanMcClure,
            rig_scale_gauge: false,
            shape_prior_per_frame: false,
            ..Default::default()
        }
    }
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            sigma_2d_px: 40.0,
            weight_2d: 10.0,
            min_confidence: 0.05,
            weight_camera_rotation: 10.0,
            sigma_camera_rotation_rad: 0.1,
            weight_camera_translation: 10.0,
            sigma_camera_translation_m: 1.0,
            refine_cameras: true,
            weight_pose: 0.2,
            weight_joint_limits: 100.0,
            weight_shape: 0.1,
            estimate_shape: true,
            min_keypoints_per_view: 6,
            lm_iterations_first: 60,
            lm_iterations: 15,
            lm_relative_tolerance: super::lm::DEFAULT_RELATIVE_TOLERANCE,
            weight_temporal_pose: 20.0,
            weight_temporal_root: 200.0,
            weight_temporal_camera: 200.0,
            camera_continuity: 0.1,
            ground_height_enu_m: None,
            weight_ground: 50.0,
            sigma_ground_m: 0.1,
            camera_prior: CameraPriorModel::Gaussian,
            default_camera_accuracy: PoseAccuracy {
                position_sigma_m: 0.3,
                rotation_sigma_rad: 0.02,
            },
            keypoint_noise_px: 4.0,
            camera_prior_reference_keypoints: 17.0,
            rig_scale_gauge: true,
            weight_rig_scale: 1e7,
            shape_prior_per_frame: true,
            known_shape: None,
            known_height_m: None,
            sigma_known_height_m: 0.01,
            weight_known_height: 10.0,
            landmarks_follow_shape: true,
            keypoint_offsets: Vec::new(),
            estimate_keypoint_offsets: false,
            sigma_keypoint_offset_m: 0.03,
        }
    }
}
