//! Per-frame fitting: initialisation, warm start, graceful handling of frames with few views.

use aircap_body::frames::enu_from_body_model;
use aircap_body::{BodyModel, BodyPose, Shape};
use nalgebra::{DVector, Vector3};

use super::adam::{AdamSchedule, adam};
use super::config::FitConfig;
use super::init::triangulate_pelvis_enu;
use super::latent::{LatentPose, LatentProblem};
use super::lm::{SolveReport, levenberg_marquardt_tol};
use super::objective::{FrameProblem, Objective, TemporalAnchor};
use super::observation::FrameObservation;
use super::params::{CameraCorrection, FrameState, Layout};
use super::prior::GaussianPosePrior;

/// Which optimiser runs the per-frame objective.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solver {
    /// Levenberg–Marquardt with IRLS (ours).
    LevenbergMarquardt,
    /// Adam with the paper's schedule (the baseline).
    Adam(AdamSchedule),
}

/// Result of one frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameFit {
    pub state: FrameState,
    pub cost: f64,
    /// Views with enough keypoints, and all usable keypoints.
    pub informative_views: usize,
    pub keypoints: usize,
    /// Fewer than two informative views: the estimate leans on the previous frame.
    pub low_confidence: bool,
    pub iterations: usize,
}

/// Fits frames one after another, each warm-started from the previous one.
#[derive(Clone)]
pub struct FrameFitter<'a> {
    pub model: &'a BodyModel,
    pub config: FitConfig,
    pub prior: &'a GaussianPosePrior,
    pub layout: Layout,
    pub solver: Solver,
    /// `Some`: joints 1…21 are optimised through the VPoser decoder (latent prior); `None`
    /// (default): axis-angles with the Gaussian prior and joint limits.
    pub vposer: Option<LatentPose<'a>>,
}

impl<'a> FrameFitter<'a> {
    pub fn new(
        model: &'a BodyModel,
        prior: &'a GaussianPosePrior,
        config: FitConfig,
        num_cameras: usize,
        solver: Solver,
    ) -> Self {
        let layout = Layout {
            num_joints: model.num_joints(),
            num_shape: model.num_shape(),
            num_cameras,
        };
        FrameFitter {
            model,
            config,
            prior,
            layout,
            solver,
            vposer: None,
        }
    }

    /// Makes VPoser the active pose prior (latent L2 weight `weight_latent`).
    pub fn with_vposer(mut self, latent: LatentPose<'a>) -> Self {
        self.vposer = Some(latent);
        self
    }

    /// The prior-mean pose (arms down), rooted at `root_body_m`, turned by `heading_rad` about up.
    fn initial_state(&self, root_body_m: Vector3<f64>, heading_rad: f64) -> FrameState {
        let mut pose = BodyPose::rest(self.layout.num_joints);
        for j in 1..self.layout.num_joints {
            for a in 0..3 {
                pose.joint_axis_angle[j][a] = self.prior.mean.get(3 * j + a).copied().unwrap_or(0.0);
            }
        }
        pose.joint_axis_angle[0] = Vector3::new(0.0, heading_rad, 0.0);
        pose.root_translation_m = root_body_m;
        FrameState {
            pose,
            shape: match &self.config.known_shape {
                Some(b) => Shape(
                    (0..self.layout.num_shape)
                        .map(|k| b.get(k).copied().unwrap_or(0.0))
                        .collect(),
                ),
                None => Shape::zeros(self.layout.num_shape),
            },
            cameras: vec![CameraCorrection::default(); self.layout.num_cameras],
            latent: Vec::new(),
        }
    }

    /// Cold start: triangulated root, the best of 8 headings by cost (solver-independent).
    pub fn cold_start(&self, obs: &FrameObservation) -> Option<FrameState> {
        let root_enu = triangulate_pelvis_enu(obs, self.config.min_confidence)?;
        let root_body = enu_from_body_model().inverse() * root_enu;
        let problem = FrameProblem::new(self.model, obs, &self.config, self.prior, self.layout);
        (0..8)
            .map(|k| self.initial_state(root_body, k as f64 * std::f64::consts::FRAC_PI_4))
            .map(|s| (problem.cost(&self.layout.pack(&s)), s))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, s)| s)
    }

    fn run(&self, problem: &impl Objective, x0: &DVector<f64>, first: bool, latent: bool) -> SolveReport {
        match self.solver {
            Solver::LevenbergMarquardt => {
                let iters = if first {
                    self.config.lm_iterations_first
                } else {
                    self.config.lm_iterations
                };
                levenberg_marquardt_tol(problem, x0, iters, self.config.lm_relative_tolerance)
            }
            Solver::Adam(s) => {
                let (iters, lr) = if first {
                    (s.iterations_first, s.lr_first)
                } else {
                    (s.iterations, s.lr)
                };
                let full = s.scales(&self.layout);
                let scales = if latent {
                    let n_dec = super::prior::vposer::NUM_BODY_JOINTS.min(self.layout.num_joints.saturating_sub(1));
                    let decoded = self.layout.pose(1)..self.layout.pose(1 + n_dec);
                    let kept = (0..full.len()).filter(|i| !decoded.contains(i)).map(|i| full[i]);
                    let z = std::iter::repeat_n(s.scale_latent, super::prior::vposer::LATENT_DIM);
                    DVector::from_iterator(x0.len(), kept.chain(z))
                } else {
                    full
                };
                adam(problem, x0, iters, lr, &scales)
            }
        }
    }

    /// Fits one frame. `previous` warm-starts it (camera corrections included); `anchors` pull
    /// it toward neighbours (sequence mode).
    pub fn fit(&self, obs: &FrameObservation, previous: Option<&FrameState>, anchors: Vec<TemporalAnchor>) -> FrameFit {
        let cfg = &self.config;
        let informative = obs.informative_views(cfg.min_keypoints_per_view, cfg.min_confidence);
        let keypoints = obs.num_keypoints(cfg.min_confidence);
        let low_confidence = informative < 2;
        let (start, first) = match previous {
            Some(p) => (p.clone(), false),
            None => match self.cold_start(obs) {
                Some(s) => (s, true),
                None => {
                    // Nothing to triangulate from and no history: report the rest pose, flagged.
                    let s = self.initial_state(Vector3::zeros(), 0.0);
                    return FrameFit {
                        state: s,
                        cost: f64::NAN,
                        informative_views: informative,
                        keypoints,
                        low_confidence: true,
                        iterations: 0,
                    };
                }
            },
        };
        if informative == 0 {
            // No data: hold the previous estimate rather than drift on priors alone.
            return FrameFit {
                state: start,
                cost: f64::NAN,
                informative_views: 0,
                keypoints,
                low_confidence: true,
                iterations: 0,
            };
        }
        let mut problem = FrameProblem::new(self.model, obs, cfg, self.prior, self.layout);
        problem.anchors = anchors;
        if low_confidence {
            // One view cannot separate camera error from body motion: trust the logged camera,
            // and stay near the previous frame.
            problem.fix_cameras();
            if let Some(p) = previous {
                problem.anchors.push(TemporalAnchor::uniform(p.clone(), 1.0));
            }
        }
        let x0 = self.layout.pack(&start);
        let (state, report) = match self.vposer {
            None => {
                let report = self.run(&problem, &x0, first, false);
                (self.layout.unpack(&report.x), report)
            }
            Some(latent) => {
                problem.use_latent_pose();
                let lp = LatentProblem::new(&problem, latent);
                // A cold start (or a state from the other parameterisation) begins at z = 0, the
                // prior's mode.
                let y0 = lp.reduce(&x0, &start.latent);
                let report = self.run(&lp, &y0, first, true);
                let mut state = self.layout.unpack(&lp.expand(&report.x));
                state.latent = lp.latent_of(&report.x).to_vec();
                (state, report)
            }
        };
        FrameFit {
            state,
            cost: report.cost,
            informative_views: informative,
            keypoints,
            low_confidence,
            iterations: report.iterations,
        }
    }

    /// Per-frame mode over a sequence: each frame warm-started from the previous result.
    pub fn fit_sequence(&self, frames: &[FrameObservation]) -> Vec<FrameFit> {
        let mut out: Vec<FrameFit> = Vec::with_capacity(frames.len());
        for obs in frames {
            let prev = out.iter().rev().find(|f| f.cost.is_finite()).map(|f| &f.state);
            let anchors = match prev {
                Some(p) if self.config.camera_continuity > 0.0 => {
                    vec![TemporalAnchor {
                        state: p.clone(),
                        pose: 0.0,
                        root: 0.0,
                        camera: self.config.camera_continuity,
                    }]
                }
                _ => Vec::new(),
            };
            let fit = self.fit(obs, prev, anchors);
            out.push(fit);
        }
        out
    }
}
