//! The per-frame objective (paper eq. 2–7, with the camera rotation actually optimised):
//!
//! `E = λ₂ Σ_{views, detectors, keypoints, x/y} c·ρ(e; σ₁)`
//!   `+ Σ_cams [λ_R ρ(‖δθ‖; σ_R) + λ_t ρ(‖δc‖; σ_t)]`
//!   `+ λ_θ Σ ((θ−μ)/s)² + λ_lim Σ hinge² + λ_β ‖β‖² + temporal anchors`
//!   `+ ground contact of the lowest sole point` (when the ground height is known, [`super::ground`]).
//!
//! ρ is Geman–McClure, applied per pixel coordinate as in the original code.

use aircap_body::keypoints::KeypointSource;
use aircap_body::rotation::so3_left_jacobian;
use aircap_body::{BodyModel, Shape};
use nalgebra::{DVector, Matrix2x3, Vector3};

use super::config::{CameraPriorModel, FitConfig};
use super::ground::{GroundWeights, SolePoints, add_ground_contact};
use super::kinematics::Kinematics;
use super::normal_equations::NormalEquations;
use super::observation::{FrameObservation, Keypoint2d};
use super::params::{FrameState, Layout};
use super::prior::GaussianPosePrior;
use super::robust::{geman_mcclure, geman_mcclure_weight};

/// The two rows (u, v) of one keypoint's sparse Jacobian.
#[derive(Default)]
struct RowPair {
    cols: Vec<usize>,
    jx: Vec<f64>,
    jy: Vec<f64>,
}

impl RowPair {
    fn push(&mut self, col: usize, dx: f64, dy: f64) {
        self.cols.push(col);
        self.jx.push(dx);
        self.jy.push(dy);
    }

    fn clear(&mut self) {
        self.cols.clear();
        self.jx.clear();
        self.jy.clear();
    }

    fn push3(&mut self, c0: usize, m: &Matrix2x3<f64>) {
        for k in 0..3 {
            self.push(c0 + k, m[(0, k)], m[(1, k)]);
        }
    }
}

/// A state the frame is pulled toward (a neighbour in time), with its weight scale.
#[derive(Debug, Clone)]
pub struct TemporalAnchor {
    pub state: FrameState,
    /// Multipliers of the config's temporal weights for the pose, root and camera parts.
    pub pose: f64,
    pub root: f64,
    pub camera: f64,
}

impl TemporalAnchor {
    /// Pulls every part with the same multiplier.
    pub fn uniform(state: FrameState, weight: f64) -> Self {
        TemporalAnchor {
            state,
            pose: weight,
            root: weight,
            camera: weight,
        }
    }
}

/// What the solvers minimise: the cost, and the gradient half / Gauss–Newton matrix
/// ([`NormalEquations`] convention) of the unknowns, some of which are held fixed.
pub trait Objective {
    fn evaluate(&self, x: &DVector<f64>, with_hessian: bool) -> NormalEquations;
    fn cost(&self, x: &DVector<f64>) -> f64 {
        self.evaluate(x, false).cost
    }
    fn fixed(&self) -> &[bool];
    /// An elimination order for the LM system that keeps its factor sparse
    /// ([`super::ordered_cholesky`]); `None`: dense Cholesky in the natural order.
    fn elimination_order(&self) -> Option<Vec<usize>> {
        None
    }
}

impl Objective for FrameProblem<'_> {
    fn evaluate(&self, x: &DVector<f64>, with_hessian: bool) -> NormalEquations {
        FrameProblem::evaluate(self, x, with_hessian)
    }
    fn cost(&self, x: &DVector<f64>) -> f64 {
        FrameProblem::cost(self, x)
    }
    fn fixed(&self) -> &[bool] {
        &self.fixed
    }
    fn elimination_order(&self) -> Option<Vec<usize>> {
        Some(FrameProblem::elimination_order(self))
    }
}

/// One frame's problem: the data, the prior and which unknowns are free.
pub struct FrameProblem<'a> {
    pub model: &'a BodyModel,
    pub obs: &'a FrameObservation,
    pub config: &'a FitConfig,
    pub prior: &'a GaussianPosePrior,
    pub layout: Layout,
    pub anchors: Vec<TemporalAnchor>,
    /// Unknowns held fixed (true = fixed).
    pub fixed: Vec<bool>,
    /// Joints whose Gaussian prior and limits are skipped (VPoser's latent prior covers them).
    pub skip_pose_prior_joints: std::ops::Range<usize>,
    /// Sole points of the ground-contact term (empty: no term).
    pub soles: SolePoints,
    /// Keypoint sources of each layout in the observation, on this model.
    sources: Vec<(aircap_body::keypoints::KeypointLayout, Vec<KeypointSource>)>,
}

impl<'a> FrameProblem<'a> {
    pub fn new(
        model: &'a BodyModel,
        obs: &'a FrameObservation,
        config: &'a FitConfig,
        prior: &'a GaussianPosePrior,
        layout: Layout,
    ) -> Self {
        let mut fixed = vec![false; layout.len()];
        if !config.estimate_shape || config.known_shape.is_some() {
            for k in 0..layout.num_shape {
                fixed[layout.shape() + k] = true;
            }
        }
        // Cameras not seen in this frame, or all of them when refinement is off, stay put.
        for c in 0..layout.num_cameras {
            let seen = obs.views.iter().any(|v| v.camera == c);
            if !config.refine_cameras || !seen {
                for i in 0..6 {
                    fixed[layout.camera(c) + i] = true;
                }
            }
        }
        FrameProblem {
            model,
            obs,
            config,
            prior,
            layout,
            anchors: Vec::new(),
            fixed,
            skip_pose_prior_joints: 0..0,
            soles: if config.ground_height_enu_m.is_some() {
                SolePoints::for_model(model)
            } else {
                SolePoints { points: Vec::new() }
            },
            sources: {
                let mut layouts: Vec<_> = obs
                    .views
                    .iter()
                    .flat_map(|v| v.detections.iter().map(|d| d.layout))
                    .collect();
                layouts.sort_by_key(|l| l.id());
                layouts.dedup();
                // A held (known) shape gives the mesh landmarks of that shape; a free β uses
                // the β = 0 offsets (their β-dependence is not in the Jacobians).
                let known = config.known_shape.as_ref().map(|b| Shape(b.clone()));
                layouts
                    .into_iter()
                    .map(|l| match &known {
                        Some(b) => (l, model.keypoint_sources_at(l, b)),
                        None => (l, model.keypoint_sources(l)),
                    })
                    .collect()
            },
        }
    }

    /// Pose joints 1… deepest first (every joint before its parent: no fill among them), then
    /// the border every keypoint touches: global orientation, root, shape, cameras.
    pub fn elimination_order(&self) -> Vec<usize> {
        let l = &self.layout;
        let parents = self.model.parents();
        let depth = |mut j: usize| {
            let mut d = 0;
            while let Some(p) = parents.get(j).copied().flatten() {
                d += 1;
                j = p;
            }
            d
        };
        let mut joints: Vec<usize> = (1..l.num_joints).collect();
        joints.sort_by_key(|&j| (std::cmp::Reverse(depth(j)), std::cmp::Reverse(j)));
        let mut order: Vec<usize> = joints.iter().flat_map(|&j| l.pose(j)..l.pose(j) + 3).collect();
        order.extend(l.pose(0)..l.pose(0) + 3);
        order.extend(Layout::ROOT..Layout::ROOT + 3);
        order.extend(l.shape()..l.len());
        debug_assert_eq!(order.len(), l.len());
        order
    }

    /// Joints 1…21 come from the VPoser decoder: their own prior terms are dropped.
    pub fn use_latent_pose(&mut self) {
        self.skip_pose_prior_joints = 1..1 + super::prior::vposer::NUM_BODY_JOINTS;
    }

    pub fn fix_cameras(&mut self) {
        for c in 0..self.layout.num_cameras {
            for i in 0..6 {
                self.fixed[self.layout.camera(c) + i] = true;
            }
        }
    }

    /// Cost only: the reprojection term without its Jacobians (the other terms are cheap).
    pub fn cost(&self, x: &DVector<f64>) -> f64 {
        let l = &self.layout;
        let s = l.unpack(x);
        let mut ne = NormalEquations::new(l.len(), false);
        ne.cost += self.reprojection_cost(&s);
        if self.ground_active() {
            self.add_ground(&Kinematics::new(self.model, &s.pose, &s.shape), &mut ne);
        }
        self.add_other_terms(&s, &mut ne);
        ne.cost
    }

    /// Cost, gradient half `g` and, when asked, the Gauss–Newton matrix `H` at `x`.
    pub fn evaluate(&self, x: &DVector<f64>, with_hessian: bool) -> NormalEquations {
        let l = &self.layout;
        let s = l.unpack(x);
        let mut ne = NormalEquations::new(l.len(), with_hessian);
        let kin = Kinematics::new(self.model, &s.pose, &s.shape);
        self.add_reprojection(&s, &kin, &mut ne);
        if self.ground_active() {
            self.add_ground(&kin, &mut ne);
        }
        self.add_other_terms(&s, &mut ne);
        ne.symmetrize();
        ne
    }

    fn add_other_terms(&self, s: &FrameState, ne: &mut NormalEquations) {
        self.add_camera_prior(s, ne);
        self.add_pose_prior(s, ne);
        self.add_shape_prior(s, ne);
        self.add_anchors(s, ne);
    }

    /// The layout's keypoint sources on this model (computed once per problem).
    fn sources(&self, layout: aircap_body::keypoints::KeypointLayout) -> std::borrow::Cow<'_, [KeypointSource]> {
        match self.sources.iter().find(|(l, _)| *l == layout) {
            Some((_, v)) => std::borrow::Cow::Borrowed(v.as_slice()),
            None => std::borrow::Cow::Owned(self.model.keypoint_sources(layout)),
        }
    }

    /// Whether a detected keypoint takes part in the fit.
    fn usable(&self, kp: &Keypoint2d) -> bool {
        !(kp.confidence.is_nan()
            || kp.confidence <= self.config.min_confidence
            || !kp.pixel_px.iter().all(|v| v.is_finite()))
    }

    fn reprojection_cost(&self, s: &FrameState) -> f64 {
        let cfg = self.config;
        let sk = self.model.skeleton(&s.pose, &s.shape);
        let e = aircap_body::frames::enu_from_body_model();
        let mut cost = 0.0;
        for view in &self.obs.views {
            let corr = s.cameras.get(view.camera).copied().unwrap_or_default();
            let pose = corr.apply(&view.logged_pose);
            for det in &view.detections {
                let sources = self.sources(det.layout);
                for (kp, src) in det.keypoints.iter().zip(sources.iter()) {
                    let Some(kp) = kp else { continue };
                    if !self.usable(kp) {
                        continue;
                    }
                    let Some(px) = view.intrinsics.project_world(&pose, &(e * src.position(&sk))) else {
                        continue;
                    };
                    let r = px - kp.pixel_px;
                    let lam = cfg.weight_2d * kp.confidence.min(1.0);
                    cost +=
                        lam * (geman_mcclure(r.x * r.x, cfg.sigma_2d_px) + geman_mcclure(r.y * r.y, cfg.sigma_2d_px));
                }
            }
        }
        cost
    }

    fn add_reprojection(&self, s: &FrameState, kin: &Kinematics, ne: &mut NormalEquations) {
        let cfg = self.config;
        let l = &self.layout;

        let ns = l.num_shape;
        // One row buffer and one chain buffer for every keypoint (no allocation per keypoint).
        let mut row = RowPair::default();
        let mut chain = Vec::new();
        for view in &self.obs.views {
            let corr = s.cameras.get(view.camera).copied().unwrap_or_default();
            let pose = corr.apply(&view.logged_pose);
            let jl_cam = so3_left_jacobian(&corr.rotation_rad);
            for det in &view.detections {
                // The model's own landmarks (mesh-regressed where it has them), as in the data.
                let sources = self.sources(det.layout);
                for (kp, src) in det.keypoints.iter().zip(sources.iter()) {
                    let Some(kp) = kp else { continue };
                    if !self.usable(kp) {
                        continue;
                    }
                    let pj = kin.point_jacobian_into(src, std::mem::take(&mut chain));
                    let projected = view.intrinsics.project_world_with_jacobians(&pose, &pj.position_enu_m);
                    let Some((px, j_point, j_pose)) = projected else {
                        chain = pj.d_pose;
                        continue;
                    };
                    let e = px - kp.pixel_px;
                    row.clear();
                    row.push3(Layout::ROOT, &(j_point * pj.d_root));
                    // Root-first (ascending columns: the fast path of `add_row_pair`).
                    for (j, d) in pj.d_pose.iter().rev() {
                        row.push3(l.pose(*j), &(j_point * d));
                    }
                    for k in 0..ns.min(pj.d_shape.ncols()) {
                        let c: Vector3<f64> = pj.d_shape.fixed_view::<3, 1>(0, k).into_owned();
                        let d = j_point * c;
                        row.push(l.shape() + k, d.x, d.y);
                    }
                    chain = pj.d_pose;
                    if view.camera < l.num_cameras {
                        let jr: Matrix2x3<f64> = j_pose.fixed_view::<2, 3>(0, 0) * jl_cam;
                        let jt: Matrix2x3<f64> = j_pose.fixed_view::<2, 3>(0, 3).into_owned();
                        row.push3(l.camera(view.camera), &jr);
                        row.push3(l.camera(view.camera) + 3, &jt);
                    }
                    let lam = cfg.weight_2d * kp.confidence.min(1.0);
                    let (ex2, ey2) = (e.x * e.x, e.y * e.y);
                    ne.cost += lam * (geman_mcclure(ex2, cfg.sigma_2d_px) + geman_mcclure(ey2, cfg.sigma_2d_px));
                    let w = (
                        lam * geman_mcclure_weight(ex2, cfg.sigma_2d_px),
                        lam * geman_mcclure_weight(ey2, cfg.sigma_2d_px),
                    );
                    ne.add_row_pair(&row.cols, &row.jx, &row.jy, (e.x, e.y), w);
                }
            }
        }
    }

    fn ground_active(&self) -> bool {
        self.config.ground_height_enu_m.is_some() && !self.soles.points.is_empty() && self.config.weight_ground != 0.0
    }

    fn add_ground(&self, kin: &Kinematics, ne: &mut NormalEquations) {
        let cfg = self.config;
        let Some(ground_m) = cfg.ground_height_enu_m else {
            return;
        };
        let w = GroundWeights {
            weight: cfg.weight_ground,
            sigma_m: cfg.sigma_ground_m,
        };
        add_ground_contact(&self.soles, kin, ground_m, w, &self.layout, ne);
    }

    fn add_camera_prior(&self, s: &FrameState, ne: &mut NormalEquations) {
        let cfg = self.config;
        // A known body size lets the images see the scale: no gauge then.
        if cfg.rig_scale_gauge && cfg.known_shape.is_none() && cfg.known_height_m.is_none() {
            super::camera_prior::add_rig_scale_gauge(self, s, ne);
        }
        if cfg.camera_prior == CameraPriorModel::Gaussian {
            super::camera_prior::add_gaussian_camera_prior(self, s, ne);
            return;
        }
        let l = &self.layout;
        for (c, corr) in s.cameras.iter().enumerate().take(l.num_cameras) {
            if self.fixed[l.camera(c)] {
                continue;
            }
            for (offset, v, lam, sigma) in [
                (
                    0,
                    corr.rotation_rad,
                    cfg.weight_camera_rotation,
                    cfg.sigma_camera_rotation_rad,
                ),
                (
                    3,
                    corr.translation_m,
                    cfg.weight_camera_translation,
                    cfg.sigma_camera_translation_m,
                ),
            ] {
                // ρ on the norm: ρ(‖v‖²) with IRLS weight on each component.
                let n2 = v.norm_squared();
                ne.cost += lam * geman_mcclure(n2, sigma);
                let w = lam * geman_mcclure_weight(n2, sigma);
                for k in 0..3 {
                    ne.add_row(&[l.camera(c) + offset + k], &[1.0], v[k], w);
                }
            }
        }
    }

    fn add_pose_prior(&self, s: &FrameState, ne: &mut NormalEquations) {
        let cfg = self.config;
        let l = &self.layout;
        let p = self.prior;
        for j in 1..l.num_joints {
            if self.skip_pose_prior_joints.contains(&j) {
                continue;
            }
            let w = s.pose.joint_axis_angle[j];
            for a in 0..3 {
                let i = 3 * j + a;
                let (Some(m), Some(sd)) = (p.mean.get(i), p.std.get(i)) else {
                    continue;
                };
                ne.add_quadratic(&[l.pose(j) + a], &[1.0 / sd], (w[a] - m) / sd, cfg.weight_pose);
            }
        }
        for lim in &p.limits {
            if lim.joint >= l.num_joints || self.skip_pose_prior_joints.contains(&lim.joint) {
                continue;
            }
            let v = s.pose.joint_axis_angle[lim.joint][lim.axis];
            let col = l.pose(lim.joint) + lim.axis;
            if v > lim.max_rad {
                ne.add_quadratic(&[col], &[1.0], v - lim.max_rad, cfg.weight_joint_limits);
            } else if v < lim.min_rad {
                ne.add_quadratic(&[col], &[1.0], v - lim.min_rad, cfg.weight_joint_limits);
            }
        }
    }

    fn add_shape_prior(&self, s: &FrameState, ne: &mut NormalEquations) {
        let l = &self.layout;
        if let Some(h) = self.config.known_height_m {
            let cfg = self.config;
            super::height::add_known_height(
                self.model,
                s,
                l,
                h,
                cfg.sigma_known_height_m,
                cfg.weight_known_height,
                ne,
            );
        }
        for k in 0..l.num_shape {
            let b = s.shape.0.get(k).copied().unwrap_or(0.0);
            ne.add_quadratic(&[l.shape() + k], &[1.0], b, self.config.weight_shape);
        }
    }

    fn add_anchors(&self, s: &FrameState, ne: &mut NormalEquations) {
        let cfg = self.config;
        let l = &self.layout;
        for anchor in &self.anchors {
            let t = &anchor.state;
            let diff3 = |ne: &mut NormalEquations, col: usize, a: Vector3<f64>, b: Vector3<f64>, w: f64| {
                for k in 0..3 {
                    ne.add_quadratic(&[col + k], &[1.0], a[k] - b[k], w);
                }
            };
            diff3(
                ne,
                Layout::ROOT,
                s.pose.root_translation_m,
                t.pose.root_translation_m,
                anchor.root * cfg.weight_temporal_root,
            );
            for j in 0..l.num_joints {
                let a = s.pose.joint_axis_angle[j];
                let b = t.pose.joint_axis_angle.get(j).copied().unwrap_or_default();
                diff3(ne, l.pose(j), a, b, anchor.pose * cfg.weight_temporal_pose);
            }
            for c in 0..l.num_cameras {
                if self.fixed[l.camera(c)] {
                    continue;
                }
                let (a, b) = (s.cameras[c], t.cameras.get(c).copied().unwrap_or_default());
                let w = anchor.camera * cfg.weight_temporal_camera;
                if w == 0.0 {
                    continue;
                }
                diff3(ne, l.camera(c), a.rotation_rad, b.rotation_rad, w);
                diff3(ne, l.camera(c) + 3, a.translation_m, b.translation_m, w);
            }
        }
    }
}
