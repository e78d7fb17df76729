//! Shared by the keypoint tests, examples and benches (included with `#[path]`): the prepared
//! anny body posed by a prepared DeepMimic clip, rendered by the hil renderer on flat ground
//! from a camera looking at it. Library-free on purpose: `aircap-hil` is a dev-dependency.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use aircap_body::frames::enu_from_body_model;
use aircap_body::{BodyModel, BodyPose, MotionClip, Playback, Shape};
use aircap_hil::render::{Rendered, Scene, render};
use aircap_hil::scenario::TerrainConfig;
use aircap_hil::world::person::{BodyMesh, PosedPerson};
use aircap_hil::world::terrain::Terrain;
use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraPose, Quat, Rot};
use aircap_protocol::messages::PersonTruth;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// The prepared models directory (`AIRCAP_MODELS_DIR`, else the workspace's `models/cache`).
pub fn models_dir() -> PathBuf {
    aircap_perception::runtime::default_models_dir()
}

/// The anny body (full or low resolution) with its mesh data for the renderer.
pub struct PreparedPerson {
    pub model: BodyModel,
    pub shape: Shape,
    mesh: Arc<BodyMesh>,
}

impl PreparedPerson {
    pub fn load(models_dir: &Path, lowres: bool) -> Result<Self, String> {
        let file = if lowres {
            "body/anny_smpl_layout_lowres.npz"
        } else {
            "body/anny_smpl_layout.npz"
        };
        let path = models_dir.join(file);
        let model = BodyModel::load_smpl_npz(&path)
            .map_err(|e| format!("{}: {e} (run scripts/prepare-models.sh)", path.display()))?;
        let shape = Shape::zeros(model.num_shape());
        let mesh = Arc::new(BodyMesh {
            faces: model.faces().to_vec(),
            parts: (0..model.num_vertices()).map(|v| model.vertex_part(v)).collect(),
        });
        Ok(PreparedPerson { model, shape, mesh })
    }

    /// The clip's pose at `t_s`, in place (no horizontal travel): the loaded clip's root is the
    /// pelvis position (`MotionClip::load_npz` reads `pelvis_position_m`); only its height is kept.
    pub fn clip_pose(&self, clip: &MotionClip, t_s: f64) -> BodyPose {
        let mut pose = clip.sample(t_s, Playback::Loop);
        let pelvis_rest = self.model.rest_joints(&self.shape)[0];
        pose.root_translation_m.x = pelvis_rest.x;
        pose.root_translation_m.z = pelvis_rest.z;
        pose
    }

    /// The posed person in the world: standing at `ground_enu_m`, facing NED heading
    /// `heading_rad` (0 = north, π/2 = east).
    pub fn posed(&self, pose: &BodyPose, heading_rad: f64, ground_enu_m: Vector3<f64>) -> PosedPerson {
        let enu_from_model = Rot::from_axis_angle(&Vector3::z_axis(), -heading_rad) * enu_from_body_model();
        let posed = self.model.pose(pose, &self.shape);
        let to_world = |p: &Vector3<f64>| ground_enu_m + enu_from_model * p;
        let joints_enu_m: Vec<Vector3<f64>> = posed.joints_m.iter().map(to_world).collect();
        let vertices_enu_m = posed.vertices_m.iter().map(to_world).collect();
        let root_rot = pose.joint_axis_angle.first().copied().unwrap_or_else(Vector3::zeros);
        let truth = PersonTruth {
            stamp: Timestamp::from_nanos(0),
            root_position_enu_m: joints_enu_m.first().map_or([0.0; 3], |p| [p.x, p.y, p.z]),
            root_orientation: Quat::from_rot(&(enu_from_model * Rot::from_scaled_axis(root_rot))),
            pose_axis_angle: pose.joint_axis_angle.iter().map(|w| [w.x, w.y, w.z]).collect(),
            joints_enu_m: joints_enu_m.iter().map(|p| [p.x, p.y, p.z]).collect(),
            shape: self.shape.0.clone(),
        };
        PosedPerson {
            stamp_ns: 0,
            joints_enu_m,
            vertices_enu_m,
            mesh: self.mesh.clone(),
            truth,
        }
    }
}

/// Level ground at height 0.
pub fn flat_terrain() -> Terrain {
    Terrain::new(TerrainConfig {
        slope_east: 0.0,
        slope_north: 0.0,
        hill_amplitude_m: 0.0,
        hill_wavelength_m: 50.0,
    })
}

/// A camera at `eye` looking at `target` (world ENU), image rows pointing down the world up axis.
pub fn look_at(eye_enu_m: Vector3<f64>, target_enu_m: Vector3<f64>) -> CameraPose {
    let z = (target_enu_m - eye_enu_m).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    CameraPose {
        position_enu_m: eye_enu_m,
        enu_from_optical: Rot::from_rotation_matrix(&r),
    }
}

/// A view of a person: camera `distance_m` away horizontally towards `bearing_rad` (NED, from
/// the person), `height_m` above the ground, looking at the pelvis.
pub fn view_of(person: &PosedPerson, distance_m: f64, height_m: f64, bearing_rad: f64) -> CameraPose {
    let pelvis = person.joints_enu_m[0];
    let eye = Vector3::new(
        pelvis.x + distance_m * bearing_rad.sin(),
        pelvis.y + distance_m * bearing_rad.cos(),
        height_m,
    );
    look_at(eye, pelvis)
}

pub fn render_view(
    person: &PosedPerson,
    terrain: &Terrain,
    k: &Intrinsics,
    pose: &CameraPose,
    threads: usize,
) -> Rendered {
    render(&Scene::new(terrain, person), k, pose, threads)
}

/// One test view: a clip, a time, and where the camera stands.
#[derive(Debug, Clone, Copy)]
pub struct ViewSpec {
    pub clip: &'static str,
    pub t_s: f64,
    /// Where the person faces (NED heading).
    pub heading_deg: f64,
    /// Camera distance, height and bearing (from the person, NED).
    pub distance_m: f64,
    pub height_m: f64,
    pub bearing_deg: f64,
    /// Horizontal field of view of the 640×480 camera.
    pub hfov_deg: f64,
}

impl ViewSpec {
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_hfov(640, 480, self.hfov_deg.to_radians())
    }
}

/// Ground-level and raised views of walking, kicking and punching, front, three-quarter, side
/// and back, at 640×480 with a 60° lens; then the formation geometry (8 m out, 8 m up, hil's
/// default 70° camera), where the person is only ~65 px tall.
pub const TEST_VIEWS: [ViewSpec; 11] = [
    ViewSpec {
        clip: "walk",
        t_s: 0.1,
        heading_deg: 180.0,
        distance_m: 5.0,
        height_m: 1.6,
        bearing_deg: 180.0,
        hfov_deg: 60.0,
    },
    ViewSpec {
        clip: "walk",
        t_s: 0.5,
        heading_deg: 135.0,
        distance_m: 5.0,
        height_m: 2.0,
        bearing_deg: 180.0,
        hfov_deg: 60.0,
    },
    ViewSpec {
        clip: "walk",
        t_s: 0.8,
        heading_deg: 90.0,
        distance_m: 6.0,
        height_m: 1.5,
        bearing_deg: 180.0,
        hfov_deg: 60.0,
    },
    ViewSpec {
        clip: "walk",
        t_s: 0.3,
        heading_deg: 0.0,
        distance_m: 5.0,
        height_m: 1.8,
        bearing_deg: 180.0,
        hfov_deg: 60.0,
    },
    ViewSpec {
        clip: "kick",
        t_s: 0.6,
        heading_deg: 200.0,
        distance_m: 6.0,
        height_m: 2.0,
        bearing_deg: 180.0,
        hfov_deg: 60.0,
    },
    ViewSpec {
        clip: "punch",
        t_s: 0.7,
        heading_deg: 160.0,
        distance_m: 5.0,
        height_m: 1.7,
        bearing_deg: 180.0,
        hfov_deg: 60.0,
    },
    ViewSpec {
        clip: "walk",
        t_s: 0.6,
        heading_deg: 120.0,
        distance_m: 5.0,
        height_m: 5.0,
        bearing_deg: 150.0,
        hfov_deg: 60.0,
    },
    ViewSpec {
        clip: "walk",
        t_s: 0.2,
        heading_deg: 240.0,
        distance_m: 6.0,
        height_m: 6.0,
        bearing_deg: 200.0,
        hfov_deg: 60.0,
    },
    ViewSpec {
        clip: "walk",
        t_s: 0.4,
        heading_deg: 160.0,
        distance_m: 8.0,
        height_m: 8.0,
        bearing_deg: 180.0,
        hfov_deg: 70.0,
    },
    ViewSpec {
        clip: "walk",
        t_s: 0.9,
        heading_deg: 60.0,
        distance_m: 8.0,
        height_m: 8.0,
        bearing_deg: 120.0,
        hfov_deg: 70.0,
    },
    ViewSpec {
        clip: "punch",
        t_s: 0.4,
        heading_deg: 300.0,
        distance_m: 8.0,
        height_m: 8.0,
        bearing_deg: 240.0,
        hfov_deg: 70.0,
    },
];

/// Renders a view spec (clips are loaded from `<models_dir>/motion/<clip>.npz`).
pub fn render_spec(
    person: &PreparedPerson,
    models_dir: &Path,
    spec: &ViewSpec,
) -> Result<(PosedPerson, CameraPose, Rendered), String> {
    let clip_path = models_dir.join("motion").join(format!("{}.npz", spec.clip));
    let clip = MotionClip::load_npz(&clip_path)
        .map_err(|e| format!("{}: {e} (run scripts/prepare-models.sh)", clip_path.display()))?;
    let pose = person.clip_pose(&clip, spec.t_s);
    let posed = person.posed(&pose, spec.heading_deg.to_radians(), Vector3::zeros());
    let cam = view_of(&posed, spec.distance_m, spec.height_m, spec.bearing_deg.to_radians());
    let r = render_view(&posed, &flat_terrain(), &spec.intrinsics(), &cam, 2);
    Ok((posed, cam, r))
}
