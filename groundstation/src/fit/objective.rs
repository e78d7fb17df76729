//! The per-frame objective (paper eq. 2–7, with the camera rotation actually optimised):
//!
//! `E = λ₂ Σ_{views, detectors, keypoints, x/y} c·ρ(e; σ₁)`
//!   `+ Σ_cams [λ_R ρ(‖δθ‖; σ_R) + λ_t ρ(‖δc‖; σ_t)]`
//!   `+ λ_θ Σ ((θ−μ)/s)² + λ_lim Σ hinge² + λ_β ‖β‖² + temporal anchors`
//!   `+ ground contact of the lowest sole point` (when the ground height is known, [`super::ground`]).
//!
//! ρ is Geman–McClure, applied per pixel coordinate as in the original code.

use std::borrow::Cow;

use aircap_body::keypoints::{KeypointLayout, KeypointSource};
use aircap_body::rotation::so3_left_jacobian;
use aircap_body::{BodyModel, Shape};
use nalgebra::{DVector, Matrix2x3, Matrix3, Matrix3xX, Vector2, Vector3};

use super::config::{CameraPriorModel, FitConfig};
use super::ground::{GroundWeights, SolePoints, add_ground_contact};
use super::keypoint_offsets::apply_offsets;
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
    sources: Vec<LayoutSources>,
}

/// One layout's keypoint sources (at β = 0, or at the known shape), with the detector's offsets,
/// and, for a free β on a model with mesh landmarks, each landmark offset's β-basis `D`
/// (`o(β) = o(0) + D·β`, cached here once per problem).
struct LayoutSources {
    layout: KeypointLayout,
    sources: Vec<KeypointSource>,
    shape_basis: Option<Vec<Option<Matrix3xX<f64>>>>,
}

/// Per keypoint, its landmark offset's β-basis `D` (3×S), `None` where the offset is constant.
type ShapeBasis = [Option<Matrix3xX<f64>>];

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
                // A held (known) shape gives the mesh landmarks of that shape; a free β the
                // β = 0 ones plus their β-basis (rebuilt at the current β in every evaluation).
                let known = config.known_shape.as_ref().map(|b| Shape(b.clone()));
                // Per-detector offsets (held here; sequence mode estimates them) ride on top.
                layouts
                    .into_iter()
                    .map(|l| {
                        let (base, shape_basis) = match &known {
                            Some(b) => (model.keypoint_sources_at(l, b), None),
                            None if !config.landmarks_follow_shape => (model.keypoint_sources(l), None),
                            None => {
                                let basis = model.keypoint_shape_basis(l);
                                let any = basis.iter().any(Option::is_some);
                                (model.keypoint_sources(l), any.then_some(basis))
                            }
                        };
                        LayoutSources {
                            layout: l,
                            sources: apply_offsets(l, base, &config.keypoint_offsets),
                            shape_basis,
                        }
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

    /// The layout's keypoint sources on this model for a body of shape `shape` (computed once
    /// per problem; mesh landmarks moved to `shape` when β is free), and their offsets' β-bases
    /// when they have them.
    fn sources(&self, layout: KeypointLayout, shape: &Shape) -> (Cow<'_, [KeypointSource]>, Option<&ShapeBasis>) {
        let Some(ls) = self.sources.iter().find(|ls| ls.layout == layout) else {
            return (Cow::Owned(self.model.keypoint_sources(layout)), None);
        };
        let Some(basis) = &ls.shape_basis else {
            return (Cow::Borrowed(ls.sources.as_slice()), None);
        };
        let b = DVector::from_fn(self.layout.num_shape, |k, _| shape.0.get(k).copied().unwrap_or(0.0));
        let shaped = ls
            .sources
            .iter()
            .zip(basis)
            .map(|(src, d)| match (*src, d) {
                (KeypointSource::Landmark { joint, offset_m }, Some(d)) if d.ncols() == b.len() => {
                    KeypointSource::Landmark {
                        joint,
                        offset_m: offset_m + d * &b,
                    }
                }
                (src, _) => src,
            })
            .collect();
        (Cow::Owned(shaped), Some(basis.as_slice()))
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
                let (sources, _) = self.sources(det.layout, &s.shape);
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
                let (sources, basis) = self.sources(det.layout, &s.shape);
                for (i, (kp, src)) in det.keypoints.iter().zip(sources.iter()).enumerate() {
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
                    // A mesh landmark's offset follows β too: ∂X/∂β += G_joint·D (world).
                    let d_offset_shape: Option<Matrix3xX<f64>> = basis
                        .and_then(|b| b.get(i))
                        .and_then(Option::as_ref)
                        .map(|d| kin.offset_jacobian(src.joint()) * d);
                    for k in 0..ns.min(pj.d_shape.ncols()) {
                        let mut c: Vector3<f64> = pj.d_shape.fixed_view::<3, 1>(0, k).into_owned();
                        if let Some(ds) = &d_offset_shape {
                            c += ds.fixed_view::<3, 1>(0, k);
                        }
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

    /// Calls `f(layout, keypoint index, residual px, ∂π/∂X, ∂X/∂offset, weight λ₂D·c)` for every
    /// usable, projectable keypoint at state `s`: what a step on the detectors' keypoint offsets
    /// needs (`super::keypoint_offsets`).
    pub(crate) fn for_each_keypoint_residual(
        &self,
        s: &FrameState,
        mut f: impl FnMut(KeypointLayout, usize, Vector2<f64>, &Matrix2x3<f64>, Matrix3<f64>, f64),
    ) {
        let kin = Kinematics::new(self.model, &s.pose, &s.shape);
        for view in &self.obs.views {
            let corr = s.cameras.get(view.camera).copied().unwrap_or_default();
            let pose = corr.apply(&view.logged_pose);
            for det in &view.detections {
                let (sources, _) = self.sources(det.layout, &s.shape);
                for (k, (kp, src)) in det.keypoints.iter().zip(sources.iter()).enumerate() {
                    let Some(kp) = kp else { continue };
                    if !self.usable(kp) {
                        continue;
                    }
                    let x = kin.position(src);
                    let Some((px, j_point, _)) = view.intrinsics.project_world_with_jacobians(&pose, &x) else {
                        continue;
                    };
                    let lam = self.config.weight_2d * kp.confidence.min(1.0);
                    f(
                        det.layout,
                        k,
                        px - kp.pixel_px,
                        &j_point,
                        kin.offset_jacobian(src.joint()),
                        lam,
                    );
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
