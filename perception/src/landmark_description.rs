//! The landmark (2D keypoint) model description (`blazepose_landmark_*.toml`,
//! `movenet_thunder.toml`; format in docs/models.md), read through the one loader in
//! [`crate::description`]. Two families: BlazePose landmarks (regressed rows on a rotated
//! crop, MediaPipe-33 + auxiliary points) and MoveNet single-pose (heatmaps decoded in the
//! graph, COCO-17). Only what the Rust side uses is read; unknown keys are ignored. Pure:
//! parsing and validation only.
//!
//! The keypoint *names* are checked against the layout the caller decodes with
//! ([`LandmarkDescription::require_keypoint_names`]): the layouts themselves live in
//! `aircap_body::keypoints`, which this crate does not depend on.

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use crate::description::DescriptionError;
use crate::description::{self, Description};

/// Number of body keypoints in the MediaPipe BlazePose layout.
pub const MEDIAPIPE33_LEN: usize = 33;

/// The landmark rows the model must have beyond the 33 body points: 33 = hip centre, 34 = a
/// point on the circle around the body (MediaPipe's tracking ROI is built from them).
pub const AUX_LANDMARKS: usize = 2;

/// Number of keypoints in the COCO-17 layout (MoveNet).
pub const COCO17_LEN: usize = 17;

/// The model family, which fixes how its output is decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkKind {
    /// BlazePose GHUM landmark model (lite / full / heavy): rows `x_px, y_px, z, visibility
    /// logit, presence logit` in crop-input pixels, plus a pose-presence output.
    BlazeposeLandmarks,
    /// MoveNet single-pose (Thunder / Lightning): `[1, 1, 17, 3]` rows `y, x` normalised to the
    /// crop and a score, decoded from the heatmaps inside the graph.
    MovenetSinglepose,
}

/// The element type of the model input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputDtype {
    /// `(x − mean) / std` as float32.
    #[default]
    Float32,
    /// The raw 0..255 values as int32 (MoveNet); mean 0 and std 1 are required.
    Int32,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct LandmarkDescription {
    pub name: String,
    pub file: String,
    pub kind: LandmarkKind,
    pub input_name: String,
    pub input_width: u32,
    pub input_height: u32,
    #[serde(default)]
    pub input_dtype: InputDtype,
    pub layout: String,
    pub channel_order: String,
    pub normalize_mean: [f32; 3],
    pub normalize_std: [f32; 3],
    pub landmarks_output: String,
    pub num_landmarks: usize,
    pub num_body_landmarks: usize,
    pub values_per_landmark: usize,
    pub landmark_values: Vec<String>,
    /// The pose-presence output (BlazePose; MoveNet has none).
    #[serde(default)]
    pub presence_output: Option<String>,
    /// `"none"` when the model already ends in a sigmoid, `"sigmoid"` otherwise.
    #[serde(default = "no_activation")]
    pub presence_activation: String,
    pub keypoint_names: Vec<String>,
}

fn no_activation() -> String {
    "none".into()
}

const BLAZEPOSE_VALUES: [&str; 5] = ["x_px", "y_px", "z", "visibility_logit", "presence_logit"];
const MOVENET_VALUES: [&str; 3] = ["y_norm", "x_norm", "score"];

impl LandmarkDescription {
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self, DescriptionError> {
        description::parse(text, origin)
    }

    pub fn load(path: &Path) -> Result<Self, DescriptionError> {
        description::load(path)
    }

    /// The checks [`Self::load`] runs (for descriptions built in code).
    pub fn validate(&self) -> Result<(), DescriptionError> {
        <Self as Description>::validate(self)
    }

    pub fn model_path(&self, description_path: &Path) -> PathBuf {
        description::model_path(description_path, &self.file)
    }

    /// The input side (the input is square).
    pub fn input_side(&self) -> usize {
        self.input_width as usize
    }

    pub fn presence_is_logit(&self) -> bool {
        self.presence_activation.eq_ignore_ascii_case("sigmoid")
    }

    fn validate_blazepose(&self) -> Result<(), DescriptionError> {
        if self.num_body_landmarks != MEDIAPIPE33_LEN || self.num_landmarks < MEDIAPIPE33_LEN + AUX_LANDMARKS {
            return Err(self.invalid(
                "num_landmarks/num_body_landmarks",
                format!(
                    "{} / {} (need 33 body + {AUX_LANDMARKS} auxiliary)",
                    self.num_landmarks, self.num_body_landmarks
                ),
            ));
        }
        if self.values_per_landmark < BLAZEPOSE_VALUES.len()
            || self
                .landmark_values
                .iter()
                .take(5)
                .map(String::as_str)
                .ne(BLAZEPOSE_VALUES)
        {
            return Err(self.invalid(
                "landmark_values",
                format!(
                    "{:?} (expected to start with {BLAZEPOSE_VALUES:?})",
                    self.landmark_values
                ),
            ));
        }
        if self.presence_output.as_deref().is_none_or(str::is_empty) {
            return Err(self.invalid("presence_output", "a BlazePose landmark model needs one"));
        }
        if self.input_dtype != InputDtype::Float32 {
            return Err(self.invalid("input_dtype", "BlazePose takes float32"));
        }
        Ok(())
    }

    fn validate_movenet(&self) -> Result<(), DescriptionError> {
        if self.num_body_landmarks != COCO17_LEN || self.num_landmarks != COCO17_LEN {
            return Err(self.invalid(
                "num_landmarks/num_body_landmarks",
                format!(
                    "{} / {} (MoveNet single-pose has {COCO17_LEN})",
                    self.num_landmarks, self.num_body_landmarks
                ),
            ));
        }
        if self.values_per_landmark != MOVENET_VALUES.len()
            || self.landmark_values.iter().map(String::as_str).ne(MOVENET_VALUES)
        {
            return Err(self.invalid(
                "landmark_values",
                format!("{:?} (expected {MOVENET_VALUES:?})", self.landmark_values),
            ));
        }
        if self.input_dtype == InputDtype::Int32 && (self.normalize_mean != [0.0; 3] || self.normalize_std != [1.0; 3])
        {
            return Err(self.invalid(
                "normalize_mean/normalize_std",
                "an int32 input takes the raw 0..255 values (mean 0, std 1)",
            ));
        }
        Ok(())
    }

    /// The pose-presence output name ("" for a model without one).
    pub fn presence_output_name(&self) -> &str {
        self.presence_output.as_deref().unwrap_or("")
    }

    /// Checks that the model's keypoints are `expected`, in that order (the layout the caller
    /// decodes with, e.g. `aircap_body::keypoints::KeypointLayout::MediaPipe33.names()`).
    pub fn require_keypoint_names(&self, expected: &[&str]) -> Result<(), DescriptionError> {
        if self
            .keypoint_names
            .iter()
            .map(String::as_str)
            .ne(expected.iter().copied())
        {
            let first_difference = self
                .keypoint_names
                .iter()
                .zip(expected)
                .position(|(a, b)| a != b)
                .unwrap_or(self.keypoint_names.len().min(expected.len()));
            return Err(self.invalid(
                "keypoint_names",
                format!(
                    "not the expected layout of {} names (first difference at index {first_difference})",
                    expected.len()
                ),
            ));
        }
        Ok(())
    }
}

impl Description for LandmarkDescription {
    const WHAT: &'static str = "landmark model";

    fn name(&self) -> &str {
        &self.name
    }

    fn file(&self) -> &str {
        &self.file
    }

    fn validate(&self) -> Result<(), DescriptionError> {
        let bad = |field: &'static str, reason: String| Err(self.invalid(field, reason));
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
        match self.kind {
            LandmarkKind::BlazeposeLandmarks => self.validate_blazepose()?,
            LandmarkKind::MovenetSinglepose => self.validate_movenet()?,
        }
        if self.keypoint_names.len() != self.num_body_landmarks {
            return bad(
                "keypoint_names",
                format!(
                    "{} names for {} body landmarks",
                    self.keypoint_names.len(),
                    self.num_body_landmarks
                ),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        (0..MEDIAPIPE33_LEN).map(|i| format!("k{i}")).collect()
    }

    fn toml_text() -> String {
        let names: Vec<String> = names().iter().map(|n| format!("{n:?}")).collect();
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
        let e = LandmarkDescription::from_toml_str(&toml_text().replace(", \"k32\"", ""), Path::new("x")).unwrap_err();
        assert!(e.to_string().contains("keypoint_names"), "{e}");
        let e = LandmarkDescription::from_toml_str(
            &toml_text().replace("num_landmarks = 39", "num_landmarks = 33"),
            Path::new("x"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("auxiliary"), "{e}");
        assert!(matches!(
            LandmarkDescription::from_toml_str("x = ", Path::new("x")),
            Err(DescriptionError::Parse { .. })
        ));
    }

    fn movenet_toml() -> String {
        let names: Vec<String> = (0..COCO17_LEN).map(|i| format!("\"c{i}\"")).collect();
        format!(
            r#"
name = "movenet_thunder"
file = "movenet_thunder.onnx"
kind = "movenet_singlepose"
source_format = "tfjs_graph_model"
input_name = "input"
input_width = 256
input_height = 256
input_dtype = "int32"
layout = "nhwc"
channel_order = "rgb"
normalize_mean = [0.0, 0.0, 0.0]
normalize_std = [1.0, 1.0, 1.0]
landmarks_output = "Identity"
num_landmarks = 17
num_body_landmarks = 17
values_per_landmark = 3
landmark_values = ["y_norm", "x_norm", "score"]
keypoint_names = [{}]
"#,
            names.join(", ")
        )
    }

    #[test]
    fn the_movenet_family_has_its_own_layout_and_int32_input() {
        let d = LandmarkDescription::from_toml_str(&movenet_toml(), Path::new("m.toml")).unwrap();
        assert_eq!(
            (d.kind, d.input_dtype),
            (LandmarkKind::MovenetSinglepose, InputDtype::Int32)
        );
        assert_eq!(d.presence_output_name(), "");
        let e = LandmarkDescription::from_toml_str(
            &movenet_toml().replace(r#"["y_norm", "x_norm", "score"]"#, r#"["x_norm", "y_norm", "score"]"#),
            Path::new("m"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("landmark_values"), "{e}");
        let e = LandmarkDescription::from_toml_str(
            &movenet_toml().replace(
                "normalize_std = [1.0, 1.0, 1.0]",
                "normalize_std = [255.0, 255.0, 255.0]",
            ),
            Path::new("m"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("raw 0..255"), "{e}");
        // A BlazePose model without its presence output is refused.
        let e = LandmarkDescription::from_toml_str(
            &toml_text().replace("presence_output = \"Identity_1\"", ""),
            Path::new("b"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("presence_output"), "{e}");
        let e = LandmarkDescription::from_toml_str(
            &movenet_toml().replace("kind = \"movenet_singlepose\"", "kind = \"openpose\""),
            Path::new("m"),
        )
        .unwrap_err();
        assert!(matches!(e, DescriptionError::Parse { .. }), "{e}");
    }

    #[test]
    fn keypoint_names_must_match_the_callers_layout() {
        let d = LandmarkDescription::from_toml_str(&toml_text(), Path::new("x.toml")).unwrap();
        let expected = names();
        let mut expected: Vec<&str> = expected.iter().map(String::as_str).collect();
        d.require_keypoint_names(&expected).unwrap();
        expected[5] = "snout";
        let e = d.require_keypoint_names(&expected).unwrap_err();
        assert!(
            e.to_string().contains("keypoint_names") && e.to_string().contains("index 5"),
            "{e}"
        );
        let e = d.require_keypoint_names(&expected[..17]).unwrap_err();
        assert!(e.to_string().contains("17 names"), "{e}");
    }
}
