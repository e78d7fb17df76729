//! VPoser decoder, implemented natively: latent z (32) → 512 → 512 → 21 joint rotations in the
//! 6D continuous representation (Zhou et al.) → axis-angles of SMPL joints 1…21.
//!
//! Weights are user-supplied (VPoser is licence-restricted; nothing ships it) as an `.npz` of the
//! PyTorch state dict in either published layout: v1 (`dec_fc1`, `dec_fc2`, `dec_out`, leaky
//! ReLU slope 0.2) or v2 (`decoder_net.0`, `decoder_net.3`, `decoder_net.5`, slope 0.01), each
//! `<name>.weight` (out × in) and `<name>.bias` (out). [`VPoserDecoder::decode_with_jacobian`]
//! gives the analytic Jacobian ∂θ/∂z (chain rule through the MLP, Gram–Schmidt and the
//! matrix → axis-angle map) for the solver's latent parameterisation (`fit/latent.rs`).

use std::fs::File;
use std::path::{Path, PathBuf};

use aircap_body::rotation::{axis_angle_from_matrix, so3_left_jacobian};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x6, Vector3};
use ndarray::{Array1, Array2};
use ndarray_npy::NpzReader;

pub const LATENT_DIM: usize = 32;
pub const NUM_BODY_JOINTS: usize = 21;

#[derive(Debug, thiserror::Error)]
pub enum VPoserError {
    #[error("cannot open {path}: {reason}")]
    Open { path: PathBuf, reason: String },
    #[error("{path}: neither the v1 (dec_fc1…) nor the v2 (decoder_net.0…) key layout is complete; missing `{key}`")]
    MissingKey { path: PathBuf, key: String },
    #[error("{path}: `{key}` has shape {found:?}, expected {expected:?}")]
    BadShape {
        path: PathBuf,
        key: String,
        found: Vec<usize>,
        expected: Vec<usize>,
    },
}

#[derive(Debug, Clone, PartialEq)]
struct Dense {
    w: DMatrix<f64>,
    b: DVector<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct VPoserDecoder {
    layers: [Dense; 3],
    negative_slope: f64,
}

fn leaky(x: DVector<f64>, slope: f64) -> DVector<f64> {
    x.map(|v| if v >= 0.0 { v } else { slope * v })
}

/// 6D (two columns a, b) → rotation matrix by Gram–Schmidt, columns (b1, b2, b1 × b2).
pub fn matrix_from_6d(a: Vector3<f64>, b: Vector3<f64>) -> Matrix3<f64> {
    let b1 = a.try_normalize(1e-12).unwrap_or_else(Vector3::x);
    let b2 = (b - b1 * b1.dot(&b))
        .try_normalize(1e-12)
        .unwrap_or_else(|| b1.cross(&Vector3::z()).try_normalize(1e-12).unwrap_or_else(Vector3::y));
    Matrix3::from_columns(&[b1, b2, b1.cross(&b2)])
}

impl VPoserDecoder {
    /// Builds a decoder from layer weights `(out × in)` and biases; shapes are checked.
    pub fn from_layers(layers: [(DMatrix<f64>, DVector<f64>); 3], negative_slope: f64) -> Option<Self> {
        let dims = [(512, LATENT_DIM), (512, 512), (NUM_BODY_JOINTS * 6, 512)];
        for ((w, b), (o, i)) in layers.iter().zip(dims) {
            if w.shape() != (o, i) || b.len() != o {
                return None;
            }
        }
        let [(w1, b1), (w2, b2), (w3, b3)] = layers;
        Some(VPoserDecoder {
            layers: [Dense { w: w1, b: b1 }, Dense { w: w2, b: b2 }, Dense { w: w3, b: b3 }],
            negative_slope,
        })
    }

    pub fn load_npz(path: &Path) -> Result<Self, VPoserError> {
        let open_err = |e: &dyn std::fmt::Display| VPoserError::Open {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let file = File::open(path).map_err(|e| open_err(&e))?;
        let mut npz = NpzReader::new(file).map_err(|e| open_err(&e))?;
        let names = npz.names().map_err(|e| open_err(&e))?;
        let (keys, slope) = if names.iter().any(|n| n.starts_with("dec_fc1")) {
            (["dec_fc1", "dec_fc2", "dec_out"], 0.2)
        } else {
            (["decoder_net.0", "decoder_net.3", "decoder_net.5"], 0.01)
        };
        let dims = [(512, LATENT_DIM), (512, 512), (NUM_BODY_JOINTS * 6, 512)];
        let mut layers = Vec::new();
        for (k, (o, i)) in keys.iter().zip(dims) {
            let wk = format!("{k}.weight");
            let bk = format!("{k}.bias");
            for key in [&wk, &bk] {
                if !names.iter().any(|n| n == key) {
                    return Err(VPoserError::MissingKey {
                        path: path.to_path_buf(),
                        key: key.clone(),
                    });
                }
            }
            let w: Array2<f64> = match npz.by_name::<ndarray::OwnedRepr<f32>, ndarray::Ix2>(&wk) {
                Ok(a) => a.mapv(f64::from),
                Err(_) => npz.by_name(&wk).map_err(|e| open_err(&e))?,
            };
            let b: Array1<f64> = match npz.by_name::<ndarray::OwnedRepr<f32>, ndarray::Ix1>(&bk) {
                Ok(a) => a.mapv(f64::from),
                Err(_) => npz.by_name(&bk).map_err(|e| open_err(&e))?,
            };
            if w.shape() != [o, i] {
                return Err(VPoserError::BadShape {
                    path: path.to_path_buf(),
                    key: wk,
                    found: w.shape().to_vec(),
                    expected: vec![o, i],
                });
            }
            if b.len() != o {
                return Err(VPoserError::BadShape {
                    path: path.to_path_buf(),
                    key: bk,
                    found: b.shape().to_vec(),
                    expected: vec![o],
                });
            }
            layers.push((
                DMatrix::from_fn(o, i, |r, c| w[[r, c]]),
                DVector::from_fn(o, |r, _| b[r]),
            ));
        }
        let [l1, l2, l3]: [(DMatrix<f64>, DVector<f64>); 3] =
            layers.try_into().map_err(|_| open_err(&"layer count"))?;
        Self::from_layers([l1, l2, l3], slope).ok_or_else(|| open_err(&"layer shapes"))
    }

    /// Axis-angles of SMPL joints 1…21 for a latent code.
    pub fn decode(&self, z: &[f64; LATENT_DIM]) -> Vec<Vector3<f64>> {
        let (out, _, _) = self.forward(z);
        (0..NUM_BODY_JOINTS)
            .map(|j| {
                let (a, b) = six_d_columns(&out, j);
                axis_angle_from_matrix(&matrix_from_6d(a, b))
            })
            .collect()
    }

    /// The 126 raw outputs and the leaky-ReLU derivatives of both hidden layers.
    fn forward(&self, z: &[f64; LATENT_DIM]) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
        let [l1, l2, l3] = &self.layers;
        let slope = self.negative_slope;
        let d = |v: &DVector<f64>| v.map(|x| if x >= 0.0 { 1.0 } else { slope });
        let a1 = &l1.w * DVector::from_column_slice(z) + &l1.b;
        let d1 = d(&a1);
        let a2 = &l2.w * leaky(a1, slope) + &l2.b;
        let d2 = d(&a2);
        let out = &l3.w * leaky(a2, slope) + &l3.b;
        (out, d1, d2)
    }

    /// Axis-angles of joints 1…21 and their Jacobian `∂θ/∂z` (63 × 32, rows `3·(joint−1)+axis`).
    pub fn decode_with_jacobian(&self, z: &[f64; LATENT_DIM]) -> (Vec<Vector3<f64>>, DMatrix<f64>) {
        let [l1, l2, l3] = &self.layers;
        let (out, d1, d2) = self.forward(z);
        // ∂out/∂z = W3 · diag(d2) · W2 · diag(d1) · W1, right to left (all 512 × 32 intermediates).
        let mut a = l1.w.clone();
        for (r, s) in d1.iter().enumerate() {
            a.row_mut(r).scale_mut(*s);
        }
        let mut a = &l2.w * a;
        for (r, s) in d2.iter().enumerate() {
            a.row_mut(r).scale_mut(*s);
        }
        let d_out = &l3.w * a;
        let mut jac = DMatrix::zeros(3 * NUM_BODY_JOINTS, LATENT_DIM);
        let mut thetas = Vec::with_capacity(NUM_BODY_JOINTS);
        for j in 0..NUM_BODY_JOINTS {
            let (va, vb) = six_d_columns(&out, j);
            let (r, d_r) = matrix_from_6d_with_derivatives(va, vb);
            let theta = axis_angle_from_matrix(&r);
            // dR·Rᵀ = [δφ]× (a world-side increment); dθ = J_l(θ)⁻¹ δφ.
            let jl_inv = so3_left_jacobian(&theta)
                .try_inverse()
                .unwrap_or_else(Matrix3::identity);
            let mut d_theta_d_out = Matrix3x6::zeros();
            for (k, dr) in d_r.iter().enumerate() {
                let s = dr * r.transpose();
                let phi = 0.5 * Vector3::new(s[(2, 1)] - s[(1, 2)], s[(0, 2)] - s[(2, 0)], s[(1, 0)] - s[(0, 1)]);
                d_theta_d_out.set_column(SIX_D_INDEX[k], &(jl_inv * phi));
            }
            let block = d_theta_d_out * d_out.rows(6 * j, 6);
            jac.view_mut((3 * j, 0), (3, LATENT_DIM)).copy_from(&block);
            thetas.push(theta);
        }
        (thetas, jac)
    }
}

/// Output index of a₀, a₁, a₂, b₀, b₁, b₂: PyTorch reshapes each 6-vector to 3×2 row-major, so the
/// columns are (o0, o2, o4) and (o1, o3, o5).
const SIX_D_INDEX: [usize; 6] = [0, 2, 4, 1, 3, 5];

fn six_d_columns(out: &DVector<f64>, j: usize) -> (Vector3<f64>, Vector3<f64>) {
    let o = out.rows(6 * j, 6);
    (Vector3::new(o[0], o[2], o[4]), Vector3::new(o[1], o[3], o[5]))
}

/// Gram–Schmidt with the derivative of R w.r.t. (a₀, a₁, a₂, b₀, b₁, b₂).
fn matrix_from_6d_with_derivatives(a: Vector3<f64>, b: Vector3<f64>) -> (Matrix3<f64>, [Matrix3<f64>; 6]) {
    let r = matrix_from_6d(a, b);
    let (na, b1) = (a.norm().max(1e-12), r.column(0).into_owned());
    let u = b - b1 * b1.dot(&b);
    let (nu, b2) = (u.norm().max(1e-12), r.column(1).into_owned());
    let p1 = (Matrix3::identity() - b1 * b1.transpose()) / na;
    let p2 = (Matrix3::identity() - b2 * b2.transpose()) / nu;
    let mut d = [Matrix3::zeros(); 6];
    for (k, dk) in d.iter_mut().enumerate() {
        let (da, db) = if k < 3 {
            (Vector3::ith(k, 1.0), Vector3::zeros())
        } else {
            (Vector3::zeros(), Vector3::ith(k - 3, 1.0))
        };
        let db1 = p1 * da;
        let du = db - db1 * b1.dot(&b) - b1 * (db1.dot(&b) + b1.dot(&db));
        let db2 = p2 * du;
        let db3 = db1.cross(&b2) + b1.cross(&db2);
        *dk = Matrix3::from_columns(&[db1, db2, db3]);
    }
    (r, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_body::rotation::matrix_from_axis_angle;

    fn layers(seed: f64) -> [(DMatrix<f64>, DVector<f64>); 3] {
        let m = |o: usize, i: usize, s: f64| {
            DMatrix::from_fn(o, i, |r, c| ((r * 31 + c * 17) as f64 * 0.37 + s).sin() * 0.05)
        };
        let v = |o: usize, s: f64| DVector::from_fn(o, |r, _| ((r * 7) as f64 + s).cos() * 0.1);
        [
            (m(512, 32, seed), v(512, seed)),
            (m(512, 512, seed + 1.0), v(512, seed + 1.0)),
            (m(126, 512, seed + 2.0), v(126, seed + 2.0)),
        ]
    }

    #[test]
    fn decodes_to_valid_rotations_and_identity_for_identity_6d() {
        let d = VPoserDecoder::from_layers(layers(0.3), 0.2).unwrap();
        let out = d.decode(&[0.1; 32]);
        assert_eq!(out.len(), 21);
        assert!(out.iter().all(|w| w.norm() <= std::f64::consts::PI + 1e-9));
        // Zero weights, biases = the identity's 6D (columns x and y) → identity rotations.
        let mut l = layers(0.0);
        l[2].0.fill(0.0);
        l[2].1 = DVector::from_fn(126, |r, _| [1.0, 0.0, 0.0, 1.0, 0.0, 0.0][r % 6]);
        let d = VPoserDecoder::from_layers(l, 0.2).unwrap();
        assert!(d.decode(&[0.5; 32]).iter().all(|w| w.norm() < 1e-12));
        assert!(VPoserDecoder::from_layers(layers(0.0).map(|(w, b)| (w.transpose(), b)), 0.2).is_none());
    }

    #[test]
    fn decoder_jacobian_matches_central_differences() {
        for slope in [0.2, 0.01] {
            let d = VPoserDecoder::from_layers(layers(1.3), slope).unwrap();
            let z: [f64; 32] = std::array::from_fn(|i| ((i as f64) * 0.77).sin() * 0.8);
            let (theta, jac) = d.decode_with_jacobian(&z);
            assert_eq!(theta, d.decode(&z));
            let h = 1e-6;
            let mut worst: f64 = 0.0;
            for k in 0..32 {
                let (mut zp, mut zm) = (z, z);
                zp[k] += h;
                zm[k] -= h;
                let (tp, tm) = (d.decode(&zp), d.decode(&zm));
                for j in 0..21 {
                    let fd = (tp[j] - tm[j]) / (2.0 * h);
                    for a in 0..3 {
                        worst = worst.max((fd[a] - jac[(3 * j + a, k)]).abs() / (1.0 + fd[a].abs()));
                    }
                }
            }
            assert!(worst < 1e-5, "slope {slope}: worst relative error {worst}");
            assert!(jac.amax() > 1e-3, "Jacobian is not trivially zero");
        }
    }

    #[test]
    fn six_d_gram_schmidt_recovers_a_rotation() {
        let r = matrix_from_axis_angle(&Vector3::new(0.3, -1.1, 0.5));
        let back = matrix_from_6d(r.column(0) * 2.0, r.column(1) + r.column(0) * 0.7);
        assert!((back - r).amax() < 1e-12);
    }

    #[test]
    fn loads_v2_state_dict_npz_and_names_missing_keys() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("vposer_v2.npz");
        let l = layers(0.7);
        let mut w = ndarray_npy::NpzWriter::new(File::create(&path).unwrap());
        for (k, (wm, bv)) in ["decoder_net.0", "decoder_net.3", "decoder_net.5"].iter().zip(&l) {
            let wa = Array2::from_shape_fn(wm.shape(), |(r, c)| wm[(r, c)] as f32);
            let ba = Array1::from_shape_fn(bv.len(), |r| bv[r] as f32);
            w.add_array(format!("{k}.weight"), &wa).unwrap();
            w.add_array(format!("{k}.bias"), &ba).unwrap();
        }
        w.finish().unwrap();
        let d = VPoserDecoder::load_npz(&path).unwrap();
        let reference = VPoserDecoder::from_layers(layers(0.7), 0.01).unwrap();
        let (a, b) = (d.decode(&[0.2; 32]), reference.decode(&[0.2; 32]));
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).norm() < 1e-5), "f32 round trip");

        let broken = dir.path().join("broken.npz");
        let mut w = ndarray_npy::NpzWriter::new(File::create(&broken).unwrap());
        w.add_array("decoder_net.0.weight", &Array2::<f32>::zeros((512, 32)))
            .unwrap();
        w.finish().unwrap();
        match VPoserDecoder::load_npz(&broken).unwrap_err() {
            VPoserError::MissingKey { key, .. } => assert_eq!(key, "decoder_net.0.bias"),
            e => panic!("unexpected {e}"),
        }
    }
}
