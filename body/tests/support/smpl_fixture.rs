//! A small SMPL-format model written as `.npz` for tests: the keys and dtypes of SMPL (the same
//! generator as `smpl_npz.rs`, V = 300), optionally with the landmark regressors of the prepared
//! anny file. Written with `ndarray_npy::NpzWriter` only, so crates without a direct `zip`
//! dependency (groundstation tests include this file with `#[path]`) can use it; string keys
//! (landmark names) are left to the caller.

#![allow(dead_code)]

use std::path::Path;

use aircap_body::joints::{L_ANKLE, L_FOOT, R_ANKLE, R_FOOT, SMPL24_PARENTS};
use ndarray::{Array2, Array3, ArrayD};
use ndarray_npy::NpzWriter;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const NV: usize = 300;
pub const NJ: usize = 24;
pub const NS: usize = 10;

/// COCO-17 names, the default row order of `coco_regressor`.
pub const COCO17: [&str; 17] = [
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
];

/// The foot rows as the prepared anny file orders them, with the joint that carries each.
pub const FOOT: [(&str, usize); 6] = [
    ("left_big_toe", L_FOOT),
    ("right_big_toe", R_FOOT),
    ("left_small_toe", L_FOOT),
    ("right_small_toe", R_FOOT),
    ("left_heel", L_ANKLE),
    ("right_heel", R_ANKLE),
];

/// First vertex used by landmark rows; each row averages three vertices of its own.
const LANDMARK_VERTEX0: usize = 150;
const LANDMARK_ROW_WEIGHTS: [f64; 3] = [0.5, 0.3, 0.2];

pub struct SmplFixture {
    pub v_template: Array2<f64>,
    pub weights: Array2<f64>,
    pub with_posedirs: bool,
    pub seed: u64,
    /// Landmark regressors to write: (key, (K, V) rows).
    pub regressors: Vec<(String, ArrayD<f64>)>,
}

impl SmplFixture {
    pub fn smpl_like(seed: u64, with_posedirs: bool) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let v_template = Array2::from_shape_fn((NV, 3), |_| rng.random_range(-0.5..0.5));
        let mut weights = Array2::<f64>::zeros((NV, NJ));
        for v in 0..NV {
            weights[[v, v % NJ]] = 0.7;
            weights[[v, (v + 1) % NJ]] = 0.3;
        }
        SmplFixture {
            v_template,
            weights,
            with_posedirs,
            seed,
            regressors: Vec::new(),
        }
    }

    /// Adds `key` with one row per carrier joint; every row averages three vertices that are
    /// skinned only to its carrier, so a rigid offset reproduces the skinned landmark exactly.
    fn add_rows(&mut self, key: &str, carriers: &[usize]) {
        let first = LANDMARK_VERTEX0 + 3 * self.regressors.iter().map(|(_, r)| r.shape()[0]).sum::<usize>();
        let mut rows = Array2::<f64>::zeros((carriers.len(), NV));
        for (k, &joint) in carriers.iter().enumerate() {
            for (i, w) in LANDMARK_ROW_WEIGHTS.iter().enumerate() {
                let v = first + 3 * k + i;
                rows[[k, v]] = *w;
                self.weights.row_mut(v).fill(0.0);
                self.weights[[v, joint]] = 1.0;
            }
        }
        self.regressors.push((key.to_string(), rows.into_dyn()));
    }

    /// `coco_regressor` (17 rows, COCO order): face rows on the head, limb rows on their joint.
    pub fn with_coco_regressor(mut self) -> Self {
        use aircap_body::joints::*;
        let carriers = [
            HEAD, HEAD, HEAD, HEAD, HEAD, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_WRIST, R_WRIST, L_HIP, R_HIP,
            L_KNEE, R_KNEE, L_ANKLE, R_ANKLE,
        ];
        self.add_rows("coco_regressor", &carriers);
        self
    }

    /// `coco_foot_regressor` (6 rows in [`FOOT`] order).
    pub fn with_foot_regressor(mut self) -> Self {
        let carriers: Vec<usize> = FOOT.iter().map(|f| f.1).collect();
        self.add_rows("coco_foot_regressor", &carriers);
        self
    }

    pub fn write(&self, path: &Path) {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed.wrapping_add(1000));
        let f = Array2::from_shape_fn((NV - 2, 3), |(i, k)| (i + k) as u32);
        let shapedirs = Array3::from_shape_fn((NV, 3, NS), |_| rng.random_range(-0.01..0.01));
        let posedirs = Array3::from_shape_fn((NV, 3, 9 * (NJ - 1)), |_| rng.random_range(-0.001..0.001));
        // Each joint regressed from a few vertices, rows summing to 1 (like SMPL's).
        let mut jreg = Array2::<f64>::zeros((NJ, NV));
        for j in 0..NJ {
            for k in 0..4 {
                jreg[[j, (j * 7 + k * 3) % NV]] = 0.25;
            }
        }
        let mut kintree = Array2::<i64>::zeros((2, NJ));
        for j in 0..NJ {
            kintree[[0, j]] = SMPL24_PARENTS[j].map(|p| p as i64).unwrap_or(4294967295);
            kintree[[1, j]] = j as i64;
        }
        let file = std::fs::File::create(path).expect("create fixture npz");
        let mut npz = NpzWriter::new(file);
        npz.add_array("v_template", &self.v_template).unwrap();
        npz.add_array("f", &f).unwrap();
        npz.add_array("shapedirs", &shapedirs).unwrap();
        npz.add_array("J_regressor", &jreg).unwrap();
        npz.add_array("weights", &self.weights.mapv(|x| x as f32)).unwrap();
        npz.add_array("kintree_table", &kintree).unwrap();
        if self.with_posedirs {
            npz.add_array("posedirs", &posedirs).unwrap();
        }
        for (key, rows) in &self.regressors {
            npz.add_array(key.as_str(), rows).unwrap();
        }
        npz.finish().unwrap();
    }

    /// Replaces (or adds) a regressor key's array, e.g. with a malformed one.
    pub fn set_regressor(&mut self, key: &str, rows: ArrayD<f64>) {
        self.regressors.retain(|(k, _)| k != key);
        self.regressors.push((key.to_string(), rows));
    }
}
