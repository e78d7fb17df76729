//! Seeded synthetic multi-view data with ground truth, for tests and benchmarks: a person walking
//! (procedural clip) watched by cameras at 8 m altitude / 8 m horizontal distance, with pixel
//! noise, outlier keypoints, dropped views, unsynchronised shutters and GPS-drift-sized errors in
//! the logged camera poses.

use aircap_body::frames::enu_from_body_model;
use aircap_body::keypoints::{KeypointLayout, KeypointSource};
use aircap_body::{BodyModel, BodyPose, MotionClip, Playback, Shape};
use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraPose, Rot};
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::keypoint_offsets::{DetectorOffsets, apply_offsets};
use super::observation::{Detection, FrameObservation, Keypoint2d, PoseAccuracy, View};

#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticConfig {
    pub seed: u64,
    pub num_frames: usize,
    pub fps: f64,
    pub num_cameras: usize,
    pub altitude_m: f64,
    pub distance_m: f64,
    pub pixel_noise_px: f64,
    pub outlier_fraction: f64,
    /// Per-camera logged-pose error magnitudes (GPS drift): typical norm of translation / rotation.
    pub camera_translation_error_m: f64,
    pub camera_rotation_error_rad: f64,
    /// Probability that a camera's detections are missing in a frame.
    pub view_drop_probability: f64,
    /// Frames `[a, b)` in which only camera 0 sees the person.
    pub single_view_frames: Option<(usize, usize)>,
    /// Camera c's shutter lags camera 0's by `c · shutter_offset_s`.
    pub shutter_offset_s: f64,
    pub walk_speed_mps: f64,
    pub detectors: Vec<KeypointLayout>,
    /// Standard deviation of the true shape coefficients.
    pub shape_std: f64,
    /// The motion to film; `None`: the procedural walk at `walk_speed_mps`.
    pub motion: Option<MotionClip>,
    /// Detector bias: standard deviation (pixels, per coordinate) of a constant 2D offset per
    /// detector and keypoint, the same in every view and frame (a detector's systematic error).
    pub keypoint_bias_px: f64,
    /// The filmed person's landmark offsets (nose, eyes, ears, toes, … from their joint) are the
    /// model's times this factor: the body the detector sees is not the model's (1 = the model).
    pub landmark_offset_scale: f64,
    /// Detector keypoint definitions: standard deviation (metres, per axis) of a constant 3D
    /// offset per detector and keypoint in the frame of the joint that carries it, the same in
    /// every view and frame (a detector's "hip" is not the model's hip joint). 0: none.
    pub detector_offset_m: f64,
    /// Views carry the logged-pose accuracy (`View::accuracy`: the error magnitudes above per
    /// axis); false: `None`, the fit's default.
    pub report_camera_accuracy: bool,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            seed: 7,
            num_frames: 30,
            fps: 30.0,
            num_cameras: 3,
            altitude_m: 8.0,
            distance_m: 8.0,
            pixel_noise_px: 4.0,
            outlier_fraction: 0.03,
            camera_translation_error_m: 0.5,
            camera_rotation_error_rad: 2f64.to_radians(),
            view_drop_probability: 0.05,
            single_view_frames: None,
            shutter_offset_s: 0.011,
            walk_speed_mps: 1.2,
            detectors: vec![KeypointLayout::Halpe26, KeypointLayout::Body25],
            shape_std: 0.7,
            motion: None,
            keypoint_bias_px: 0.0,
            landmark_offset_scale: 1.0,
            detector_offset_m: 0.0,
            report_camera_accuracy: true,
        }
    }
}

/// Ground truth of one frame (at the frame's own time = camera 0's shutter).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTruth {
    /// The pose in the body-model frame (root = pelvis position in that frame).
    pub pose: BodyPose,
    pub joints_enu_m: Vec<Vector3<f64>>,
    /// True camera poses at each view's timestamp, by camera index.
    pub camera_poses: Vec<CameraPose>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticSequence {
    pub frames: Vec<FrameObservation>,
    pub truth: Vec<FrameTruth>,
    pub shape: Shape,
    /// The detectors' true keypoint offsets (`detector_offset_m`; empty when off), per detector.
    pub detector_offsets: Vec<DetectorOffsets>,
}

fn look_at(eye: &Vector3<f64>, target: &Vector3<f64>) -> Rot {
    // Optical z toward the target, optical x horizontal (right), y completing a right-handed frame.
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    Rot::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])))
}

/// Generates a sequence; deterministic for a given config.
pub fn generate(model: &BodyModel, cfg: &SyntheticConfig) -> SyntheticSequence {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let gauss = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
    let n = |rng: &mut ChaCha8Rng| gauss.sample(rng);
    let shape = Shape((0..model.num_shape()).map(|_| cfg.shape_std * n(&mut rng)).collect());
    let clip = cfg
        .motion
        .clone()
        .unwrap_or_else(|| MotionClip::procedural_walk(cfg.walk_speed_mps));
    let intr = Intrinsics::from_hfov(1920, 1080, 70f64.to_radians());
    let e = enu_from_body_model();
    // Per camera: bearing around the person and a constant + slowly drifting logged-pose error.
    let errs: Vec<(Vector3<f64>, Vector3<f64>, f64)> = (0..cfg.num_cameras)
        .map(|_| {
            let t =
                Vector3::new(n(&mut rng), n(&mut rng), n(&mut rng)) * (cfg.camera_translation_error_m / 3f64.sqrt());
            let r = Vector3::new(n(&mut rng), n(&mut rng), n(&mut rng)) * (cfg.camera_rotation_error_rad / 3f64.sqrt());
            (t, r, rng.random_range(0.0..std::f64::consts::TAU))
        })
        .collect();
    let heading = rng.random_range(0.0..std::f64::consts::TAU);
    let world_from_body = Rot::from_axis_angle(&Vector3::z_axis(), heading) * e;
    let origin = Vector3::new(3.0, -2.0, 0.0);
    // The clip's root height is not made for this body (shape, bent knees): lift it so that the
    // lowest mesh point over the first 2 s touches the ground (ENU z = 0), as a person's soles do.
    let lowest_y_m = (0..20)
        .map(|k| clip.sample(0.1 * k as f64, Playback::LoopAdvancing))
        .flat_map(|p| model.pose(&p, &shape).vertices_m)
        .map(|v| v.y)
        .fold(f64::INFINITY, f64::min);
    let lift_m = if lowest_y_m.is_finite() { -lowest_y_m } else { 0.0 };
    let body_at = |t_s: f64| -> BodyPose {
        let mut p = clip.sample(t_s, Playback::LoopAdvancing);
        p.root_translation_m.y += lift_m;
        p
    };
    let to_world = |p_body: &Vector3<f64>| origin + world_from_body * p_body;
    // The detected person's keypoints: the model's at the person's shape (mesh landmarks follow
    // β), with scaled landmark offsets.
    let sources: Vec<Vec<KeypointSource>> = cfg
        .detectors
        .iter()
        .map(|layout| {
            model
                .keypoint_sources_at(*layout, &shape)
                .into_iter()
                .map(|src| match src {
                    KeypointSource::Landmark { joint, offset_m } => KeypointSource::Landmark {
                        joint,
                        offset_m: offset_m * cfg.landmark_offset_scale,
                    },
                    j => j,
                })
                .collect()
        })
        .collect();
    // Detector keypoint definitions (3D offsets in the carrier joint's frame), from their own
    // stream; none at all when off, so the default data are unchanged.
    let detector_offsets: Vec<DetectorOffsets> = if cfg.detector_offset_m > 0.0 {
        let mut offset_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x0ff5_e7d3);
        cfg.detectors
            .iter()
            .map(|&layout| DetectorOffsets {
                layout,
                offsets_m: (0..layout.len())
                    .map(|_| {
                        Vector3::new(n(&mut offset_rng), n(&mut offset_rng), n(&mut offset_rng)) * cfg.detector_offset_m
                    })
                    .collect(),
            })
            .collect()
    } else {
        Vec::new()
    };
    let sources: Vec<Vec<KeypointSource>> = cfg
        .detectors
        .iter()
        .zip(sources)
        .map(|(&layout, srcs)| apply_offsets(layout, srcs, &detector_offsets))
        .collect();
    // Detector bias, from its own stream so that the other draws do not change with it.
    let mut bias_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x00b1_a5ed);
    let biases: Vec<Vec<Vector2<f64>>> = sources
        .iter()
        .map(|srcs| {
            srcs.iter()
                .map(|_| Vector2::new(n(&mut bias_rng), n(&mut bias_rng)) * cfg.keypoint_bias_px)
                .collect()
        })
        .collect();
    let accuracy = cfg.report_camera_accuracy.then(|| PoseAccuracy {
        position_sigma_m: (cfg.camera_translation_error_m / 3f64.sqrt()).max(1e-3),
        rotation_sigma_rad: (cfg.camera_rotation_error_rad / 3f64.sqrt()).max(1e-4),
    });
    let mut frames = Vec::with_capacity(cfg.num_frames);
    let mut truth = Vec::with_capacity(cfg.num_frames);
    for f in 0..cfg.num_frames {
        let t0 = f as f64 / cfg.fps;
        let mut views = Vec::new();
        let mut true_poses = Vec::new();
        for (c, &(et, er, phase)) in errs.iter().enumerate() {
            let tc = t0 + c as f64 * cfg.shutter_offset_s;
            let pose_c = body_at(tc);
            let pelvis = to_world(&pose_c.root_translation_m);
            let bearing = std::f64::consts::TAU * c as f64 / cfg.num_cameras as f64 + 0.3;
            let eye = Vector3::new(
                pelvis.x + cfg.distance_m * bearing.cos(),
                pelvis.y + cfg.distance_m * bearing.sin(),
                cfg.altitude_m,
            );
            let true_pose = CameraPose {
                position_enu_m: eye,
                enu_from_optical: look_at(&eye, &pelvis),
            };
            true_poses.push(true_pose);
            // GPS drift: mostly a bias, plus a slow 10 % wander.
            let wander = 1.0 + 0.1 * (0.5 * tc + phase).sin();
            let logged = CameraPose {
                position_enu_m: eye + et * wander,
                enu_from_optical: Rot::from_scaled_axis(er * wander) * true_pose.enu_from_optical,
            };
            let only_cam0 = cfg.single_view_frames.is_some_and(|(a, b)| f >= a && f < b);
            let dropped = (only_cam0 && c != 0) || rng.random_bool(cfg.view_drop_probability.clamp(0.0, 1.0));
            let mut detections = Vec::new();
            if !dropped {
                let sk = model.skeleton(&pose_c, &shape);
                for (d, layout) in cfg.detectors.iter().enumerate() {
                    // The model-aware sources the objective fits (landmarks scaled by
                    // `landmark_offset_scale`), plus the detector's bias.
                    let keypoints = sources[d]
                        .iter()
                        .zip(&biases[d])
                        .map(|(src, bias)| {
                            let x = to_world(&src.position(&sk));
                            let px = intr.project_world(&true_pose, &x)? + bias;
                            if rng.random_bool(cfg.outlier_fraction.clamp(0.0, 1.0)) {
                                let jump =
                                    Vector2::new(rng.random_range(-150.0..150.0), rng.random_range(-150.0..150.0));
                                return Some(Keypoint2d {
                                    pixel_px: px + jump,
                                    confidence: rng.random_range(0.3..0.9),
                                });
                            }
                            let noise = Vector2::new(n(&mut rng), n(&mut rng)) * cfg.pixel_noise_px;
                            Some(Keypoint2d {
                                pixel_px: px + noise,
                                confidence: rng.random_range(0.6..1.0),
                            })
                        })
                        .collect();
                    detections.push(Detection {
                        layout: *layout,
                        keypoints,
                    });
                }
            }
            views.push(View {
                camera: c,
                timestamp: Timestamp::from_secs_f64(100.0 + tc),
                intrinsics: intr,
                logged_pose: logged,
                detections,
                accuracy,
            });
        }
        let pose0 = body_at(t0);
        let joints_enu_m = model.joints(&pose0, &shape).iter().map(to_world).collect();
        // Express the truth pose in the fit's body-model frame (world = E · body): fold the
        // heading and origin into the root.
        let mut pose_fit = pose0.clone();
        let heading_rot = e.inverse() * Rot::from_axis_angle(&Vector3::z_axis(), heading) * e;
        let g0 = heading_rot * Rot::from_scaled_axis(pose0.joint_axis_angle[0]);
        pose_fit.joint_axis_angle[0] = g0.scaled_axis();
        pose_fit.root_translation_m = e.inverse() * to_world(&pose0.root_translation_m);
        frames.push(FrameObservation {
            timestamp: Timestamp::from_secs_f64(100.0 + t0),
            views,
        });
        truth.push(FrameTruth {
            pose: pose_fit,
            joints_enu_m,
            camera_poses: true_poses,
        });
    }
    SyntheticSequence {
        frames,
        truth,
        shape,
        detector_offsets,
    }
}
