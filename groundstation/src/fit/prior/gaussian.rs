//! The default pose prior: an independent Gaussian per joint-rotation component, fitted to motion
//! clips, plus hard-ish joint-angle limits (hinges). Needs no licensed data.

use std::path::Path;

use aircap_body::joints::*;
use aircap_body::{BodyModel, MotionClip, Shape};

/// A soft limit on one component of one joint's axis-angle (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimit {
    pub joint: usize,
    pub axis: usize,
    pub min_rad: f64,
    pub max_rad: f64,
}

/// Mean and standard deviation per axis-angle component (`3·J`, the root entries unused).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianPosePrior {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    pub limits: Vec<JointLimit>,
    /// Where the statistics came from (reported by the fit).
    pub source: String,
}

/// Anatomical limits of the SMPL-24 hinge joints (knees bend positive about x; the left elbow
/// flexes negative about y, the right one positive).
pub fn smpl24_limits() -> Vec<JointLimit> {
    vec![
        JointLimit {
            joint: L_KNEE,
            axis: 0,
            min_rad: -0.1,
            max_rad: 2.6,
        },
        JointLimit {
            joint: R_KNEE,
            axis: 0,
            min_rad: -0.1,
            max_rad: 2.6,
        },
        JointLimit {
            joint: L_KNEE,
            axis: 1,
            min_rad: -0.3,
            max_rad: 0.3,
        },
        JointLimit {
            joint: R_KNEE,
            axis: 1,
            min_rad: -0.3,
            max_rad: 0.3,
        },
        JointLimit {
            joint: L_ELBOW,
            axis: 1,
            min_rad: -2.7,
            max_rad: 0.1,
        },
        JointLimit {
            joint: R_ELBOW,
            axis: 1,
            min_rad: -0.1,
            max_rad: 2.7,
        },
        JointLimit {
            joint: L_ELBOW,
            axis: 2,
            min_rad: -0.4,
            max_rad: 0.4,
        },
        JointLimit {
            joint: R_ELBOW,
            axis: 2,
            min_rad: -0.4,
            max_rad: 0.4,
        },
    ]
}

impl GaussianPosePrior {
    /// Fits mean and std to every frame of `clips`; each std is at least `min_std_rad` so that
    /// motions the clips never show stay possible.
    pub fn fit(clips: &[MotionClip], num_joints: usize, min_std_rad: f64) -> Self {
        let n = 3 * num_joints;
        let mut sum = vec![0.0; n];
        let mut sum2 = vec![0.0; n];
        let mut count = 0usize;
        for clip in clips {
            for f in &clip.frames {
                for j in 0..num_joints {
                    let w = f.joint_axis_angle.get(j).copied().unwrap_or_default();
                    for a in 0..3 {
                        sum[3 * j + a] += w[a];
                        sum2[3 * j + a] += w[a] * w[a];
                    }
                }
                count += 1;
            }
        }
        let c = count.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / c).collect();
        let std = sum2
            .iter()
            .zip(&mean)
            .map(|(s2, m)| (s2 / c - m * m).max(0.0).sqrt().max(min_std_rad))
            .collect();
        let names: Vec<&str> = clips.iter().map(|c| c.name.as_str()).collect();
        GaussianPosePrior {
            mean,
            std,
            limits: smpl24_limits(),
            source: format!("gaussian+limits fitted on {} frames of [{}]", count, names.join(", ")),
        }
    }

    /// Fitted on the procedural clips with a 0.35 rad floor (the fallback; also what the
    /// synthetic test motion is made of, so it flatters accuracy tests).
    pub fn default_procedural() -> Self {
        Self::fit(&MotionClip::procedural_all(), SMPL24_NAMES.len(), MIN_STD_RAD)
    }

    /// The default prior for `model`: fitted on the prepared DeepMimic clips
    /// (`<models_cache>/motion/*.npz`, retargeted from the anny rest pose in
    /// `<models_cache>/body/` to `model`'s) when they are there, else the procedural clips. The
    /// second value says which was used, and why.
    pub fn default_for_model(model: &BodyModel, models_cache: &Path) -> (Self, PriorTraining) {
        match load_deepmimic(model, models_cache) {
            Ok(clips) => {
                let frames = clips.iter().map(|c| c.frames.len()).sum();
                let mut prior = Self::fit(&clips, model.num_joints(), MIN_STD_RAD);
                prior.source = format!("deepmimic: {}", prior.source);
                let names = clips.iter().map(|c| c.name.clone()).collect();
                (prior, PriorTraining::DeepMimic { clips: names, frames })
            }
            Err(reason) => {
                tracing::warn!("pose prior: prepared clips unusable ({reason}); falling back to the procedural clips");
                let mut prior = Self::default_procedural();
                prior.source = format!("procedural fallback ({reason}): {}", prior.source);
                (prior, PriorTraining::Procedural { reason })
            }
        }
    }
}

/// Floor of every per-component standard deviation (radians), so unseen motions stay possible.
pub const MIN_STD_RAD: f64 = 0.35;

/// Which data the default Gaussian prior was fitted on.
#[derive(Debug, Clone, PartialEq)]
pub enum PriorTraining {
    /// The prepared DeepMimic motion-capture clips (their names) and their frame count.
    DeepMimic { clips: Vec<String>, frames: usize },
    /// The procedural stand-ins, because the prepared clips were missing or unreadable.
    Procedural { reason: String },
}

/// Every `motion/*.npz` (sorted by name), retargeted to `model`'s rest pose.
fn load_deepmimic(model: &BodyModel, models_cache: &Path) -> Result<Vec<MotionClip>, String> {
    let dir = models_cache.join("motion");
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "npz"))
        .collect();
    paths.sort();
    if paths.is_empty() {
        return Err(format!("no .npz clips in {}", dir.display()));
    }
    let body = models_cache.join("body");
    let anny = ["anny_smpl_layout_lowres.npz", "anny_smpl_layout.npz"]
        .iter()
        .map(|f| body.join(f))
        .find(|p| p.exists())
        .ok_or_else(|| format!("no anny body in {} (the clips' rest pose)", body.display()))?;
    let source = BodyModel::load_smpl_npz(&anny).map_err(|e| e.to_string())?;
    if source.num_joints() != model.num_joints() || source.parents() != model.parents() {
        return Err("the clips' skeleton differs from the model's".into());
    }
    let from = source.rest_joints(&Shape::zeros(source.num_shape()));
    let to = model.rest_joints(&Shape::zeros(model.num_shape()));
    paths
        .iter()
        .map(|p| {
            let clip = MotionClip::load_npz(p).map_err(|e| e.to_string())?;
            if clip
                .frames
                .iter()
                .any(|f| f.joint_axis_angle.len() != model.num_joints())
            {
                return Err(format!("{}: joint count differs from the model's", p.display()));
            }
            let mut out = clip.retargeted(model.parents(), &from, &to);
            out.name = clip.name;
            Ok(out)
        })
        .collect()
}
