//! A small SMPL-format model written as `.npz` for tests: the keys and dtypes of SMPL (V = 300,
//! joint names included), optionally with the landmark regressors of the prepared anny file.
//! [`NpzEntries`] holds the raw `.npy` members, so tests can replace, add (numbers or numpy
//! strings, which `ndarray_npy` cannot write) or remove keys before writing. The body tests and
//! groundstation's (`#[path]`) use this one generator.

#![allow(dead_code)]

use std::io::Write;
use std::path::Path;

use aircap_body::joints::{L_ANKLE, L_FOOT, R_ANKLE, R_FOOT, SMPL24_NAMES, SMPL24_PARENTS};
use ndarray::{Array2, Array3, ArrayD};
use ndarray_npy::WriteNpyExt;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const NV: usize = 300;
pub const NJ: usize = 24;
pub const NS: usize = 10;

/// COCO-17 names, the default row order of `coco_regressor` (the crate's own list).
pub const COCO17: &[&str] = &aircap_body::keypoints::COCO17;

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

    /// The file's members, to edit before writing.
    pub fn entries(&self) -> NpzEntries {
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
        let mut e = NpzEntries::default();
        e.set("v_template", &self.v_template);
        e.set("f", &f);
        e.set("shapedirs", &shapedirs);
        e.set("J_regressor", &jreg);
        e.set("weights", &self.weights.mapv(|x| x as f32));
        e.set("kintree_table", &kintree);
        e.set_strings("joint_names", &SMPL24_NAMES);
        if self.with_posedirs {
            e.set("posedirs", &posedirs);
        }
        for (key, rows) in &self.regressors {
            e.set(key, rows);
        }
        e
    }

    pub fn write(&self, path: &Path) {
        self.entries().write(path);
    }

    /// Replaces (or adds) a regressor key's array, e.g. with a malformed one.
    pub fn set_regressor(&mut self, key: &str, rows: ArrayD<f64>) {
        self.regressors.retain(|(k, _)| k != key);
        self.regressors.push((key.to_string(), rows));
    }
}

/// The members of an `.npz` as raw `.npy` bytes.
#[derive(Default)]
pub struct NpzEntries {
    entries: Vec<(String, Vec<u8>)>,
}

impl NpzEntries {
    /// Replaces (or adds) `key` with a numeric array.
    pub fn set<T: WriteNpyExt>(&mut self, key: &str, a: &T) {
        let mut bytes = Vec::new();
        a.write_npy(&mut bytes).expect("npy in memory");
        self.set_bytes(key, bytes);
    }

    /// Replaces (or adds) `key` with a 1-D numpy `<Un` string array.
    pub fn set_strings(&mut self, key: &str, items: &[&str]) {
        self.set_bytes(key, npy_strings(items));
    }

    pub fn set_bytes(&mut self, key: &str, bytes: Vec<u8>) {
        self.remove(key);
        self.entries.push((key.to_string(), bytes));
    }

    pub fn remove(&mut self, key: &str) {
        self.entries.retain(|(k, _)| k != key);
    }

    pub fn write(&self, path: &Path) {
        let file = std::fs::File::create(path).expect("create fixture npz");
        let mut zip = zip::ZipWriter::new(file);
        let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
        for (k, bytes) in &self.entries {
            zip.start_file(format!("{k}.npy"), opts).unwrap();
            zip.write_all(bytes).unwrap();
        }
        zip.finish().unwrap();
    }
}

/// A 1-D numpy `<Un` string array (n = the longest item).
fn npy_strings(items: &[&str]) -> Vec<u8> {
    let width = items.iter().map(|s| s.chars().count()).max().unwrap_or(1).max(1);
    let mut h = format!(
        "{{'descr': '<U{width}', 'fortran_order': False, 'shape': ({},), }}",
        items.len()
    );
    // The header (with magic, version and length) pads to a multiple of 64 bytes.
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    for s in items {
        let mut c: Vec<u32> = s.chars().map(|c| c as u32).collect();
        c.resize(width, 0);
        for x in c {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    out
}
