//! The simulated person: an `aircap-body` model driven by a script — a zig-zag walk over the
//! terrain at 0.5–1.5 m/s, then in-place actions repeated for the rest of the run.

pub mod motion;

use std::path::Path;
use std::sync::Arc;

use aircap_body::frames::enu_from_body_model;
use aircap_body::motion::PROCEDURAL_PELVIS_HEIGHT_M;
use aircap_body::{BodyModel, BodyPart, BodyPose, MotionClip, Playback, Shape};
use aircap_protocol::frames::{Quat, Rot};
use aircap_protocol::messages::PersonTruth;
use aircap_protocol::time::Timestamp;
use nalgebra::{Vector2, Vector3};

use super::rng::{StreamRng, uniform};
use super::terrain::Terrain;
use crate::scenario::PersonConfig;
use motion::{Action, ClipSource, load_action};

/// One straight leg of the walk.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    from_xy: Vector2<f64>,
    to_xy: Vector2<f64>,
    speed_mps: f64,
    start_s: f64,
    end_s: f64,
}

impl Leg {
    /// NED heading of the leg (clockwise from north).
    fn heading_rad(&self) -> f64 {
        let d = self.to_xy - self.from_xy;
        d.x.atan2(d.y)
    }
}

/// The static mesh data shared by every rendered frame.
#[derive(Debug)]
pub struct BodyMesh {
    pub faces: Vec<[u32; 3]>,
    pub parts: Vec<BodyPart>,
}

/// The posed person at one instant, world ENU.
#[derive(Debug, Clone)]
pub struct PosedPerson {
    pub stamp_ns: i64,
    pub joints_enu_m: Vec<Vector3<f64>>,
    pub vertices_enu_m: Vec<Vector3<f64>>,
    pub mesh: Arc<BodyMesh>,
    pub truth: PersonTruth,
}

pub struct Person {
    model: BodyModel,
    shape: Shape,
    mesh: Arc<BodyMesh>,
    legs: Vec<Leg>,
    walk: MotionClip,
    actions: Vec<(Action, MotionClip)>,
    action_s: f64,
    /// Standing root height of this model minus the clips' (they are authored for the default).
    root_height_adjust_m: f64,
    terrain: Terrain,
    /// What each clip came from, for the start-up report.
    pub clip_sources: Vec<(String, ClipSource)>,
    /// Problems loading prepared clips (reported, not fatal).
    pub clip_problems: Vec<String>,
}

/// Turn smoothly over this long at each zig-zag corner.
const TURN_S: f64 = 0.8;

impl Person {
    pub fn new(
        cfg: &PersonConfig,
        terrain: Terrain,
        model: BodyModel,
        rng: &mut StreamRng,
        workspace_dir: &Path,
    ) -> Self {
        let shape = Shape::zeros(model.num_shape());
        let mesh = Arc::new(BodyMesh {
            faces: model.faces().to_vec(),
            parts: (0..model.num_vertices()).map(|v| model.vertex_part(v)).collect(),
        });
        let mut legs = Vec::new();
        let mut at = Vector2::from(cfg.start_enu_m);
        let mut t = 0.0;
        let base = cfg.zigzag_heading_deg.to_radians();
        for i in 0..cfg.zigzag_legs {
            // Alternate ±40° about the base heading: a zig-zag.
            let h = base
                + if i % 2 == 0 {
                    40f64.to_radians()
                } else {
                    -40f64.to_radians()
                };
            let to = at + cfg.zigzag_leg_m * Vector2::new(h.sin(), h.cos());
            let speed = cfg.walk_speed_min_mps + uniform(rng) * (cfg.walk_speed_max_mps - cfg.walk_speed_min_mps);
            let dur = cfg.zigzag_leg_m / speed;
            legs.push(Leg {
                from_xy: at,
                to_xy: to,
                speed_mps: speed,
                start_s: t,
                end_s: t + dur,
            });
            at = to;
            t += dur;
        }
        let mean_speed = if legs.is_empty() {
            1.0
        } else {
            legs.iter().map(|l| l.speed_mps).sum::<f64>() / legs.len() as f64
        };
        let motion_dir = cfg.motion_dir.as_ref().map(|d| {
            let p = Path::new(d);
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                workspace_dir.join(p)
            }
        });
        let mut clip_sources = vec![("walk".to_string(), ClipSource::Procedural)];
        let mut clip_problems = Vec::new();
        let mut actions = Vec::new();
        for name in &cfg.actions {
            // Names were validated with the scenario.
            let Some(a) = Action::parse(name) else { continue };
            let (clip, src, problem) = load_action(a, motion_dir.as_deref());
            clip_sources.push((a.name().to_string(), src));
            clip_problems.extend(problem);
            actions.push((a, clip));
        }
        let root_height_adjust_m = model.standing_root_height_m(&shape) - PROCEDURAL_PELVIS_HEIGHT_M;
        Person {
            model,
            shape,
            mesh,
            legs,
            walk: MotionClip::procedural_walk(mean_speed),
            actions,
            action_s: cfg.action_s,
            root_height_adjust_m,
            terrain,
            clip_sources,
            clip_problems,
        }
    }

    pub fn walk_duration_s(&self) -> f64 {
        self.legs.last().map_or(0.0, |l| l.end_s)
    }

    /// Ground position (x, y), NED heading and the body-model pose at script time `t_s`.
    fn script(&self, t_s: f64) -> (Vector2<f64>, f64, BodyPose) {
        let t_s = t_s.max(0.0);
        if let Some(i) = self.legs.iter().position(|l| t_s < l.end_s) {
            let leg = &self.legs[i];
            let u = (t_s - leg.start_s) / (leg.end_s - leg.start_s);
            let xy = leg.from_xy + (leg.to_xy - leg.from_xy) * u;
            let mut heading = leg.heading_rad();
            if i > 0 && t_s - leg.start_s < TURN_S {
                let prev = self.legs[i - 1].heading_rad();
                let w = (t_s - leg.start_s) / TURN_S;
                heading = prev + super::vehicle::dynamics::wrap_pi(heading - prev) * w;
            }
            // The clip's cadence is for the mean speed; scale time so the feet do not slide.
            let clip_speed = self.clip_speed_mps();
            let mut pose = self.walk.sample(t_s * leg.speed_mps / clip_speed, Playback::Loop);
            // The script moves the person; keep only the clip's vertical bob and sway.
            pose.root_translation_m.z = 0.0;
            return (xy, heading, pose);
        }
        let end = self.legs.last().map_or_else(Vector2::zeros, |l| l.to_xy);
        let end_heading = self.legs.last().map_or(0.0, Leg::heading_rad);
        if self.actions.is_empty() {
            let mut pose = self.walk.sample(0.0, Playback::Clamp);
            pose.root_translation_m.z = 0.0;
            return (end, end_heading, pose);
        }
        let since = t_s - self.walk_duration_s();
        let k = (since / self.action_s).floor() as usize % self.actions.len();
        let local = since - (since / self.action_s).floor() * self.action_s;
        let clip = &self.actions[k].1;
        let mut pose = clip.sample(local, Playback::Loop);
        let first = clip
            .frames
            .first()
            .map_or_else(Vector3::zeros, |f| f.root_translation_m);
        // In-place: the clip's horizontal drift is kept relative to its first frame.
        pose.root_translation_m.x -= first.x;
        pose.root_translation_m.z -= first.z;
        (end, end_heading, pose)
    }

    fn clip_speed_mps(&self) -> f64 {
        let d = self.walk.duration_s();
        match (self.walk.frames.first(), self.walk.frames.last()) {
            (Some(a), Some(b)) if d > 0.0 => ((b.root_translation_m.z - a.root_translation_m.z) / d).max(0.1),
            _ => 1.0,
        }
    }

    /// World placement and the body-model pose at script time `t_s`.
    fn placed(&self, t_s: f64) -> (Vector3<f64>, Rot, BodyPose) {
        let (xy, heading, mut pose) = self.script(t_s);
        pose.root_translation_m.y += self.root_height_adjust_m;
        let ground = Vector3::new(xy.x, xy.y, self.terrain.height_m(xy.x, xy.y));
        // A body facing NED heading ψ is the north-facing body turned by −ψ about up.
        let enu_from_model = Rot::from_axis_angle(&Vector3::z_axis(), -heading) * enu_from_body_model();
        (ground, enu_from_model, pose)
    }

    /// SMPL-24 joints only (world ENU) at script time `t_s`: cheap forward kinematics, no mesh.
    pub fn joints_enu_m(&self, t_s: f64) -> Vec<Vector3<f64>> {
        let (ground, enu_from_model, pose) = self.placed(t_s);
        self.model
            .joints(&pose, &self.shape)
            .iter()
            .map(|p| ground + enu_from_model * p)
            .collect()
    }

    /// The posed person at script time `t_s` (stamped `stamp_ns`).
    pub fn posed(&self, t_s: f64, stamp_ns: i64) -> PosedPerson {
        let (xy, heading, mut pose) = self.script(t_s);
        pose.root_translation_m.y += self.root_height_adjust_m;
        let ground = Vector3::new(xy.x, xy.y, self.terrain.height_m(xy.x, xy.y));
        // A body facing NED heading ψ is the north-facing body turned by −ψ about up.
        let enu_from_model = Rot::from_axis_angle(&Vector3::z_axis(), -heading) * enu_from_body_model();
        let posed = self.model.pose(&pose, &self.shape);
        let to_world = |p: &Vector3<f64>| ground + enu_from_model * p;
        let joints_enu_m: Vec<Vector3<f64>> = posed.joints_m.iter().map(to_world).collect();
        let vertices_enu_m = posed.vertices_m.iter().map(to_world).collect();
        let root_rot = pose.joint_axis_angle.first().copied().unwrap_or_else(Vector3::zeros);
        let enu_from_pelvis = enu_from_model * Rot::from_scaled_axis(root_rot);
        let truth = PersonTruth {
            stamp: Timestamp::from_nanos(stamp_ns),
            root_position_enu_m: joints_enu_m.first().copied().unwrap_or(ground).into(),
            root_orientation: Quat::from_rot(&enu_from_pelvis),
            pose_axis_angle: pose.joint_axis_angle.iter().map(|w| [w.x, w.y, w.z]).collect(),
            joints_enu_m: joints_enu_m.iter().map(|p| [p.x, p.y, p.z]).collect(),
            shape: self.shape.0.clone(),
        };
        PosedPerson {
            stamp_ns,
            joints_enu_m,
            vertices_enu_m,
            mesh: self.mesh.clone(),
            truth,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::TerrainConfig;
    use crate::world::rng::stream_rng;

    fn person(cfg: &PersonConfig) -> Person {
        let terrain = Terrain::new(TerrainConfig::default());
        Person::new(
            cfg,
            terrain,
            BodyModel::embedded_default(),
            &mut stream_rng(1, "person", 0),
            Path::new("/nonexistent"),
        )
    }

    #[test]
    fn walks_a_zigzag_at_the_configured_speeds_and_stands_on_the_ground() {
        let cfg = PersonConfig::default();
        let p = person(&cfg);
        assert_eq!(p.legs.len(), 4);
        for l in &p.legs {
            assert!((0.5..=1.5).contains(&l.speed_mps));
        }
        // Alternating headings: zig-zag.
        assert!((p.legs[0].heading_rad() - p.legs[1].heading_rad()).abs() > 1.0);
        let terrain = Terrain::new(TerrainConfig::default());
        let mut last_root: Option<Vector3<f64>> = None;
        for i in 0..200 {
            let t = i as f64 * 0.25;
            let pp = p.posed(t, 0);
            assert_eq!(pp.joints_enu_m.len(), 24);
            let lowest = pp
                .vertices_enu_m
                .iter()
                .map(|v| v.z - terrain.height_m(v.x, v.y))
                .fold(f64::INFINITY, f64::min);
            assert!(
                lowest > -0.15 && lowest < 0.25,
                "feet {lowest} m from the ground at t={t}"
            );
            let head = pp.joints_enu_m[15];
            let pelvis = pp.joints_enu_m[0];
            assert!(head.z > pelvis.z + 0.3, "head above pelvis");
            if let Some(prev) = last_root {
                // Nobody moves faster than 1.5 m/s (plus the gait sway).
                assert!((pelvis - prev).xy().norm() / 0.25 < 2.0);
            }
            last_root = Some(pelvis);
        }
    }

    #[test]
    fn faces_forward_along_the_walk() {
        let p = person(&PersonConfig::default());
        let pp = p.posed(2.0, 0);
        let leg = p.legs[0];
        let dir = (leg.to_xy - leg.from_xy).normalize();
        // The body-model z axis (facing) maps to the walking direction.
        let facing = pp.truth.root_orientation.to_rot().unwrap() * Vector3::z();
        assert!(facing.x * dir.x + facing.y * dir.y > 0.8, "{facing:?} vs {dir:?}");
    }
}
