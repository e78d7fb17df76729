//! The embedded default body: a procedural anthropometric body in the SMPL-24 topology.
//!
//! Rest pose: SMPL's T-pose, standing on the floor y = 0, facing +z. The mesh is one closed
//! ellipsoid per bone (and per end segment: head, hands, feet), each skinned to the joint that
//! drives it with blending toward the neighbouring joints near its ends. Shape β (10 components)
//! are bone-length and girth factors; the model is their linearisation at β = 0, so it is an
//! ordinary SMPL-format model (template + linear shape directions).

use nalgebra::{DMatrix, Vector3};

use crate::joints::*;
use crate::model::{BodyModel, BodyPart};

/// Names of the shape components, in β order.
pub const SHAPE_COMPONENTS: [&str; 10] = [
    "stature",
    "girth",
    "leg_length",
    "arm_length",
    "torso_length",
    "shoulder_width",
    "hip_width",
    "belly",
    "limb_girth",
    "head_size",
];
/// Relative change of a length per unit of its β component.
const LENGTH_PER_UNIT: f64 = 0.04;
/// Relative change of a radius per unit of its β component.
const GIRTH_PER_UNIT: f64 = 0.08;

/// Rest joint positions relative to the pelvis (metres, SMPL-like neutral T-pose, left side).
fn rest_offsets_left() -> [(usize, [f64; 3]); 24] {
    [
        (PELVIS, [0.0, 0.0, 0.0]),
        (L_HIP, [0.06, -0.09, 0.0]),
        (R_HIP, [-0.06, -0.09, 0.0]),
        (SPINE1, [0.0, 0.11, -0.02]),
        (L_KNEE, [0.1, -0.47, 0.0]),
        (R_KNEE, [-0.1, -0.47, 0.0]),
        (SPINE2, [0.0, 0.245, -0.01]),
        (L_ANKLE, [0.09, -0.87, -0.04]),
        (R_ANKLE, [-0.09, -0.87, -0.04]),
        (SPINE3, [0.0, 0.30, 0.0]),
        (L_FOOT, [0.12, -0.925, 0.08]),
        (R_FOOT, [-0.12, -0.925, 0.08]),
        (NECK, [0.0, 0.51, -0.03]),
        (L_COLLAR, [0.075, 0.42, -0.01]),
        (R_COLLAR, [-0.075, 0.42, -0.01]),
        (HEAD, [0.0, 0.58, 0.02]),
        (L_SHOULDER, [0.175, 0.44, -0.02]),
        (R_SHOULDER, [-0.175, 0.44, -0.02]),
        (L_ELBOW, [0.43, 0.42, -0.04]),
        (R_ELBOW, [-0.43, 0.42, -0.04]),
        (L_WRIST, [0.68, 0.43, -0.04]),
        (R_WRIST, [-0.68, 0.43, -0.04]),
        (L_HAND, [0.76, 0.42, -0.05]),
        (R_HAND, [-0.76, 0.42, -0.05]),
    ]
}

/// Height of the pelvis above the floor at β = 0 (soles at y = 0).
pub const PELVIS_HEIGHT_M: f64 = 0.965;

/// Scale factors derived from β.
struct Factors {
    stature: f64,
    girth: f64,
    leg: f64,
    arm: f64,
    torso: f64,
    shoulder: f64,
    hip: f64,
    belly: f64,
    limb_girth: f64,
    head: f64,
}

impl Factors {
    fn new(beta: &[f64; 10]) -> Self {
        let l = |k: usize| 1.0 + LENGTH_PER_UNIT * beta[k];
        let g = |k: usize| 1.0 + GIRTH_PER_UNIT * beta[k];
        Factors {
            stature: l(0),
            girth: g(1),
            leg: l(2),
            arm: l(3),
            torso: l(4),
            shoulder: l(5),
            hip: l(6),
            belly: g(7),
            limb_girth: g(8),
            head: l(9),
        }
    }

    /// Per-axis scale of the bone from `parent` to `child`.
    fn bone_scale(&self, child: usize) -> Vector3<f64> {
        let s = self.stature;
        let v = match child {
            L_HIP | R_HIP => Vector3::new(self.hip, 1.0, 1.0),
            L_KNEE | R_KNEE | L_ANKLE | R_ANKLE => Vector3::repeat(self.leg),
            SPINE1 | SPINE2 | SPINE3 | NECK => Vector3::repeat(self.torso),
            L_COLLAR | R_COLLAR => Vector3::new(self.shoulder, self.torso, 1.0),
            L_SHOULDER | R_SHOULDER => Vector3::new(self.shoulder, 1.0, 1.0),
            L_ELBOW | R_ELBOW | L_WRIST | R_WRIST | L_HAND | R_HAND => Vector3::repeat(self.arm),
            HEAD => Vector3::repeat(self.head),
            _ => Vector3::repeat(1.0),
        };
        v * s
    }
}

fn joints_for(f: &Factors) -> Vec<Vector3<f64>> {
    let rest: Vec<Vector3<f64>> = rest_offsets_left().iter().map(|(_, o)| Vector3::from(*o)).collect();
    let mut out = vec![Vector3::zeros(); 24];
    for j in 0..24 {
        out[j] = match SMPL24_PARENTS[j] {
            None => Vector3::zeros(),
            Some(p) => out[p] + f.bone_scale(j).component_mul(&(rest[j] - rest[p])),
        };
    }
    // Stand on the floor: the pelvis height scales with the legs.
    let lift = Vector3::new(0.0, PELVIS_HEIGHT_M * f.stature * (1.0 + (f.leg - 1.0) * 0.95), 0.0);
    out.iter().map(|j| j + lift).collect()
}

/// One ellipsoid of the mesh.
struct Segment {
    driver: usize,
    /// Joint blended in near `end_a` / `end_b` (None: rigid end).
    blend_a: Option<usize>,
    blend_b: Option<usize>,
    end_a: Vector3<f64>,
    end_b: Vector3<f64>,
    /// Cross-section radii along the two directions perpendicular to the segment.
    radius_u_m: f64,
    radius_v_m: f64,
    part: BodyPart,
}

fn segments_for(j: &[Vector3<f64>], f: &Factors) -> Vec<Segment> {
    let g = f.girth * f.stature;
    let limb = g * f.limb_girth;
    let torso = g * f.belly;
    let mut segs = Vec::new();
    let mut bone = |driver: usize, child: usize, ru: f64, rv: f64, part: BodyPart| {
        segs.push(Segment {
            driver,
            blend_a: SMPL24_PARENTS[driver],
            blend_b: Some(child),
            end_a: j[driver],
            end_b: j[child],
            radius_u_m: ru,
            radius_v_m: rv,
            part,
        });
    };
    // Torso (u ≈ depth, v ≈ width for vertical bones).
    bone(PELVIS, SPINE1, 0.11 * torso, 0.16 * torso, BodyPart::Trousers);
    bone(PELVIS, L_HIP, 0.10 * torso, 0.09 * torso, BodyPart::Trousers);
    bone(PELVIS, R_HIP, 0.10 * torso, 0.09 * torso, BodyPart::Trousers);
    bone(SPINE1, SPINE2, 0.11 * torso, 0.15 * torso, BodyPart::Shirt);
    bone(SPINE2, SPINE3, 0.11 * torso, 0.16 * torso, BodyPart::Shirt);
    bone(SPINE3, NECK, 0.09 * g, 0.13 * g, BodyPart::Shirt);
    bone(SPINE3, L_COLLAR, 0.07 * g, 0.07 * g, BodyPart::Shirt);
    bone(SPINE3, R_COLLAR, 0.07 * g, 0.07 * g, BodyPart::Shirt);
    bone(NECK, HEAD, 0.05 * g, 0.05 * g, BodyPart::Skin);
    // Legs.
    bone(L_HIP, L_KNEE, 0.075 * limb, 0.075 * limb, BodyPart::Trousers);
    bone(R_HIP, R_KNEE, 0.075 * limb, 0.075 * limb, BodyPart::Trousers);
    bone(L_KNEE, L_ANKLE, 0.05 * limb, 0.05 * limb, BodyPart::Trousers);
    bone(R_KNEE, R_ANKLE, 0.05 * limb, 0.05 * limb, BodyPart::Trousers);
    bone(L_ANKLE, L_FOOT, 0.04 * g, 0.045 * g, BodyPart::Shoes);
    bone(R_ANKLE, R_FOOT, 0.04 * g, 0.045 * g, BodyPart::Shoes);
    // Arms.
    bone(L_COLLAR, L_SHOULDER, 0.06 * g, 0.06 * g, BodyPart::Shirt);
    bone(R_COLLAR, R_SHOULDER, 0.06 * g, 0.06 * g, BodyPart::Shirt);
    bone(L_SHOULDER, L_ELBOW, 0.05 * limb, 0.05 * limb, BodyPart::Shirt);
    bone(R_SHOULDER, R_ELBOW, 0.05 * limb, 0.05 * limb, BodyPart::Shirt);
    bone(L_ELBOW, L_WRIST, 0.04 * limb, 0.04 * limb, BodyPart::Skin);
    bone(R_ELBOW, R_WRIST, 0.04 * limb, 0.04 * limb, BodyPart::Skin);
    bone(L_WRIST, L_HAND, 0.02 * g, 0.035 * g, BodyPart::Skin);
    bone(R_WRIST, R_HAND, 0.02 * g, 0.035 * g, BodyPart::Skin);
    // End segments driven by the leaf joints.
    let mut end = |driver: usize, a: Vector3<f64>, b: Vector3<f64>, ru: f64, rv: f64, part: BodyPart| {
        segs.push(Segment {
            driver,
            blend_a: SMPL24_PARENTS[driver],
            blend_b: None,
            end_a: a,
            end_b: b,
            radius_u_m: ru,
            radius_v_m: rv,
            part,
        });
    };
    let hs = f.head * f.stature;
    end(
        HEAD,
        j[HEAD] + Vector3::new(0.0, -0.05, 0.01) * hs,
        j[HEAD] + Vector3::new(0.0, 0.2, 0.0) * hs,
        0.1 * hs,
        0.085 * hs,
        BodyPart::Hair,
    );
    let hand = |w: usize, h: usize| j[h] + (j[h] - j[w]).normalize() * 0.09 * f.arm * f.stature;
    end(
        L_HAND,
        j[L_HAND],
        hand(L_WRIST, L_HAND),
        0.018 * g,
        0.04 * g,
        BodyPart::Skin,
    );
    end(
        R_HAND,
        j[R_HAND],
        hand(R_WRIST, R_HAND),
        0.018 * g,
        0.04 * g,
        BodyPart::Skin,
    );
    let toe = Vector3::new(0.0, 0.0, 0.07 * f.stature);
    end(L_FOOT, j[L_FOOT], j[L_FOOT] + toe, 0.03 * g, 0.045 * g, BodyPart::Shoes);
    end(R_FOOT, j[R_FOOT], j[R_FOOT] + toe, 0.03 * g, 0.045 * g, BodyPart::Shoes);
    segs
}

/// Rings and points per ring of each ellipsoid.
const RINGS: usize = 9;
const SECTORS: usize = 12;

struct Mesh {
    vertices: Vec<Vector3<f64>>,
    faces: Vec<[u32; 3]>,
    weights: Vec<Vec<(usize, f64)>>,
    parts: Vec<BodyPart>,
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

fn mesh_for(j: &[Vector3<f64>], f: &Factors) -> Mesh {
    let mut m = Mesh {
        vertices: Vec::new(),
        faces: Vec::new(),
        weights: Vec::new(),
        parts: Vec::new(),
    };
    for s in segments_for(j, f) {
        let axis = s.end_b - s.end_a;
        let len = axis.norm().max(1e-6);
        let d = axis / len;
        let reference = if d.z.abs() < 0.9 { Vector3::z() } else { Vector3::x() };
        let u = (reference - d * reference.dot(&d)).normalize();
        let v = d.cross(&u);
        // The ellipsoid overhangs both ends a little so neighbouring segments overlap at joints.
        let centre = 0.5 * (s.end_a + s.end_b);
        let half = 0.5 * len + 0.3 * s.radius_u_m.min(s.radius_v_m);
        let base = m.vertices.len() as u32;
        let push = |p: Vector3<f64>, t: f64, m: &mut Mesh| {
            let mut w = vec![(s.driver, 1.0)];
            if let Some(a) = s.blend_a {
                let wa = 0.5 * (1.0 - smoothstep(t / 0.3));
                if wa > 0.0 {
                    w.push((a, wa));
                }
            }
            if let Some(b) = s.blend_b {
                let wb = 0.5 * smoothstep((t - 0.7) / 0.3);
                if wb > 0.0 {
                    w.push((b, wb));
                }
            }
            let total: f64 = w.iter().map(|x| x.1).sum();
            for x in &mut w {
                x.1 /= total;
            }
            m.weights.push(w);
            m.vertices.push(p);
            let part = if s.part == BodyPart::Hair && (p - s.end_a).dot(&d) < 0.55 * len {
                BodyPart::Skin
            } else {
                s.part
            };
            m.parts.push(part);
        };
        // Pole at end_a, rings, pole at end_b.
        push(centre - d * half, 0.0, &mut m);
        for r in 1..=RINGS {
            let phi = std::f64::consts::PI * r as f64 / (RINGS + 1) as f64;
            let along = -half * phi.cos();
            let t = ((along + half) / (2.0 * half)).clamp(0.0, 1.0);
            for k in 0..SECTORS {
                let a = 2.0 * std::f64::consts::PI * k as f64 / SECTORS as f64;
                let p = centre + d * along + phi.sin() * (u * s.radius_u_m * a.cos() + v * s.radius_v_m * a.sin());
                push(p, t, &mut m);
            }
        }
        push(centre + d * half, 1.0, &mut m);
        let ring = |r: usize, k: usize| base + 1 + (r * SECTORS + k % SECTORS) as u32;
        let last = base + 1 + (RINGS * SECTORS) as u32;
        for k in 0..SECTORS {
            m.faces.push([base, ring(0, k + 1), ring(0, k)]);
            m.faces.push([last, ring(RINGS - 1, k), ring(RINGS - 1, k + 1)]);
        }
        for r in 0..RINGS - 1 {
            for k in 0..SECTORS {
                m.faces.push([ring(r, k), ring(r, k + 1), ring(r + 1, k + 1)]);
                m.faces.push([ring(r, k), ring(r + 1, k + 1), ring(r + 1, k)]);
            }
        }
    }
    m
}

/// Builds the embedded default model.
pub fn embedded_default() -> BodyModel {
    let zero = [0.0; 10];
    let f0 = Factors::new(&zero);
    let joint_template = joints_for(&f0);
    let mesh = mesh_for(&joint_template, &f0);
    let nv = mesh.vertices.len();
    let ns = SHAPE_COMPONENTS.len();
    let mut shapedirs = vec![DMatrix::zeros(3, ns); nv];
    let mut joint_shapedirs = vec![DMatrix::zeros(3, ns); 24];
    // Central differences of the generator: the model is its linearisation at β = 0.
    for k in 0..ns {
        let mut bp = zero;
        bp[k] = 1.0;
        let mut bm = zero;
        bm[k] = -1.0;
        let (fp, fm) = (Factors::new(&bp), Factors::new(&bm));
        let (jp, jm) = (joints_for(&fp), joints_for(&fm));
        let (mp, mm) = (mesh_for(&jp, &fp), mesh_for(&jm, &fm));
        for (i, d) in joint_shapedirs.iter_mut().enumerate() {
            d.set_column(k, &(0.5 * (jp[i] - jm[i])));
        }
        for (i, d) in shapedirs.iter_mut().enumerate() {
            d.set_column(k, &(0.5 * (mp.vertices[i] - mm.vertices[i])));
        }
    }
    BodyModel {
        name: "embedded-default".to_string(),
        joint_names: SMPL24_NAMES.iter().map(|s| s.to_string()).collect(),
        parents: SMPL24_PARENTS.to_vec(),
        v_template: mesh.vertices,
        shapedirs,
        posedirs: None,
        faces: mesh.faces,
        weights: mesh.weights,
        joint_template,
        joint_shapedirs,
        vertex_parts: mesh.parts,
        // No mesh regressors: keypoints keep the anthropometric joint-frame offsets.
        landmark_regressors: Vec::new(),
        num_shape: ns,
    }
}
