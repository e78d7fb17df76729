//! Pure geometry between person boxes and 3D points.
//!
//! Box → point: the person is a vertical cylinder of height `h` and depth `d` standing in the
//! world (ENU z up). Seen from above, the box's top-centre pixel sees the top of the head on
//! its *far* side and the bottom-centre pixel the toes on its *near* side; the two rays, `h` and
//! `d` fix the distance (least squares of `a·r_feet − b·r_head = −h·ẑ + d·û`, û the horizontal
//! direction toward the camera). A pure vertical segment (`d` = 0, the original's model) puts
//! the person too close from a 45° view: the box also spans the body's depth. The tracked point
//! is the body centre, `h/2` above the ground on the axis (≈ the pelvis). Uncertainty of the
//! corners, of `h` and of the camera pose (GPS antenna position, attitude, lever arm of the
//! camera mount) is propagated with a numerical Jacobian.
//!
//! Point → ROI: the tracked centre with its covariance is projected as head, centre and feet,
//! each widened by `scale`·σ, giving the region the detector should look at next.

use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraMount, CameraPose, Rot};
use aircap_protocol::{BoxDetection, PixelRect};
use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Prior on the person's size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PersonModel {
    pub height_mean_m: f64,
    pub height_var_m2: f64,
    /// Shoulder width, used only to size the ROI.
    pub width_m: f64,
    /// Front-to-back extent that a box seen from above also spans (body, feet, head).
    pub depth_m: f64,
}

impl Default for PersonModel {
    /// The original's height prior: mean 1.7 m, variance 1 m² (deliberately loose: heights of
    /// children to tall adults, crouching, partial boxes); 0.3 m depth.
    fn default() -> Self {
        PersonModel {
            height_mean_m: 1.7,
            height_var_m2: 1.0,
            width_m: 0.6,
            depth_m: 0.3,
        }
    }
}

/// Uncertainty of the camera pose at capture time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseUncertainty {
    /// Of the autopilot's reference point (GPS antenna), world ENU, m².
    pub antenna_position_cov_m2: Matrix3<f64>,
    /// Small-angle attitude error about world axes, rad².
    pub attitude_cov_rad2: Matrix3<f64>,
    /// Camera optical centre minus the antenna, world ENU (`enu_from_frd · mount translation`);
    /// an attitude error swings the camera about the antenna by this lever arm.
    pub lever_arm_enu_m: Vector3<f64>,
}

impl PoseUncertainty {
    /// Typical GNSS + AHRS figures: 0.5 m horizontal / 1 m vertical σ, 1° roll/pitch, 2° yaw.
    pub fn typical() -> Self {
        let d = 1f64.to_radians();
        PoseUncertainty {
            antenna_position_cov_m2: Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 1.0)),
            attitude_cov_rad2: Matrix3::from_diagonal(&Vector3::new(d * d, d * d, 4.0 * d * d)),
            lever_arm_enu_m: Vector3::zeros(),
        }
    }

    pub fn exact() -> Self {
        PoseUncertainty {
            antenna_position_cov_m2: Matrix3::zeros(),
            attitude_cov_rad2: Matrix3::zeros(),
            lever_arm_enu_m: Vector3::zeros(),
        }
    }
}

/// A box seen as a 3D point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedPerson {
    /// Body centre (half height above the feet), world ENU.
    pub centre_enu_m: Vector3<f64>,
    pub cov_m2: Matrix3<f64>,
    /// Distance from the camera to the centre.
    pub range_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ProjectionError {
    #[error("box has non-finite or inverted corners")]
    BadBox,
    #[error("head and feet rays are parallel: the box is too flat to give a distance")]
    Degenerate,
    #[error("the box solution lies behind the camera")]
    BehindCamera,
}

/// Inputs perturbed by the Jacobian: corners (4), height, attitude (3), antenna position (3).
const N_IN: usize = 11;

fn centre_from_inputs(
    intr: &Intrinsics,
    pose: &CameraPose,
    depth_m: f64,
    v: &SMatrix<f64, N_IN, 1>,
) -> Result<(Vector3<f64>, f64), ProjectionError> {
    let (x0, y0, x1, y1, h) = (v[0], v[1], v[2], v[3], v[4]);
    let dtheta = Vector3::new(v[5], v[6], v[7]);
    let dpos = Vector3::new(v[8], v[9], v[10]);
    let rot = Rot::from_scaled_axis(dtheta) * pose.enu_from_optical;
    let c = pose.position_enu_m + dpos;
    let xc = 0.5 * (x0 + x1);
    let r_head = rot * intr.unproject(&Vector2::new(xc, y0));
    let r_feet = rot * intr.unproject(&Vector2::new(xc, y1));
    // a·r_feet − b·r_head = −h·ẑ + d·û (near toes to far head top), in least squares; û points
    // from the person toward the camera, horizontally (opposite the rays' mean).
    let z = Vector3::z();
    let mean_ray = r_feet.normalize() + r_head.normalize();
    let horizontal = Vector3::new(-mean_ray.x, -mean_ray.y, 0.0);
    let u = if horizontal.norm() > 1e-9 {
        horizontal.normalize()
    } else {
        Vector3::zeros() // straight down: the depth adds no vertical extent
    };
    let rhs = -h * z + depth_m * u;
    let ata = Matrix2::new(
        r_feet.dot(&r_feet),
        -r_feet.dot(&r_head),
        -r_feet.dot(&r_head),
        r_head.dot(&r_head),
    );
    let atb = Vector2::new(r_feet.dot(&rhs), -r_head.dot(&rhs));
    if ata.determinant().abs() < 1e-12 {
        return Err(ProjectionError::Degenerate);
    }
    let ab = ata.try_inverse().ok_or(ProjectionError::Degenerate)? * atb;
    if !(ab.x > 0.0 && ab.y > 0.0) {
        return Err(ProjectionError::BehindCamera);
    }
    // Average the feet and head estimates of the centre on the axis (they differ by the
    // residual): the toes are d/2 nearer than the axis, the far head top d/2 farther.
    let feet = c + ab.x * r_feet - 0.5 * depth_m * u;
    let head = c + ab.y * r_head + 0.5 * depth_m * u;
    let centre = 0.5 * (feet + 0.5 * h * z + head - 0.5 * h * z);
    Ok((centre, (centre - c).norm()))
}

/// One box → body centre in the world with covariance. The rotation part of
/// `pose_uncertainty` is applied about the antenna (via the lever arm) and to the camera.
pub fn box_to_point(
    intr: &Intrinsics,
    pose: &CameraPose,
    pose_uncertainty: &PoseUncertainty,
    person: &PersonModel,
    det: &BoxDetection,
) -> Result<ProjectedPerson, ProjectionError> {
    let r = det.rect;
    let corners = [r.x_min_px, r.y_min_px, r.x_max_px, r.y_max_px];
    if !corners.iter().all(|v| v.is_finite()) || r.x_max_px < r.x_min_px || r.y_max_px <= r.y_min_px {
        return Err(ProjectionError::BadBox);
    }
    let mut v = SMatrix::<f64, N_IN, 1>::zeros();
    v.fixed_rows_mut::<4>(0).copy_from_slice(&corners);
    v[4] = person.height_mean_m;
    let (centre, range) = centre_from_inputs(intr, pose, person.depth_m, &v)?;

    // Input covariance: corners, height, attitude, antenna position (+ lever-arm swing, which
    // moves the camera centre by δθ × l: folded into the position block's cross terms).
    let mut cov_in = SMatrix::<f64, N_IN, N_IN>::zeros();
    for k in 0..4 {
        cov_in[(k, k)] = det.corner_var_px2[k].max(0.0);
    }
    cov_in[(4, 4)] = person.height_var_m2;
    let sa = pose_uncertainty.attitude_cov_rad2;
    let l = -pose_uncertainty.lever_arm_enu_m.cross_matrix(); // δc = δθ × l = −[l]× δθ
    cov_in.fixed_view_mut::<3, 3>(5, 5).copy_from(&sa);
    cov_in
        .fixed_view_mut::<3, 3>(8, 8)
        .copy_from(&(pose_uncertainty.antenna_position_cov_m2 + l * sa * l.transpose()));
    let cross = sa * l.transpose();
    cov_in.fixed_view_mut::<3, 3>(5, 8).copy_from(&cross);
    cov_in.fixed_view_mut::<3, 3>(8, 5).copy_from(&cross.transpose());

    let steps = [0.5, 0.5, 0.5, 0.5, 1e-3, 1e-5, 1e-5, 1e-5, 1e-3, 1e-3, 1e-3];
    let mut jac = SMatrix::<f64, 3, N_IN>::zeros();
    for (k, step) in steps.iter().enumerate() {
        let mut vp = v;
        let mut vm = v;
        vp[k] += step;
        vm[k] -= step;
        let (pp, _) = centre_from_inputs(intr, pose, person.depth_m, &vp)?;
        let (pm, _) = centre_from_inputs(intr, pose, person.depth_m, &vm)?;
        jac.set_column(k, &((pp - pm) / (2.0 * step)));
    }
    let cov = jac * cov_in * jac.transpose();
    let cov = (cov + cov.transpose()) * 0.5;
    Ok(ProjectedPerson {
        centre_enu_m: centre,
        cov_m2: cov,
        range_m: range,
    })
}

/// Where to look next for a tracked person.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictedRoi {
    pub head_px: Vector2<f64>,
    pub centre_px: Vector2<f64>,
    pub feet_px: Vector2<f64>,
    /// Bounding rectangle of head, centre and feet, widened by `scale`·σ and the person width;
    /// not clipped to the image.
    pub rect: PixelRect,
}

/// The tracked centre (with covariance) → ROI. `None` when any of head, centre or feet is
/// behind the camera.
pub fn point_to_roi(
    intr: &Intrinsics,
    pose: &CameraPose,
    person: &PersonModel,
    centre_enu_m: &Vector3<f64>,
    cov_m2: &Matrix3<f64>,
    scale: f64,
) -> Option<PredictedRoi> {
    let half = 0.5 * person.height_mean_m * Vector3::z();
    let project = |p: Vector3<f64>| -> Option<(Vector2<f64>, Vector2<f64>)> {
        let (px, jp, _) = intr.project_world_with_jacobians(pose, &p)?;
        let c = jp * cov_m2 * jp.transpose();
        Some((px, Vector2::new(c[(0, 0)].max(0.0).sqrt(), c[(1, 1)].max(0.0).sqrt())))
    };
    let (head, sh) = project(centre_enu_m + half)?;
    let (centre, sc) = project(*centre_enu_m)?;
    let (feet, sf) = project(centre_enu_m - half)?;
    // Half the person's width in pixels at the centre's depth.
    let depth = pose.world_to_optical(centre_enu_m).z;
    let half_width_px = 0.5 * person.width_m * intr.fx_px / depth;
    let mut rect = PixelRect {
        x_min_px: f64::INFINITY,
        y_min_px: f64::INFINITY,
        x_max_px: f64::NEG_INFINITY,
        y_max_px: f64::NEG_INFINITY,
    };
    for (p, s) in [(head, sh), (centre, sc), (feet, sf)] {
        rect.x_min_px = rect.x_min_px.min(p.x - scale * s.x - half_width_px);
        rect.x_max_px = rect.x_max_px.max(p.x + scale * s.x + half_width_px);
        rect.y_min_px = rect.y_min_px.min(p.y - scale * s.y);
        rect.y_max_px = rect.y_max_px.max(p.y + scale * s.y);
    }
    if ![rect.x_min_px, rect.y_min_px, rect.x_max_px, rect.y_max_px]
        .iter()
        .all(|v| v.is_finite())
    {
        return None;
    }
    Some(PredictedRoi {
        head_px: head,
        centre_px: centre,
        feet_px: feet,
        rect,
    })
}

/// Pose uncertainty of a camera whose antenna covariance is `antenna_cov_m2` (typical GNSS
/// figures when unknown); the lever arm follows from the camera pose and the mount.
pub fn pose_uncertainty(
    pose: &CameraPose,
    mount: &CameraMount,
    antenna_cov_m2: Option<Matrix3<f64>>,
) -> PoseUncertainty {
    let mut u = PoseUncertainty::typical();
    if let Some(c) = antenna_cov_m2 {
        u.antenna_position_cov_m2 = c;
    }
    let enu_from_frd = pose.enu_from_optical * mount.frd_from_optical().inverse();
    u.lever_arm_enu_m = enu_from_frd * Vector3::from(mount.translation_frd_m);
    u
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::frames::enu_from_frd_euler;

    fn setup() -> (Intrinsics, CameraPose) {
        let intr = Intrinsics::from_hfov(640, 480, 70f64.to_radians());
        // MAV 8 m south of the person, 8 m up, facing north, camera pitched down 45°.
        let mount = CameraMount::pitched(45f64.to_radians(), 0.0, [0.0; 3]);
        let pose = mount.camera_pose(&Vector3::new(0.0, -8.0, 8.0), &enu_from_frd_euler(0.0, 0.0, 0.0));
        (intr, pose)
    }

    /// The box of a vertical segment (feet to head) of height `h`.
    fn true_box(intr: &Intrinsics, pose: &CameraPose, feet: Vector3<f64>, h: f64) -> BoxDetection {
        deep_box(intr, pose, feet, h, 0.0)
    }

    /// The box of a cylinder of height `h` and depth `d` seen from `pose`: the far top edge
    /// and the near bottom edge (centre column).
    fn deep_box(intr: &Intrinsics, pose: &CameraPose, feet: Vector3<f64>, h: f64, d: f64) -> BoxDetection {
        let to_camera = pose.position_enu_m - feet;
        let u = Vector3::new(to_camera.x, to_camera.y, 0.0).normalize();
        let head = intr
            .project_world(pose, &(feet + Vector3::new(0.0, 0.0, h) - 0.5 * d * u))
            .unwrap();
        let foot = intr.project_world(pose, &(feet + 0.5 * d * u)).unwrap();
        BoxDetection {
            rect: PixelRect {
                x_min_px: head.x - 10.0,
                y_min_px: head.y,
                x_max_px: head.x + 10.0,
                y_max_px: foot.y,
            },
            score: 0.9,
            corner_var_px2: [25.0; 4],
        }
    }

    #[test]
    fn a_deep_body_seen_from_above_is_placed_right_and_the_segment_model_places_it_short() {
        let (intr, pose) = setup();
        let feet = Vector3::new(0.2, 0.4, 0.0);
        let det = deep_box(&intr, &pose, feet, 1.7, 0.3);
        let truth = feet + Vector3::new(0.0, 0.0, 0.85);
        let deep = box_to_point(&intr, &pose, &PoseUncertainty::exact(), &PersonModel::default(), &det).unwrap();
        assert!((deep.centre_enu_m - truth).norm() < 0.05, "{:?}", deep.centre_enu_m);
        let segment = PersonModel {
            depth_m: 0.0,
            ..PersonModel::default()
        };
        let flat = box_to_point(&intr, &pose, &PoseUncertainty::exact(), &segment, &det).unwrap();
        let truth_range = (truth - pose.position_enu_m).norm();
        assert!(
            flat.range_m < truth_range - 0.5,
            "segment model range {} vs {truth_range}",
            flat.range_m
        );
    }

    #[test]
    fn exact_box_gives_the_body_centre() {
        let (intr, pose) = setup();
        let feet = Vector3::new(0.5, 0.3, 0.0);
        let det = deep_box(&intr, &pose, feet, 1.7, PersonModel::default().depth_m);
        let p = box_to_point(&intr, &pose, &PoseUncertainty::exact(), &PersonModel::default(), &det).unwrap();
        // Head and feet are off the image centre line, so the box's centre column is only
        // approximately both: a few centimetres of model error.
        assert!(
            (p.centre_enu_m - (feet + Vector3::new(0.0, 0.0, 0.85))).norm() < 0.05,
            "{:?}",
            p.centre_enu_m
        );
        // A loose height prior makes range the dominant uncertainty: the covariance is long
        // along the viewing ray.
        let ray = (p.centre_enu_m - pose.position_enu_m).normalize();
        let along = (ray.transpose() * p.cov_m2 * ray)[(0, 0)];
        let across: Vector3<f64> = Vector3::x();
        let side = (across.transpose() * p.cov_m2 * across)[(0, 0)];
        assert!(along > 10.0 * side, "along {along} side {side}");
        assert!(p.cov_m2.symmetric_eigenvalues().iter().all(|&e| e > -1e-9));
    }

    #[test]
    fn taller_person_than_assumed_is_placed_closer() {
        let (intr, pose) = setup();
        let det = true_box(&intr, &pose, Vector3::zeros(), 2.0);
        let p = box_to_point(&intr, &pose, &PoseUncertainty::exact(), &PersonModel::default(), &det).unwrap();
        let truth = (Vector3::new(0.0, 0.0, 1.0) - pose.position_enu_m).norm();
        assert!(p.range_m < truth, "{} vs {}", p.range_m, truth);
    }

    #[test]
    fn pose_uncertainty_widens_the_covariance() {
        let (intr, pose) = setup();
        let det = true_box(&intr, &pose, Vector3::zeros(), 1.7);
        let person = PersonModel {
            height_var_m2: 0.01,
            ..PersonModel::default()
        };
        let a = box_to_point(&intr, &pose, &PoseUncertainty::exact(), &person, &det).unwrap();
        let mut u = PoseUncertainty::typical();
        u.lever_arm_enu_m = Vector3::new(0.0, 0.3, -0.2);
        let b = box_to_point(&intr, &pose, &u, &person, &det).unwrap();
        assert!(
            b.cov_m2.trace() > a.cov_m2.trace() + 0.4,
            "{} vs {}",
            b.cov_m2.trace(),
            a.cov_m2.trace()
        );
        let bad = BoxDetection {
            rect: PixelRect {
                y_max_px: det.rect.y_min_px,
                ..det.rect
            },
            ..det
        };
        assert_eq!(
            box_to_point(&intr, &pose, &u, &person, &bad),
            Err(ProjectionError::BadBox)
        );
    }

    #[test]
    fn roi_round_trip_contains_the_box_and_vanishes_behind() {
        let (intr, pose) = setup();
        let feet = Vector3::new(-0.5, 1.0, 0.0);
        let det = true_box(&intr, &pose, feet, 1.7);
        let centre = feet + Vector3::new(0.0, 0.0, 0.85);
        let roi = point_to_roi(
            &intr,
            &pose,
            &PersonModel::default(),
            &centre,
            &(Matrix3::identity() * 0.04),
            2.0,
        )
        .unwrap();
        assert!(roi.rect.x_min_px < det.rect.x_min_px && roi.rect.x_max_px > det.rect.x_max_px);
        assert!(roi.rect.y_min_px < det.rect.y_min_px && roi.rect.y_max_px > det.rect.y_max_px);
        assert!((roi.head_px.y - det.rect.y_min_px).abs() < 1e-6);
        let behind = Vector3::new(0.0, -20.0, 0.0);
        assert!(
            point_to_roi(
                &intr,
                &pose,
                &PersonModel::default(),
                &behind,
                &Matrix3::identity(),
                2.0
            )
            .is_none()
        );
    }
}
