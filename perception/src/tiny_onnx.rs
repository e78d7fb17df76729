//! A minimal ONNX protobuf writer and the tiny SSD test model built with it, so that tests and
//! benchmarks run the real ONNX Runtime session without large files or Python.
//!
//! Only what the test models need: float/int64 initializers as `raw_data`, nodes without
//! attributes, fixed-shape float inputs/outputs, one opset.

use super::model_description::{
    AnchorOptions, BoxCoder, ChannelOrder, Layout, ModelDescription, ModelKind, ScoreActivation,
};

fn varint(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn key(out: &mut Vec<u8>, field: u32, wire: u8) {
    varint(out, ((field as u64) << 3) | wire as u64);
}

fn int_field(out: &mut Vec<u8>, field: u32, v: i64) {
    key(out, field, 0);
    varint(out, v as u64);
}

fn bytes_field(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    key(out, field, 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

const FLOAT: i64 = 1;
const INT64: i64 = 7;

/// An ONNX graph under construction.
#[derive(Debug, Default)]
pub struct OnnxGraph {
    nodes: Vec<Vec<u8>>,
    initializers: Vec<Vec<u8>>,
    inputs: Vec<Vec<u8>>,
    outputs: Vec<Vec<u8>>,
}

fn value_info(name: &str, dims: &[i64]) -> Vec<u8> {
    let mut shape = Vec::new();
    for &d in dims {
        let mut dim = Vec::new();
        int_field(&mut dim, 1, d);
        bytes_field(&mut shape, 1, &dim);
    }
    let mut tensor = Vec::new();
    int_field(&mut tensor, 1, FLOAT);
    bytes_field(&mut tensor, 2, &shape);
    let mut ty = Vec::new();
    bytes_field(&mut ty, 1, &tensor);
    let mut vi = Vec::new();
    bytes_field(&mut vi, 1, name.as_bytes());
    bytes_field(&mut vi, 2, &ty);
    vi
}

fn tensor(name: &str, dims: &[i64], data_type: i64, raw: &[u8]) -> Vec<u8> {
    let mut t = Vec::new();
    for &d in dims {
        int_field(&mut t, 1, d);
    }
    int_field(&mut t, 2, data_type);
    bytes_field(&mut t, 8, name.as_bytes());
    bytes_field(&mut t, 9, raw);
    t
}

impl OnnxGraph {
    pub fn input(&mut self, name: &str, dims: &[i64]) -> &mut Self {
        self.inputs.push(value_info(name, dims));
        self
    }

    pub fn output(&mut self, name: &str, dims: &[i64]) -> &mut Self {
        self.outputs.push(value_info(name, dims));
        self
    }

    pub fn float_initializer(&mut self, name: &str, dims: &[i64], values: &[f32]) -> &mut Self {
        let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers.push(tensor(name, dims, FLOAT, &raw));
        self
    }

    pub fn int64_initializer(&mut self, name: &str, values: &[i64]) -> &mut Self {
        let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers
            .push(tensor(name, &[values.len() as i64], INT64, &raw));
        self
    }

    pub fn node(&mut self, op_type: &str, inputs: &[&str], outputs: &[&str]) -> &mut Self {
        let mut n = Vec::new();
        for i in inputs {
            bytes_field(&mut n, 1, i.as_bytes());
        }
        for o in outputs {
            bytes_field(&mut n, 2, o.as_bytes());
        }
        bytes_field(&mut n, 3, format!("{op_type}_{}", self.nodes.len()).as_bytes());
        bytes_field(&mut n, 4, op_type.as_bytes());
        self.nodes.push(n);
        self
    }

    /// The serialised `ModelProto` (IR version 8, default-domain opset 13).
    pub fn to_model_bytes(&self, graph_name: &str) -> Vec<u8> {
        let mut g = Vec::new();
        for n in &self.nodes {
            bytes_field(&mut g, 1, n);
        }
        bytes_field(&mut g, 2, graph_name.as_bytes());
        for t in &self.initializers {
            bytes_field(&mut g, 5, t);
        }
        for i in &self.inputs {
            bytes_field(&mut g, 11, i);
        }
        for o in &self.outputs {
            bytes_field(&mut g, 12, o);
        }
        let mut m = Vec::new();
        int_field(&mut m, 1, 8);
        bytes_field(&mut m, 2, b"aircap-tiny-onnx");
        bytes_field(&mut m, 7, &g);
        let mut opset = Vec::new();
        bytes_field(&mut opset, 1, b"");
        int_field(&mut opset, 2, 13);
        bytes_field(&mut m, 8, &opset);
        m
    }
}

/// Input side of [`tiny_ssd_model`]; the grid is `TINY_GRID × TINY_GRID` cells.
pub const TINY_INPUT_PX: u32 = 32;
pub const TINY_GRID: u32 = 4;

/// A 32×32 NHWC "SSD" with one anchor per cell of a 4×4 grid (anchor = the cell):
/// - person logit of a cell = 8 × mean normalised red value of the cell's pixels, so a white
///   cell scores sigmoid(8) ≈ 0.9997 and a black one ≈ 0.0003;
/// - box encoding `th` = 5·ln 2 × mean normalised green of the cell, others 0, so a white cell
///   decodes to its anchor with doubled height (exercising the exponential box coder).
///
/// Returns the description (as the preparation would write it) and the model bytes.
pub fn tiny_ssd_model() -> (ModelDescription, Vec<u8>) {
    let side = TINY_INPUT_PX as usize;
    let grid = TINY_GRID as usize;
    let cell = side / grid;
    let n_in = side * side * 3;
    let n_anchor = grid * grid;
    let per_cell = (cell * cell) as f32;
    let mut ws = vec![0f32; n_in * n_anchor];
    let mut wb = vec![0f32; n_in * n_anchor * 4];
    for y in 0..side {
        for x in 0..side {
            let anchor = (y / cell) * grid + x / cell;
            let red = (y * side + x) * 3;
            let green = red + 1;
            ws[red * n_anchor + anchor] = 8.0 / per_cell;
            wb[green * n_anchor * 4 + anchor * 4 + 2] = 5.0 * std::f32::consts::LN_2 / per_cell;
        }
    }
    let s = side as i64;
    let mut g = OnnxGraph::default();
    g.input("image", &[1, s, s, 3])
        .output("scores", &[1, n_anchor as i64, 1])
        .output("boxes", &[1, n_anchor as i64, 4])
        .int64_initializer("flat_shape", &[1, n_in as i64])
        .int64_initializer("scores_shape", &[1, n_anchor as i64, 1])
        .int64_initializer("boxes_shape", &[1, n_anchor as i64, 4])
        .float_initializer("w_scores", &[n_in as i64, n_anchor as i64], &ws)
        .float_initializer("w_boxes", &[n_in as i64, 4 * n_anchor as i64], &wb)
        .float_initializer("b_boxes", &[4 * n_anchor as i64], &vec![0.0; 4 * n_anchor])
        .node("Reshape", &["image", "flat_shape"], &["flat"])
        .node("MatMul", &["flat", "w_scores"], &["logits"])
        .node("Reshape", &["logits", "scores_shape"], &["scores"])
        .node("MatMul", &["flat", "w_boxes"], &["enc"])
        .node("Add", &["enc", "b_boxes"], &["enc_b"])
        .node("Reshape", &["enc_b", "boxes_shape"], &["boxes"]);
    let desc = ModelDescription {
        name: "tiny_ssd".into(),
        file: "tiny_ssd.onnx".into(),
        kind: ModelKind::SsdAnchors,
        input_name: "image".into(),
        input_width: TINY_INPUT_PX,
        input_height: TINY_INPUT_PX,
        layout: Layout::Nhwc,
        channel_order: ChannelOrder::Rgb,
        letterbox: false,
        normalize_mean: [127.5; 3],
        normalize_std: [127.5; 3],
        boxes_output: "boxes".into(),
        scores_output: Some("scores".into()),
        score_activation: ScoreActivation::Sigmoid,
        score_clipping_thresh: None,
        num_classes: 1,
        num_boxes: Some(n_anchor),
        person_class: 0,
        box_coder: BoxCoder::SsdYxhw,
        box_scale: [10.0, 10.0, 5.0, 5.0],
        apply_exponential_on_box_size: true,
        box_coord_offset: 0,
        min_score_thresh: 0.3,
        nms_iou_threshold: 0.3,
        nms_algorithm: None,
        anchors: Some(AnchorOptions {
            num_layers: 1,
            min_scale: 0.25,
            max_scale: 0.25,
            input_size_width: TINY_INPUT_PX,
            input_size_height: TINY_INPUT_PX,
            anchor_offset_x: 0.5,
            anchor_offset_y: 0.5,
            strides: vec![TINY_INPUT_PX / TINY_GRID],
            aspect_ratios: vec![1.0],
            reduce_boxes_in_lowest_layer: false,
            interpolated_scale_aspect_ratio: 0.0,
            fixed_anchor_size: false,
            feature_map_width: vec![],
            feature_map_height: vec![],
        }),
        num_coords: None,
        keypoint_coord_offset: None,
        num_keypoints: None,
        num_values_per_keypoint: None,
    };
    (desc, g.to_model_bytes("tiny_ssd"))
}

/// The description of [`tiny_ssd_model`] as TOML (what a `.toml` next to the model holds).
pub fn tiny_ssd_description_toml() -> String {
    r#"name = "tiny_ssd"
file = "tiny_ssd.onnx"
kind = "ssd_anchors"
input_name = "image"
input_width = 32
input_height = 32
layout = "nhwc"
channel_order = "rgb"
letterbox = false
normalize_mean = [127.5, 127.5, 127.5]
normalize_std = [127.5, 127.5, 127.5]
boxes_output = "boxes"
scores_output = "scores"
score_activation = "sigmoid"
num_classes = 1
num_boxes = 16
person_class = 0
box_coder = "ssd_yxhw"
box_scale = [10.0, 10.0, 5.0, 5.0]
apply_exponential_on_box_size = true
min_score_thresh = 0.3
nms_iou_threshold = 0.3

[anchors]
generator = "mediapipe_ssd_anchors"
num_layers = 1
min_scale = 0.25
max_scale = 0.25
input_size_width = 32
input_size_height = 32
anchor_offset_x = 0.5
anchor_offset_y = 0.5
strides = [8]
aspect_ratios = [1.0]
reduce_boxes_in_lowest_layer = false
interpolated_scale_aspect_ratio = 0.0
fixed_anchor_size = false
"#
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_encode_like_protobuf() {
        let mut v = Vec::new();
        varint(&mut v, 300);
        assert_eq!(v, [0xac, 0x02]);
        let mut v = Vec::new();
        int_field(&mut v, 1, 8);
        assert_eq!(v, [0x08, 0x08]);
    }

    #[test]
    fn tiny_model_description_is_consistent() {
        let (desc, bytes) = tiny_ssd_model();
        desc.validate().unwrap();
        let from_toml =
            ModelDescription::from_toml_str(&tiny_ssd_description_toml(), std::path::Path::new("tiny.toml")).unwrap();
        assert_eq!(from_toml, desc);
        let anchors = crate::anchors::ssd_anchors(desc.anchors.as_ref().unwrap());
        assert_eq!(anchors.len(), 16);
        assert!((anchors[5].x_center - 0.375).abs() < 1e-6 && (anchors[5].w - 0.25).abs() < 1e-6);
        assert!(bytes.len() > 16 * 32 * 32 * 3 * 4);
    }
}
