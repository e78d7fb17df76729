//! GLB (binary glTF 2.0) export of the fitted motion: the body model's mesh at the fitted shape,
//! skinned to its joint hierarchy, with one animation (root translation, every joint's local
//! rotation) keyed at the fitted frames' own times. Blender, Unity, three.js and every glTF
//! viewer import it as a moving, skinned body.
//!
//! Frame: glTF is Y up, right-handed, metres — the body-model frame itself (x = the body's
//! left at zero heading = west, y = up, z = north; `aircap_body::frames`), so nothing is
//! converted here. Linear blend skinning maps onto glTF's exactly: joint node j carries the
//! rest offset to its parent and the fitted local rotation, its inverse bind matrix is the
//! translation by −rest_j, and `G_j·(v − rest_j) + p_j` is what a viewer computes. The model's
//! pose-corrective blend shapes (SMPL `posedirs`) are not exported: glTF would need 207 morph
//! targets driven per frame; the embedded default has none.
//!
//! Pure: data in, bytes out (the job writes the file).

use std::borrow::Cow;
use std::collections::BTreeMap;

use aircap_body::{BodyModel, Shape};
use gltf::json;
use json::validation::Checked::Valid;
use json::validation::USize64;
use nalgebra::{UnitQuaternion, Vector3};

use super::bvh::TimedPose;

/// glTF's per-vertex influence limit for one `JOINTS_0`/`WEIGHTS_0` pair.
const MAX_INFLUENCES: usize = 4;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GlbError {
    #[error("no fitted frames to animate")]
    NoFrames,
    #[error("frame times must increase strictly: frame {index} at {time_s} s")]
    TimesNotIncreasing { index: usize, time_s: f64 },
    #[error("frame {index} has a non-finite value (time, root or a joint rotation)")]
    NotFinite { index: usize },
    #[error("the body model has {joints} joints: GLB joint indices are 16-bit")]
    TooManyJoints { joints: usize },
    #[error("the GLB would be {bytes} bytes: over glTF's 4 GiB limit")]
    TooLarge { bytes: usize },
    #[error("GLB serialisation: {0}")]
    Serialise(String),
}

/// What the exporter wrote, for the report.
#[derive(Debug, Clone, PartialEq)]
pub struct GlbStats {
    pub vertices: usize,
    pub triangles: usize,
    pub joints: usize,
    pub keyframes: usize,
    /// Vertices whose skinning weights were cut to the four largest (renormalised).
    pub truncated_influences: usize,
}

/// The GLB bytes of `poses` (sorted, strictly increasing `time_s`) on `model` at `shape`.
pub fn write_glb(model: &BodyModel, shape: &Shape, poses: &[TimedPose]) -> Result<(Vec<u8>, GlbStats), GlbError> {
    check_poses(poses)?;
    let nj = model.num_joints();
    if nj > u16::MAX as usize {
        return Err(GlbError::TooManyJoints { joints: nj });
    }
    let rest = model.rest_joints(shape);
    let vertices = model.shaped_vertices(shape);
    let mut b = Builder::default();

    // --- mesh
    let positions: Vec<[f32; 3]> = vertices.iter().map(f32x3).collect();
    let (min, max) = bounds(&positions);
    let pos = b.accessor(
        bytes_of(&positions),
        positions.len(),
        json::accessor::ComponentType::F32,
        json::accessor::Type::Vec3,
        Some(json::buffer::Target::ArrayBuffer),
        Some((min.to_vec(), max.to_vec())),
    );
    let normals = vertex_normals(&vertices, model.faces());
    let nrm = b.accessor(
        bytes_of(&normals),
        normals.len(),
        json::accessor::ComponentType::F32,
        json::accessor::Type::Vec3,
        Some(json::buffer::Target::ArrayBuffer),
        None,
    );
    let (joints, weights, truncated_influences) = influences(model, vertices.len());
    let jnt = b.accessor(
        bytes_of(&joints),
        joints.len(),
        json::accessor::ComponentType::U16,
        json::accessor::Type::Vec4,
        Some(json::buffer::Target::ArrayBuffer),
        None,
    );
    let wgt = b.accessor(
        bytes_of(&weights),
        weights.len(),
        json::accessor::ComponentType::F32,
        json::accessor::Type::Vec4,
        Some(json::buffer::Target::ArrayBuffer),
        None,
    );
    let indices: Vec<u32> = model.faces().iter().flatten().copied().collect();
    let idx = b.accessor(
        bytes_of(&indices),
        indices.len(),
        json::accessor::ComponentType::U32,
        json::accessor::Type::Scalar,
        Some(json::buffer::Target::ElementArrayBuffer),
        None,
    );
    let material = b.root.push(json::Material {
        name: Some("skin".into()),
        double_sided: true,
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_factor: json::material::PbrBaseColorFactor([0.80, 0.62, 0.50, 1.0]),
            metallic_factor: json::material::StrengthFactor(0.0),
            roughness_factor: json::material::StrengthFactor(0.8),
            ..Default::default()
        },
        ..Default::default()
    });
    let attributes = BTreeMap::from([
        (Valid(json::mesh::Semantic::Positions), pos),
        (Valid(json::mesh::Semantic::Normals), nrm),
        (Valid(json::mesh::Semantic::Joints(0)), jnt),
        (Valid(json::mesh::Semantic::Weights(0)), wgt),
    ]);
    let mesh = b.root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        name: Some(model.name().to_string()),
        primitives: vec![json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(idx),
            material: Some(material),
            mode: Valid(json::mesh::Mode::Triangles),
            targets: None,
        }],
        weights: None,
    });

    // --- skeleton: node j+1 is joint j; static offsets, the first frame's pose as the default.
    let first = &poses[0].pose;
    let parents = model.parents();
    let names = model.joint_names();
    let joint_node = |j: usize| json::Index::<json::Node>::new(j as u32 + 1);
    let body_node = b.root.push(json::Node {
        mesh: Some(mesh),
        skin: Some(json::Index::new(0)),
        name: Some("body".into()),
        ..Default::default()
    });
    for j in 0..nj {
        let children: Vec<_> = (0..nj).filter(|&c| parents[c] == Some(j)).map(joint_node).collect();
        let translation = match parents[j] {
            None => first.root_translation_m,
            Some(p) => rest[j] - rest[p],
        };
        let node = b.root.push(json::Node {
            name: Some(names.get(j).cloned().unwrap_or_else(|| format!("joint{j}"))),
            translation: Some(f32x3(&translation)),
            rotation: Some(json::scene::UnitQuaternion(quat_xyzw(&first.rotation(j)))),
            children: (!children.is_empty()).then_some(children),
            ..Default::default()
        });
        debug_assert_eq!(node, joint_node(j));
    }
    let roots: Vec<_> = (0..nj).filter(|&j| parents[j].is_none()).map(joint_node).collect();
    let ibm: Vec<[f32; 16]> = rest.iter().map(inverse_bind).collect();
    let ibm = b.accessor(
        bytes_of(&ibm),
        nj,
        json::accessor::ComponentType::F32,
        json::accessor::Type::Mat4,
        None,
        None,
    );
    b.root.push(json::Skin {
        extensions: None,
        extras: Default::default(),
        inverse_bind_matrices: Some(ibm),
        joints: (0..nj).map(joint_node).collect(),
        name: Some("skeleton".into()),
        skeleton: roots.first().copied(),
    });

    // --- animation: LINEAR samplers on the fitted frames' own (irregular) times.
    let times: Vec<f32> = poses.iter().map(|p| p.time_s as f32).collect();
    let input = b.accessor(
        bytes_of(&times),
        times.len(),
        json::accessor::ComponentType::F32,
        json::accessor::Type::Scalar,
        None,
        Some((vec![times[0]], vec![times[times.len() - 1]])),
    );
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    let mut channel = |b: &mut Builder, node: json::Index<json::Node>, path, bytes: Vec<u8>, ty| {
        let output = b.accessor(bytes, poses.len(), json::accessor::ComponentType::F32, ty, None, None);
        samplers.push(json::animation::Sampler {
            extensions: None,
            extras: Default::default(),
            input,
            interpolation: Valid(json::animation::Interpolation::Linear),
            output,
        });
        channels.push(json::animation::Channel {
            sampler: json::Index::new(samplers.len() as u32 - 1),
            target: json::animation::Target {
                extensions: None,
                extras: Default::default(),
                node,
                path: Valid(path),
            },
            extensions: None,
            extras: Default::default(),
        });
    };
    for &r in &roots {
        let tr: Vec<[f32; 3]> = poses.iter().map(|p| f32x3(&p.pose.root_translation_m)).collect();
        channel(
            &mut b,
            r,
            json::animation::Property::Translation,
            bytes_of(&tr),
            json::accessor::Type::Vec3,
        );
    }
    for j in 0..nj {
        let mut q: Vec<[f32; 4]> = poses.iter().map(|p| quat_xyzw(&p.pose.rotation(j))).collect();
        hemisphere_continuous(&mut q);
        channel(
            &mut b,
            joint_node(j),
            json::animation::Property::Rotation,
            bytes_of(&q),
            json::accessor::Type::Vec4,
        );
    }
    b.root.push(json::Animation {
        extensions: None,
        extras: Default::default(),
        channels,
        name: Some("fitted motion".into()),
        samplers,
    });

    let mut scene_nodes = vec![body_node];
    scene_nodes.extend(roots);
    let scene = b.root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: Some("capture".into()),
        nodes: scene_nodes,
    });
    b.root.scene = Some(scene);
    b.root.asset.generator = Some(format!("aircap-gs fit {}", env!("CARGO_PKG_VERSION")));
    let stats = GlbStats {
        vertices: vertices.len(),
        triangles: model.faces().len(),
        joints: nj,
        keyframes: poses.len(),
        truncated_influences,
    };
    Ok((b.finish()?, stats))
}

fn check_poses(poses: &[TimedPose]) -> Result<(), GlbError> {
    if poses.is_empty() {
        return Err(GlbError::NoFrames);
    }
    for (i, p) in poses.iter().enumerate() {
        let finite = p.time_s.is_finite()
            && p.pose.root_translation_m.iter().all(|x| x.is_finite())
            && p.pose.joint_axis_angle.iter().flatten().all(|x| x.is_finite());
        if !finite {
            return Err(GlbError::NotFinite { index: i });
        }
        // Strictly increasing in f32 too: that is what the file stores.
        if i > 0 && (p.time_s as f32) <= (poses[i - 1].time_s as f32) {
            return Err(GlbError::TimesNotIncreasing {
                index: i,
                time_s: p.time_s,
            });
        }
    }
    Ok(())
}

/// Accumulates the binary chunk and the JSON document.
#[derive(Default)]
struct Builder {
    root: json::Root,
    bin: Vec<u8>,
}

impl Builder {
    /// One buffer view per accessor, each 4-byte aligned (every component here is ≥ 2 bytes and
    /// every element a multiple of 4: no stride needed).
    fn accessor(
        &mut self,
        bytes: Vec<u8>,
        count: usize,
        component: json::accessor::ComponentType,
        ty: json::accessor::Type,
        target: Option<json::buffer::Target>,
        min_max: Option<(Vec<f32>, Vec<f32>)>,
    ) -> json::Index<json::Accessor> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        let len = bytes.len();
        self.bin.extend_from_slice(&bytes);
        let view = self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(len),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        });
        let (min, max) = match min_max {
            Some((a, b)) => (Some(json::Value::from(a)), Some(json::Value::from(b))),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(ty),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    fn finish(mut self) -> Result<Vec<u8>, GlbError> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.root.push(json::Buffer {
            byte_length: USize64::from(self.bin.len()),
            name: None,
            uri: None,
            extensions: None,
            extras: Default::default(),
        });
        let text = json::serialize::to_string(&self.root).map_err(|e| GlbError::Serialise(e.to_string()))?;
        let total = 12 + 8 + text.len().next_multiple_of(4) + 8 + self.bin.len();
        if total > u32::MAX as usize {
            return Err(GlbError::TooLarge { bytes: total });
        }
        let glb = gltf::binary::Glb {
            header: gltf::binary::Header {
                magic: *b"glTF",
                version: 2,
                length: total as u32,
            },
            json: Cow::Owned(text.into_bytes()),
            bin: Some(Cow::Owned(self.bin)),
        };
        let mut out = Vec::with_capacity(total);
        glb.to_writer(&mut out)
            .map_err(|e| GlbError::Serialise(e.to_string()))?;
        Ok(out)
    }
}

fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Little-endian bytes of glTF's element types (glTF buffers are little-endian whatever the host).
trait LeBytes {
    fn put(&self, out: &mut Vec<u8>);
}

impl LeBytes for f32 {
    fn put(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl LeBytes for u32 {
    fn put(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl LeBytes for u16 {
    fn put(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl<T: LeBytes, const N: usize> LeBytes for [T; N] {
    fn put(&self, out: &mut Vec<u8>) {
        for x in self {
            x.put(out);
        }
    }
}

fn bytes_of<T: LeBytes>(items: &[T]) -> Vec<u8> {
    let mut out = Vec::with_capacity(std::mem::size_of_val(items));
    for x in items {
        x.put(&mut out);
    }
    out
}

fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    (min, max)
}

/// glTF quaternion order (x, y, z, w) of a local axis-angle rotation.
fn quat_xyzw(axis_angle: &Vector3<f64>) -> [f32; 4] {
    let q = UnitQuaternion::from_scaled_axis(*axis_angle);
    [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
}

/// q and −q are the same rotation, but LINEAR interpolation between opposite signs takes the
/// long way round: keep consecutive keys in one hemisphere.
fn hemisphere_continuous(q: &mut [[f32; 4]]) {
    for i in 1..q.len() {
        let dot: f32 = (0..4).map(|k| q[i][k] * q[i - 1][k]).sum();
        if dot < 0.0 {
            for x in &mut q[i] {
                *x = -*x;
            }
        }
    }
}

/// Column-major translation by −rest (the joint's bind pose has no rotation).
fn inverse_bind(rest: &Vector3<f64>) -> [f32; 16] {
    let mut m = [0.0f32; 16];
    m[0] = 1.0;
    m[5] = 1.0;
    m[10] = 1.0;
    m[15] = 1.0;
    m[12] = -rest.x as f32;
    m[13] = -rest.y as f32;
    m[14] = -rest.z as f32;
    m
}

/// Area-weighted vertex normals (unit length, as glTF requires; an isolated vertex gets +y).
fn vertex_normals(vertices: &[Vector3<f64>], faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut n = vec![Vector3::<f64>::zeros(); vertices.len()];
    for f in faces {
        let [a, b, c] = f.map(|i| i as usize);
        if a.max(b).max(c) >= vertices.len() {
            continue;
        }
        let w = (vertices[b] - vertices[a]).cross(&(vertices[c] - vertices[a]));
        for i in [a, b, c] {
            n[i] += w;
        }
    }
    n.iter()
        .map(|v| {
            let len = v.norm();
            if len > 1e-12 {
                f32x3(&(v / len))
            } else {
                [0.0, 1.0, 0.0]
            }
        })
        .collect()
}

/// `JOINTS_0` / `WEIGHTS_0`: the four largest influences of each vertex, renormalised to sum to
/// one; unused slots are joint 0 with weight 0.
fn influences(model: &BodyModel, n_vertices: usize) -> (Vec<[u16; 4]>, Vec<[f32; 4]>, usize) {
    let mut joints = Vec::with_capacity(n_vertices);
    let mut weights = Vec::with_capacity(n_vertices);
    let mut truncated = 0;
    for v in 0..n_vertices {
        let mut ws: Vec<(usize, f64)> = model
            .skinning_weights(v)
            .iter()
            .copied()
            .filter(|w| w.1 > 0.0)
            .collect();
        ws.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        if ws.len() > MAX_INFLUENCES {
            truncated += 1;
            ws.truncate(MAX_INFLUENCES);
        }
        let total: f64 = ws.iter().map(|w| w.1).sum();
        let mut j = [0u16; 4];
        let mut w = [0.0f32; 4];
        if total > 0.0 {
            for (k, &(jj, ww)) in ws.iter().enumerate() {
                j[k] = jj as u16;
                w[k] = (ww / total) as f32;
            }
            // f32 rounding: make the sum exactly representable as 1 within glTF's tolerance.
            let s: f32 = w.iter().sum();
            w[0] += 1.0 - s;
        } else {
            w[0] = 1.0;
        }
        joints.push(j);
        weights.push(w);
    }
    (joints, weights, truncated)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_body::BodyPose;
    use nalgebra::{Matrix4, Point3};

    fn motion(model: &BodyModel) -> Vec<TimedPose> {
        (0..12)
            .map(|k| {
                let t = k as f64;
                let mut pose = BodyPose::rest(model.num_joints());
                pose.root_translation_m = Vector3::new(0.3 * t, 0.9 + 0.01 * t, -0.2 * t);
                for (j, w) in pose.joint_axis_angle.iter_mut().enumerate() {
                    // Large rotations too: 2.8 rad crosses the quaternion hemisphere between keys.
                    *w = Vector3::new(0.2 * (t + j as f64).sin(), 0.1 * t, 0.05 * j as f64)
                        * if j == 3 { 14.0 } else { 1.0 };
                }
                // Irregular frame times, as fitted frames come.
                TimedPose {
                    time_s: 5.0 + 0.04 * t + 0.003 * (t * t),
                    pose,
                }
            })
            .collect()
    }

    fn shape(model: &BodyModel) -> Shape {
        let mut s = Shape::zeros(model.num_shape());
        for (i, b) in s.0.iter_mut().enumerate() {
            *b = 0.5 - 0.2 * i as f64;
        }
        s
    }

    /// Reads an accessor of f32 components back through the gltf crate's own reader.
    fn floats(doc: &gltf::Document, blob: &[u8], accessor: usize) -> Vec<f32> {
        let a = doc.accessors().nth(accessor).unwrap();
        let view = a.view().unwrap();
        let start = view.offset() + a.offset();
        let n = a.count() * a.dimensions().multiplicity();
        (0..n)
            .map(|i| f32::from_le_bytes(blob[start + 4 * i..start + 4 * i + 4].try_into().unwrap()))
            .collect()
    }

    /// Node transforms as the glTF spec defines them (T·R·S, parent·local), at keyframe `k`.
    fn globals_at(doc: &gltf::Document, blob: &[u8], k: usize) -> Vec<Matrix4<f32>> {
        let mut local: Vec<([f32; 3], [f32; 4])> = doc
            .nodes()
            .map(|n| {
                let (t, r, _) = n.transform().decomposed();
                (t, r)
            })
            .collect();
        let anim = doc.animations().next().unwrap();
        for ch in anim.channels() {
            let out = floats(doc, blob, ch.sampler().output().index());
            let node = ch.target().node().index();
            match ch.target().property() {
                gltf::animation::Property::Translation => local[node].0 = out[3 * k..3 * k + 3].try_into().unwrap(),
                gltf::animation::Property::Rotation => local[node].1 = out[4 * k..4 * k + 4].try_into().unwrap(),
                p => panic!("unexpected channel {p:?}"),
            }
        }
        let mut parent = vec![None; local.len()];
        for n in doc.nodes() {
            for c in n.children() {
                parent[c.index()] = Some(n.index());
            }
        }
        let local_m = |i: usize| {
            let (t, r) = local[i];
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r[3], r[0], r[1], r[2]));
            Matrix4::new_translation(&Vector3::from(t)) * q.to_homogeneous()
        };
        fn global(i: usize, parent: &[Option<usize>], local_m: &dyn Fn(usize) -> Matrix4<f32>) -> Matrix4<f32> {
            match parent[i] {
                None => local_m(i),
                Some(p) => global(p, parent, local_m) * local_m(i),
            }
        }
        (0..local.len()).map(|i| global(i, &parent, &local_m)).collect()
    }

    #[test]
    fn the_glb_reads_back_and_skins_to_the_models_own_mesh_at_every_keyframe() {
        let model = BodyModel::embedded_default();
        let shape = shape(&model);
        let poses = motion(&model);
        let (bytes, stats) = write_glb(&model, &shape, &poses).unwrap();
        assert_eq!(&bytes[..4], b"glTF");
        assert_eq!(
            u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
            bytes.len()
        );
        assert_eq!(
            stats.truncated_influences, 0,
            "the embedded default has ≤ 3 influences per vertex"
        );
        let glb = gltf::Glb::from_slice(&bytes).unwrap();
        let doc = gltf::Gltf::from_slice(&bytes).unwrap().document;
        let blob = glb.bin.unwrap();
        let nj = model.num_joints();
        let skin = doc.skins().next().unwrap();
        let names: Vec<String> = skin.joints().map(|n| n.name().unwrap().to_string()).collect();
        assert_eq!(names, model.joint_names());
        let anim = doc.animations().next().unwrap();
        assert_eq!(
            anim.channels().count(),
            nj + 1,
            "every joint's rotation + the root translation"
        );
        let times = floats(&doc, &blob, anim.samplers().next().unwrap().input().index());
        assert_eq!(times.len(), poses.len());

        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        let reader = prim.reader(|_| Some(&blob));
        let rest: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
        let jw: Vec<([u16; 4], [f32; 4])> = reader
            .read_joints(0)
            .unwrap()
            .into_u16()
            .zip(reader.read_weights(0).unwrap().into_f32())
            .collect();
        let ibm: Vec<Matrix4<f32>> = skin
            .reader(|_| Some(&blob))
            .read_inverse_bind_matrices()
            .unwrap()
            .map(|m| Matrix4::from_fn(|r, c| m[c][r]))
            .collect();
        let joint_nodes: Vec<usize> = skin.joints().map(|n| n.index()).collect();
        for (k, p) in poses.iter().enumerate() {
            assert!((times[k] as f64 - p.time_s).abs() < 1e-5);
            let g = globals_at(&doc, &blob, k);
            let posed = model.pose(&p.pose, &shape);
            for j in 0..nj {
                let at = g[joint_nodes[j]].transform_point(&Point3::origin());
                let want = posed.joints_m[j];
                let err = (Vector3::new(at.x as f64, at.y as f64, at.z as f64) - want).norm();
                assert!(err < 1e-4, "frame {k} joint {j}: {err} m");
            }
            let mut worst = 0.0f64;
            for (v, (js, ws)) in jw.iter().enumerate() {
                let r = Point3::from(Vector3::from(rest[v]));
                let mut out = Vector3::<f32>::zeros();
                for s in 0..4 {
                    let m = g[joint_nodes[js[s] as usize]] * ibm[js[s] as usize];
                    out += ws[s] * m.transform_point(&r).coords;
                }
                let want = posed.vertices_m[v];
                worst = worst.max((Vector3::new(out.x as f64, out.y as f64, out.z as f64) - want).norm());
            }
            assert!(
                worst < 2e-4,
                "frame {k}: worst skinned vertex {worst} m from the model's LBS"
            );
        }
    }

    #[test]
    fn bad_motion_is_refused_with_the_frame_named() {
        let model = BodyModel::embedded_default();
        let shape = Shape::zeros(model.num_shape());
        assert_eq!(write_glb(&model, &shape, &[]).unwrap_err(), GlbError::NoFrames);
        let mut poses = motion(&model);
        poses[4].time_s = poses[3].time_s;
        assert!(matches!(
            write_glb(&model, &shape, &poses),
            Err(GlbError::TimesNotIncreasing { index: 4, .. })
        ));
        let mut poses = motion(&model);
        poses[7].pose.joint_axis_angle[2].x = f64::NAN;
        assert_eq!(
            write_glb(&model, &shape, &poses).unwrap_err(),
            GlbError::NotFinite { index: 7 }
        );
    }

    #[test]
    fn opposite_quaternion_keys_are_brought_into_one_hemisphere() {
        let mut q = vec![[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -0.1, -0.995], [0.0, 0.0, 0.2, 0.98]];
        hemisphere_continuous(&mut q);
        assert!(q[1][3] > 0.0 && q[1][2] > 0.0);
        assert!(q[2][3] > 0.0);
    }
}
