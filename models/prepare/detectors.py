"""Person detector / keypoint models: SSD-MobileNetV2 (objectron npm package) and BlazePose
(mediapipe PyPI wheel): extract the TFLite files, convert to ONNX, write model description
TOMLs and anchors. Verification against LiteRT is verify.py's job (run right after)."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np

import fetch
import mediapipe_graphs as mg
from tflite_to_onnx import convert_file

OBJECTRON = ("@mediapipe/objectron", "0.4.1675468480")
MEDIAPIPE = ("mediapipe", "0.10.21")
ONNXRUNTIME = ("onnxruntime", "1.32.0")
SSD_MEMBER = "/third_party/mediapipe/modules/objectron/object_detection_ssd_mobilenetv2_oidv4_fp16.tflite"
LABELMAP_MEMBER = "/object_detection_oidv4_labelmap.txt"


def _packed_ranges(loader_js: str) -> dict[str, tuple[int, int]]:
    """Byte ranges of the files inside the emscripten packed-assets .data file."""
    entries = re.findall(r'\{"filename":\s*"([^"]+)",\s*"start":\s*(\d+),\s*"end":\s*(\d+)', loader_js)
    if not entries:
        raise fetch.FetchError("packed-assets loader JS: no file ranges found")
    return {name: (int(s), int(e)) for name, s, e in entries}


def prepare_onnxruntime(cache: Path) -> dict[str, object]:
    """Copy libonnxruntime.so from the onnxruntime wheel installed in the venv (same file as in
    the PyPI wheel; pip installed it from there)."""
    import onnxruntime  # noqa: PLC0415  (venv package)

    if onnxruntime.__version__ != ONNXRUNTIME[1]:
        raise RuntimeError(f"venv has onnxruntime {onnxruntime.__version__}, need {ONNXRUNTIME[1]}")
    src = Path(onnxruntime.__file__).parent / "capi" / f"libonnxruntime.so.{ONNXRUNTIME[1]}"
    if not src.exists():
        raise RuntimeError(f"{src} missing from the onnxruntime wheel")
    dst = cache / "onnxruntime" / src.name
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src, dst)
    lic = Path(onnxruntime.__file__).parent / "LICENSE"
    if lic.exists():
        shutil.copy2(lic, dst.parent / "LICENSE")
    return {"path": str(dst.relative_to(cache)), "inner_path": f"onnxruntime/capi/{src.name}"}


def prepare_ssd(cache: Path, tmp: Path) -> None:
    out = cache / "detectors"
    out.mkdir(parents=True, exist_ok=True)
    src_dir = cache / "sources" / "objectron"
    with fetch.npm_tarball(f"{OBJECTRON[0]}@{OBJECTRON[1]}", tmp) as tgz:
        fetch.extract_tgz(tgz, ["package/objectron_solution_packed_assets.data",
                                "package/objectron_solution_packed_assets_loader.js",
                                "package/objectron_solution_simd_wasm_bin.wasm",
                                "package/package.json"], src_dir)
    ranges = _packed_ranges((src_dir / "objectron_solution_packed_assets_loader.js").read_text())
    data = (src_dir / "objectron_solution_packed_assets.data").read_bytes()
    s, e = ranges[SSD_MEMBER]
    tfl = src_dir / "object_detection_ssd_mobilenetv2_oidv4_fp16.tflite"
    tfl.write_bytes(data[s:e])
    ls, le = ranges[LABELMAP_MEMBER]
    labels = data[ls:le].decode().splitlines()
    (out / "oidv4_labelmap.txt").write_text("\n".join(labels) + "\n")
    wasm = (src_dir / "objectron_solution_simd_wasm_bin.wasm").read_bytes()
    key = b"object_detection_ssd_mobilenetv2_oidv4_fp16.tflite"
    anchors_opt = mg.SsdAnchorOptions.from_message(mg.find_options(wasm, key, mg.EXT_SSD_ANCHORS))
    dec = mg.DetectionDecoding.from_message(mg.find_options(wasm, key, mg.EXT_TENSORS_TO_DETECTIONS))
    itt = mg.ImageToTensor.from_message(mg.find_options(wasm, key, mg.EXT_IMAGE_TO_TENSOR))
    nms = mg.Nms.from_message(mg.find_options(wasm, key + b"*", mg.EXT_NMS, window=3000))
    anchors = mg.ssd_anchors(anchors_opt)
    if len(anchors) != dec.num_boxes:
        raise RuntimeError(f"SSD anchors: generated {len(anchors)}, model has {dec.num_boxes}")
    if dec.reverse_output_order:
        raise RuntimeError("SSD graph unexpectedly uses reverse_output_order")
    person = labels.index("Person")
    model = convert_file(tfl, out / "ssd_mobilenetv2_oidv4.onnx",
                         doc=f"SSD-MobileNetV2 OIDv4 from npm {OBJECTRON[0]}@{OBJECTRON[1]}")
    mg.save_anchors(anchors, out / "ssd_mobilenetv2_oidv4_anchors")
    mean, std = itt.mean_std()
    mg.write_toml(out / "ssd_mobilenetv2_oidv4.toml", {
        "name": "ssd_mobilenetv2_oidv4",
        "file": "ssd_mobilenetv2_oidv4.onnx",
        "kind": "ssd_anchors",
        "input_name": model.graph.input[0].name,
        "input_width": itt.width,
        "input_height": itt.height,
        "layout": "nhwc",
        "channel_order": "rgb",
        "letterbox": itt.keep_aspect_ratio,
        "normalize_mean": [mean] * 3,
        "normalize_std": [std] * 3,
        "boxes_output": "raw_outputs/box_encodings",
        "scores_output": "raw_outputs/class_predictions",
        "score_activation": "sigmoid" if dec.sigmoid_score else "none",
        "num_classes": dec.num_classes,
        "num_boxes": dec.num_boxes,
        "person_class": person,
        "labels_file": "oidv4_labelmap.txt",
        "box_coder": "ssd_yxhw",
        "box_scale": [dec.y_scale, dec.x_scale, dec.h_scale, dec.w_scale],
        "apply_exponential_on_box_size": dec.apply_exponential_on_box_size,
        "min_score_thresh": dec.min_score_thresh,
        "nms_iou_threshold": nms.min_suppression_threshold,
        "nms_algorithm": nms.algorithm,
        "anchors_file": "ssd_mobilenetv2_oidv4_anchors.npy",
    }, {"anchors": mg.anchors_table(anchors_opt)}, header=f"""
Model description for the Rust detector (format: docs/models.md). Generated by
models/prepare/detectors.py from npm {OBJECTRON[0]}@{OBJECTRON[1]}; every number below was decoded
from the graph compiled into objectron_solution_simd_wasm_bin.wasm (ObjectDetectionOidV4Subgraph).
box_coder ssd_yxhw: raw box = [ty, tx, th, tw]; cy = ty/box_scale[0]*anchor.h + anchor.cy,
cx = tx/box_scale[1]*anchor.w + anchor.cx, h = exp(th/box_scale[2])*anchor.h, w = exp(tw/box_scale[3])*anchor.w
(normalized 0..1 image coordinates of the network input). Class 0 is background.""")


def prepare_blazepose(cache: Path, tmp: Path) -> None:
    out = cache / "detectors"
    out.mkdir(parents=True, exist_ok=True)
    src_dir = cache / "sources" / "mediapipe"
    with fetch.pypi_wheel(MEDIAPIPE[0], MEDIAPIPE[1], tmp) as whl:
        fetch.extract_zip(whl, ["mediapipe/modules/pose_detection/*.tflite",
                                "mediapipe/modules/pose_landmark/*.tflite",
                                "mediapipe/python/_framework_bindings*.so",
                                "mediapipe-*.dist-info/LICENSE"], src_dir)
    so = next((src_dir / "mediapipe" / "python").glob("_framework_bindings*.so")).read_bytes()
    det_key = b"mediapipe/modules/pose_detection/pose_detection.tflite"
    a_opt = mg.SsdAnchorOptions.from_message(mg.find_options(so, det_key, mg.EXT_SSD_ANCHORS))
    dec = mg.DetectionDecoding.from_message(mg.find_options(so, det_key, mg.EXT_TENSORS_TO_DETECTIONS))
    itt = mg.ImageToTensor.from_message(mg.find_options(so, det_key, mg.EXT_IMAGE_TO_TENSOR))
    nms = mg.Nms.from_message(mg.find_options(so, det_key, mg.EXT_NMS, window=2000))
    lm_key = b"N9mediapipe20PoseLandmarkByRoiCpuE"
    lm_itt = mg.ImageToTensor.from_message(mg.find_options(so, lm_key, mg.EXT_IMAGE_TO_TENSOR, window=600))
    # free the 28 MB library: only its option bytes were needed
    for p in (src_dir / "mediapipe" / "python").glob("_framework_bindings*.so"):
        p.unlink()
    anchors = mg.ssd_anchors(a_opt)
    if len(anchors) != dec.num_boxes:
        raise RuntimeError(f"BlazePose anchors: generated {len(anchors)}, model has {dec.num_boxes}")
    det = convert_file(src_dir / "mediapipe/modules/pose_detection/pose_detection.tflite",
                       out / "blazepose_detector.onnx", doc=f"BlazePose detector from PyPI mediapipe=={MEDIAPIPE[1]}")
    mg.save_anchors(anchors, out / "blazepose_detector_anchors")
    mean, std = itt.mean_std()
    mg.write_toml(out / "blazepose_detector.toml", {
        "name": "blazepose_detector",
        "file": "blazepose_detector.onnx",
        "kind": "blazepose_detector",
        "input_name": det.graph.input[0].name,
        "input_width": itt.width,
        "input_height": itt.height,
        "layout": "nhwc",
        "channel_order": "rgb",
        "letterbox": itt.keep_aspect_ratio,
        "normalize_mean": [mean] * 3,
        "normalize_std": [std] * 3,
        "boxes_output": "Identity",
        "scores_output": "Identity_1",
        "score_activation": "sigmoid" if dec.sigmoid_score else "none",
        "score_clipping_thresh": dec.score_clipping_thresh,
        "num_classes": dec.num_classes,
        "num_boxes": dec.num_boxes,
        "person_class": 0,
        "box_coder": "mediapipe_xywh",
        "box_scale": [dec.x_scale, dec.y_scale, dec.w_scale, dec.h_scale],
        "apply_exponential_on_box_size": dec.apply_exponential_on_box_size,
        "num_coords": dec.num_coords,
        "box_coord_offset": dec.box_coord_offset,
        "keypoint_coord_offset": dec.keypoint_coord_offset,
        "num_keypoints": dec.num_keypoints,
        "num_values_per_keypoint": dec.num_values_per_keypoint,
        "keypoint_names": ["hip_center", "full_body_circle", "shoulder_center", "upper_body_circle"],
        "min_score_thresh": dec.min_score_thresh,
        "nms_iou_threshold": nms.min_suppression_threshold,
        "nms_algorithm": nms.algorithm,
        "anchors_file": "blazepose_detector_anchors.npy",
    }, {"anchors": mg.anchors_table(a_opt)}, header=f"""
Model description for the Rust detector (format: docs/models.md). Generated by
models/prepare/detectors.py from PyPI mediapipe=={MEDIAPIPE[1]}; every number below was decoded from the
PoseDetectionCpu graph compiled into mediapipe/python/_framework_bindings.so.
box_coder mediapipe_xywh: raw row = [tx, ty, tw, th, k0x, k0y, ..., k3x, k3y] in input pixels;
cx = tx/box_scale[0]*anchor.w + anchor.cx, cy = ty/box_scale[1]*anchor.h + anchor.cy,
w = tw/box_scale[2]*anchor.w, h = th/box_scale[3]*anchor.h (anchors have w = h = 1);
keypoint k: x = kx/box_scale[0]*anchor.w + anchor.cx (same for y). Scores: clip to
+-score_clipping_thresh, then sigmoid. Input is letterboxed (keep aspect ratio, pad).""")
    lm = convert_file(src_dir / "mediapipe/modules/pose_landmark/pose_landmark_full.tflite",
                      out / "blazepose_landmark_full.onnx", doc=f"BlazePose GHUM full landmark model from PyPI mediapipe=={MEDIAPIPE[1]}")
    mean, std = lm_itt.mean_std()
    mg.write_toml(out / "blazepose_landmark_full.toml", {
        "name": "blazepose_landmark_full",
        "file": "blazepose_landmark_full.onnx",
        "kind": "blazepose_landmarks",
        "input_name": lm.graph.input[0].name,
        "input_width": lm_itt.width,
        "input_height": lm_itt.height,
        "layout": "nhwc",
        "channel_order": "rgb",
        "letterbox": lm_itt.keep_aspect_ratio,
        "normalize_mean": [mean] * 3,
        "normalize_std": [std] * 3,
        "landmarks_output": "Identity",
        "num_landmarks": 39,
        "num_body_landmarks": 33,
        "values_per_landmark": 5,
        "landmark_values": ["x_px", "y_px", "z", "visibility_logit", "presence_logit"],
        "presence_output": "Identity_1",
        "presence_activation": "none",
        "segmentation_output": "Identity_2",
        "heatmap_output": "Identity_3",
        "world_landmarks_output": "Identity_4",
        "keypoint_names": BLAZEPOSE_33,
    }, {}, header=f"""
Model description for the Rust keypoint code (format: docs/models.md). Generated by
models/prepare/detectors.py from PyPI mediapipe=={MEDIAPIPE[1]} (pose_landmark_full.tflite; input
options decoded from the PoseLandmarkByRoiCpu graph in _framework_bindings.so).
Input: the person ROI (from the detector's hip-centre/full-body-circle keypoints, rotated
upright, letterboxed) at 256x256, RGB scaled to [0, 1]. Landmarks: x, y in input pixels (0..256),
z relative depth (same scale as x), visibility/presence logits (apply sigmoid). Rows 33..38 are
auxiliary ROI landmarks. presence_output is already a probability (the model ends in a sigmoid).""")


BLAZEPOSE_33 = [
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
    "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel", "right_heel",
    "left_foot_index", "right_foot_index",
]


def tflite_sources(cache: Path) -> dict[str, Path]:
    """ONNX file name -> the original TFLite it was converted from (kept for verify.py)."""
    return {
        "ssd_mobilenetv2_oidv4.onnx": cache / "sources/objectron/object_detection_ssd_mobilenetv2_oidv4_fp16.tflite",
        "blazepose_detector.onnx": cache / "sources/mediapipe/mediapipe/modules/pose_detection/pose_detection.tflite",
        "blazepose_landmark_full.onnx": cache / "sources/mediapipe/mediapipe/modules/pose_landmark/pose_landmark_full.tflite",
    }


def input_range(toml: dict[str, object]) -> tuple[float, float]:
    mean = float(toml["normalize_mean"][0])  # type: ignore[index]
    std = float(toml["normalize_std"][0])  # type: ignore[index]
    return (0.0 - mean) / std, (255.0 - mean) / std


def drop_large_sources(cache: Path) -> None:
    """The packed .data and wasm are only needed during preparation."""
    for p in ["sources/objectron/objectron_solution_packed_assets.data",
              "sources/objectron/objectron_solution_simd_wasm_bin.wasm"]:
        f = cache / p
        if f.exists():
            f.unlink()


_ = np  # numpy is used by the imported helpers; keep the import explicit for type checkers
