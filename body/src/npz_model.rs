//! SMPL-format `.npz` loader (SMPL, SMPL-family conversions, the prepared anny file).
//!
//! Keys: `v_template` (V,3), `f` (F,3), `shapedirs` (V,3,S), `J_regressor` (J,V), `weights`
//! (V,J), `kintree_table` (2,J); optional `posedirs` (V,3,9(J−1)) or (V·3, 9(J−1)),
//! `joint_names` (J,) strings, `vertex_part` (V,) labels of [`BodyPart`], and landmark
//! regressors `coco_regressor` (K,V) dense with names `coco_keypoint_names` (K,) (COCO-17 order
//! when absent) and `coco_foot_regressor` (K,V) with `coco_foot_keypoint_names` (required: no
//! foot order is standard enough to assume).

use std::path::Path;

use nalgebra::{DMatrix, Vector3};

use crate::keypoints::KeypointLayout;
use crate::model::{BodyModel, BodyPart, LandmarkRegressor};
use crate::npz_read::Npz;
use crate::{BodyError, joints};

/// Skinning weights below this are dropped (SMPL stores many ~1e-9 entries).
const MIN_WEIGHT: f64 = 1e-6;

/// A landmark regressor row must sum to 1 within this: only an affine average of vertices moves
/// rigidly with them (a row summing to 0.9 would shrink towards the origin).
const REGRESSOR_SUM_TOLERANCE: f64 = 1e-3;

/// Reads an optional dense (K, V) landmark regressor and its row names; absent key → empty.
/// All-zero rows are skipped (a file's way of saying "no such landmark on this mesh").
fn read_landmark_regressors(
    npz: &Npz,
    key: &str,
    names_key: &str,
    default_names: Option<&[&str]>,
    v_template: &[Vector3<f64>],
) -> Result<Vec<LandmarkRegressor>, BodyError> {
    let nv = v_template.len();
    if !npz.has(key) {
        return Ok(Vec::new());
    }
    let r = npz.floats(key)?;
    if r.ndim() != 2 || r.shape()[1] != nv || r.shape()[0] == 0 {
        return Err(npz.bad_shape(key, r.shape(), format!("(K, {nv}) dense")));
    }
    let nk = r.shape()[0];
    let names: Vec<String> = if npz.has(names_key) {
        let names = npz.strings(names_key)?;
        if names.len() != nk {
            return Err(npz.bad_shape(names_key, &[names.len()], format!("({nk},) to match `{key}`")));
        }
        names
    } else {
        match default_names {
            Some(d) if d.len() == nk => d.iter().map(|s| s.to_string()).collect(),
            _ => {
                return Err(BodyError::MissingKey {
                    path: npz.path().to_path_buf(),
                    key: names_key.to_string(),
                });
            }
        }
    };
    let mut out: Vec<LandmarkRegressor> = Vec::with_capacity(nk);
    for (k, name) in names.into_iter().enumerate() {
        let weights: Vec<(usize, f64)> = (0..nv).map(|v| (v, r[[k, v]])).filter(|&(_, w)| w != 0.0).collect();
        if weights.is_empty() {
            continue;
        }
        let total: f64 = weights.iter().map(|x| x.1).sum();
        if (total - 1.0).abs() > REGRESSOR_SUM_TOLERANCE {
            return Err(npz.bad_value(key, format!("row {k} (`{name}`) sums to {total}, expected 1")));
        }
        if out.iter().any(|o| o.name == name) {
            return Err(npz.bad_value(names_key, format!("landmark `{name}` appears twice")));
        }
        let mut reg = LandmarkRegressor {
            name,
            weights,
            rest_m: Vector3::zeros(),
        };
        reg.rest_m = reg.apply(v_template);
        out.push(reg);
    }
    Ok(out)
}

pub fn load(path: &Path) -> Result<BodyModel, BodyError> {
    let npz = Npz::open(path)?;

    let vt = npz.floats("v_template")?;
    if vt.ndim() != 2 || vt.shape()[1] != 3 || vt.shape()[0] == 0 {
        return Err(npz.bad_shape("v_template", vt.shape(), "(V, 3)"));
    }
    let nv = vt.shape()[0];
    let v_template: Vec<Vector3<f64>> = (0..nv)
        .map(|i| Vector3::new(vt[[i, 0]], vt[[i, 1]], vt[[i, 2]]))
        .collect();

    let kt = npz.ints("kintree_table")?;
    if kt.ndim() != 2 || kt.shape()[0] != 2 || kt.shape()[1] == 0 {
        return Err(npz.bad_shape("kintree_table", kt.shape(), "(2, J)"));
    }
    let nj = kt.shape()[1];
    let mut parents = Vec::with_capacity(nj);
    for j in 0..nj {
        let p = kt[[0, j]];
        if j == 0 {
            parents.push(None);
        } else if p >= 0 && (p as usize) < j {
            parents.push(Some(p as usize));
        } else {
            return Err(npz.bad_value(
                "kintree_table",
                format!("joint {j} has parent {p}; parents must precede children"),
            ));
        }
    }

    let faces_raw = npz.ints("f")?;
    if faces_raw.ndim() != 2 || faces_raw.shape()[1] != 3 {
        return Err(npz.bad_shape("f", faces_raw.shape(), "(F, 3)"));
    }
    let mut faces = Vec::with_capacity(faces_raw.shape()[0]);
    for i in 0..faces_raw.shape()[0] {
        let mut tri = [0u32; 3];
        for (k, t) in tri.iter_mut().enumerate() {
            let idx = faces_raw[[i, k]];
            if idx < 0 || idx as usize >= nv {
                return Err(npz.bad_value("f", format!("face {i} references vertex {idx}, model has {nv}")));
            }
            *t = idx as u32;
        }
        faces.push(tri);
    }

    let sd = npz.floats("shapedirs")?;
    if sd.ndim() != 3 || sd.shape()[0] != nv || sd.shape()[1] != 3 {
        return Err(npz.bad_shape("shapedirs", sd.shape(), format!("({nv}, 3, S)")));
    }
    let ns = sd.shape()[2];
    let shapedirs: Vec<DMatrix<f64>> = (0..nv).map(|v| DMatrix::from_fn(3, ns, |c, s| sd[[v, c, s]])).collect();

    let posedirs = if npz.has("posedirs") {
        let pd = npz.floats("posedirs")?;
        let np = 9 * (nj - 1);
        let ok3 = pd.ndim() == 3 && pd.shape() == [nv, 3, np];
        let ok2 = pd.ndim() == 2 && pd.shape() == [nv * 3, np];
        if !(ok3 || ok2) {
            return Err(npz.bad_shape("posedirs", pd.shape(), format!("({nv}, 3, {np})")));
        }
        let flat = pd.as_standard_layout().iter().copied().collect::<Vec<f64>>();
        Some(
            (0..nv)
                .map(|v| DMatrix::from_fn(3, np, |c, k| flat[(v * 3 + c) * np + k]))
                .collect(),
        )
    } else {
        None
    };

    let jr = npz.floats("J_regressor")?;
    if jr.ndim() != 2 || jr.shape() != [nj, nv] {
        return Err(npz.bad_shape("J_regressor", jr.shape(), format!("({nj}, {nv}) dense")));
    }
    let w = npz.floats("weights")?;
    if w.ndim() != 2 || w.shape() != [nv, nj] {
        return Err(npz.bad_shape("weights", w.shape(), format!("({nv}, {nj})")));
    }
    let mut weights = Vec::with_capacity(nv);
    for v in 0..nv {
        let mut ws: Vec<(usize, f64)> = (0..nj)
            .map(|j| (j, w[[v, j]]))
            .filter(|&(_, x)| x > MIN_WEIGHT)
            .collect();
        let total: f64 = ws.iter().map(|x| x.1).sum();
        if total <= 0.0 || ws.iter().any(|x| x.1 < -MIN_WEIGHT) {
            return Err(npz.bad_value("weights", format!("vertex {v} has no positive skinning weight")));
        }
        for x in &mut ws {
            x.1 /= total;
        }
        weights.push(ws);
    }

    // Regress the rest joints once: J(β) = J_reg·(T + S β) = J_reg·T + (J_reg·S) β.
    let mut joint_template = vec![Vector3::zeros(); nj];
    let mut joint_shapedirs = vec![DMatrix::zeros(3, ns); nj];
    for j in 0..nj {
        for v in 0..nv {
            let r = jr[[j, v]];
            if r != 0.0 {
                joint_template[j] += r * v_template[v];
                joint_shapedirs[j] += r * &shapedirs[v];
            }
        }
    }

    let joint_names = if npz.has("joint_names") {
        let names = npz.strings("joint_names")?;
        if names.len() != nj {
            return Err(npz.bad_shape("joint_names", &[names.len()], format!("({nj},)")));
        }
        names
    } else if nj == 24 {
        joints::SMPL24_NAMES.iter().map(|s| s.to_string()).collect()
    } else {
        (0..nj).map(|j| format!("joint_{j}")).collect()
    };

    let vertex_parts = if npz.has("vertex_part") {
        let labels = npz.ints("vertex_part")?;
        if labels.ndim() != 1 || labels.shape()[0] != nv {
            return Err(npz.bad_shape("vertex_part", labels.shape(), format!("({nv},)")));
        }
        labels
            .iter()
            .enumerate()
            .map(|(v, &l)| {
                BodyPart::from_label(l).ok_or_else(|| npz.bad_value("vertex_part", format!("vertex {v} has label {l}")))
            })
            .collect::<Result<Vec<_>, _>>()?
    } else {
        // Cover each vertex by the part of its dominant joint (SMPL-24 names only).
        let smpl = joints::is_smpl24(&joint_names, &parents);
        weights
            .iter()
            .map(|ws| {
                let dominant = ws
                    .iter()
                    .fold((0, -1.0), |best, &(j, x)| if x > best.1 { (j, x) } else { best })
                    .0;
                if smpl {
                    BodyPart::for_smpl24_joint(dominant)
                } else {
                    BodyPart::Skin
                }
            })
            .collect()
    };

    let mut landmark_regressors = read_landmark_regressors(
        &npz,
        "coco_regressor",
        "coco_keypoint_names",
        // Stored without names: rows in COCO-17 order.
        Some(KeypointLayout::Coco17.names()),
        &v_template,
    )?;
    for foot in read_landmark_regressors(
        &npz,
        "coco_foot_regressor",
        "coco_foot_keypoint_names",
        None,
        &v_template,
    )? {
        if landmark_regressors.iter().any(|r| r.name == foot.name) {
            return Err(npz.bad_value(
                "coco_foot_keypoint_names",
                format!("landmark `{}` is also in `coco_keypoint_names`", foot.name),
            ));
        }
        landmark_regressors.push(foot);
    }

    let name = npz
        .path()
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "npz".into());
    Ok(BodyModel {
        name,
        joint_names,
        parents,
        v_template,
        shapedirs,
        posedirs,
        faces,
        weights,
        joint_template,
        joint_shapedirs,
        vertex_parts,
        num_shape: ns,
        landmark_regressors,
    })
}
