//! The landmark model description (`blazepose_landmark_full.toml`, format in docs/models.md).
//! Only what the Rust side uses is read; unknown keys are ignored.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::types::{MEDIAPIPE33_LEN, mediapipe33_names};

/// The landmark rows the model must have beyond the 33 body points: 33 = hip centre, 34 = a
/// point on the circle around the body (MediaPipe's tracking ROI is built from them).
pub const AUX_LANDMARKS: usize = 2;

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct LandmarkDescription {
    pub name: String,
    pub file: String,
    pub kind: String,
    pub input_name: String,
    pub input_width: u32,
    pub input_height: u32,
    pub layout: String,
    pub channel_order: String,
    pub normalize_mean: [f32; 3],
    pub normalize_std: [f32; 3],
    pub landmarks_output: String,
    pub num_landmarks: usize,
    pub num_body_landmarks: usize,
    pub values_per_landmark: usize,
    pub landmark_values: Vec<String>,
    pub presence_output: String,
    /// `"none"` when the model already ends in a sigmoid, `"sigmoid"` otherwise.
    #[serde(default = "no_activation")]
    pub presence_activation: String,
    pub keypoint_names: Vec<String>,
}

fn no_activation() -> String {
    "none".into()
}

#[derive(Debug, thiserror::Error)]
pub enum LandmarkDescriptionError {
    #[error("cannot read landmark model description {path}: {source} (run scripts/prepare-models.sh)")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("landmark model description {path} is not valid: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("landmark model description {name}: {field}: {reason}")]
    Invalid {
        name: String,
        field: &'static str,
        reason: String,
    },
}

const EXPECTED_VALUES: [&str; 5] = ["x_px", "y_px", "z", "visibility_logit", "presence_logit"];

impl LandmarkDescription {
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self, LandmarkDescriptionError> {
        let d: LandmarkDescription = toml::from_str(text).map_err(|e| LandmarkDescriptionError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        d.validate()?;
        Ok(d)
    }

    pub fn load(path: &Path) -> Result<Self, LandmarkDescriptionError> {
        let text = std::fs::read_to_string(path).map_err(|source| LandmarkDescriptionError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    pub fn model_path(&self, description_path: &Path) -> PathBuf {
        description_path.parent().unwrap_or(Path::new(".")).join(&self.file)
    }

    /// The input side (the input is square).
    pub fn input_side(&self) -> usize {
        self.input_width as usize
    }

    pub fn presence_is_logit(&self) -> bool {
        self.presence_activation.eq_ignore_ascii_case("sigmoid")
    }

    pub fn validate(&self) -> Result<(), LandmarkDescriptionError> {
        let bad = |field: &'static str, reason: String| {
            Err(LandmarkDescriptionError::Invalid {
                name: self.name.clone(),
                field,
                reason,
            })
        };
        if self.kind != "blazepose_landmarks" {
            return bad("kind", format!("{:?} is not blazepose_landmarks", self.kind));
        }
        if self.layout != "nhwc" || self.channel_order != "rgb" {
            return bad(
                "layout/channel_order",
                format!("{}/{} (only nhwc/rgb is supported)", self.layout, self.channel_order),
            );
        }
        if self.input_width != self.input_height || self.input_width == 0 || self.input_width > 4096 {
            return bad(
                "input_width/input_height",
                format!(
                    "{}×{} (a square input is expected)",
                    self.input_width, self.input_height
                ),
            );
        }
        if self.normalize_std.iter().any(|s| !(s.is_finite() && *s != 0.0))
            || self.normalize_mean.iter().any(|m| !m.is_finite())
        {
            return bad("normalize_std/normalize_mean", "must be finite, std non-zero".into());
        }
        if self.num_body_landmarks != MEDIAPIPE33_LEN || self.num_landmarks < MEDIAPIPE33_LEN + AUX_LANDMARKS {
            return bad(
                "num_landmarks/num_body_landmarks",
                format!(
                    "{} / {} (need 33 body + {AUX_LANDMARKS} auxiliary)",
                    self.num_landmarks, self.num_body_landmarks
                ),
            );
        }
        if self.values_per_landmark < EXPECTED_VALUES.len()
            || self
                .landmark_values
                .iter()
                .take(5)
                .map(String::as_str)
                .ne(EXPECTED_VALUES)
        {
            return bad(
                "landmark_values",
                format!(
                    "{:?} (expected to start with {EXPECTED_VALUES:?})",
                    self.landmark_values
                ),
            );
        }
        if self
            .keypoint_names
            .iter()
            .map(String::as_str)
            .ne(mediapipe33_names().iter().copied())
        {
            return bad("keypoint_names", "not the MediaPipe-33 layout".into());
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn toml_text() -> String {
        let names: Vec<String> = mediapipe33_names().iter().map(|n| format!("{n:?}")).collect();
        format!(
            r#"
name = "blazepose_landmark_full"
file = "blazepose_landmark_full.onnx"
kind = "blazepose_landmarks"
input_name = "input_1"
input_width = 256
input_height = 256
layout = "nhwc"
channel_order = "rgb"
letterbox = true
normalize_mean = [0.0, 0.0, 0.0]
normalize_std = [255.0, 255.0, 255.0]
landmarks_output = "Identity"
num_landmarks = 39
num_body_landmarks = 33
values_per_landmark = 5
landmark_values = ["x_px", "y_px", "z", "visibility_logit", "presence_logit"]
presence_output = "Identity_1"
presence_activation = "none"
keypoint_names = [{}]
"#,
            names.join(", ")
        )
    }

    #[test]
    fn parses_the_prepared_format_and_rejects_wrong_layouts() {
        let d = LandmarkDescription::from_toml_str(&toml_text(), Path::new("x.toml")).unwrap();
        assert_eq!(d.input_side(), 256);
        assert!(!d.presence_is_logit());
        assert_eq!(
            d.model_path(Path::new("/m/x.toml")),
            PathBuf::from("/m/blazepose_landmark_full.onnx")
        );
        let e = LandmarkDescription::from_toml_str(
            &toml_text().replace("input_height = 256", "input_height = 128"),
            Path::new("x"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("square"), "{e}");
        let e = LandmarkDescription::from_toml_str(&toml_text().replace("\"nose\"", "\"snout\""), Path::new("x"))
            .unwrap_err();
        assert!(e.to_string().contains("keypoint_names"), "{e}");
        let e = LandmarkDescription::from_toml_str(
            &toml_text().replace("num_landmarks = 39", "num_landmarks = 33"),
            Path::new("x"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("auxiliary"), "{e}");
        assert!(matches!(
            LandmarkDescription::from_toml_str("x = ", Path::new("x")),
            Err(LandmarkDescriptionError::Parse { .. })
        ));
    }
}
