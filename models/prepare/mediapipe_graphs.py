"""Read MediaPipe calculator options out of the graphs compiled into a package's binaries,
regenerate SSD anchors exactly as MediaPipe's SsdAnchorsCalculator does, and write the model
description TOML files the Rust detectors read.

The options are not copied from documentation: they are decoded from the serialized
CalculatorGraphConfig protobufs embedded in the objectron wasm binary and in mediapipe's
_framework_bindings shared library, next to the model file name they belong to.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Extension field numbers of the calculator option messages (mediapipe/calculators/...proto).
EXT_SSD_ANCHORS = 247258239
EXT_TENSORS_TO_DETECTIONS = 335742639
EXT_IMAGE_TO_TENSOR = 334361939
EXT_NMS = 55383100


class GraphError(RuntimeError):
    pass


def _varint(b: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        c = b[i]
        i += 1
        value |= (c & 0x7F) << shift
        if not c & 0x80:
            return value, i
        shift += 7


def _tag(field_no: int) -> bytes:
    v, out = field_no << 3 | 2, bytearray()
    while True:
        c, v = v & 0x7F, v >> 7
        out.append(c | 0x80 if v else c)
        if not v:
            return bytes(out)


def parse_message(b: bytes) -> dict[int, list[object]]:
    """Generic protobuf wire decoding: field number -> values (int, float32 or bytes)."""
    out: dict[int, list[object]] = {}
    i = 0
    while i < len(b):
        key, i = _varint(b, i)
        fno, wt = key >> 3, key & 7
        if wt == 0:
            v, i = _varint(b, i)
        elif wt == 5:
            v = struct.unpack_from("<f", b, i)[0]
            i += 4
        elif wt == 1:
            v = struct.unpack_from("<d", b, i)[0]
            i += 8
        elif wt == 2:
            n, i = _varint(b, i)
            v = b[i:i + n]
            i += n
        else:
            raise GraphError(f"unsupported wire type {wt}")
        out.setdefault(fno, []).append(v)
    return out


def find_options(blob: bytes, anchor: bytes, ext_field: int, window: int = 1500) -> dict[int, list[object]]:
    """Options message of extension `ext_field` in the graph that names `anchor` (a model path)."""
    pos = blob.find(anchor)
    if pos < 0:
        raise GraphError(f"{anchor!r} not found in the package binary")
    start = max(0, pos - window)
    i = blob.find(_tag(ext_field), start, pos + window)
    if i < 0:
        raise GraphError(f"options {ext_field} not found near {anchor!r}")
    n, j = _varint(blob, i + len(_tag(ext_field)))
    return parse_message(blob[j:j + n])


def _f(msg: dict[int, list[object]], fno: int, default: object) -> object:
    return msg[fno][0] if fno in msg else default


def _r(x: object) -> float:
    """float32 -> shortest decimal that round-trips to the same float32."""
    v = float(x)  # type: ignore[arg-type]
    for digits in range(6, 10):
        s = float(f"{v:.{digits}g}")
        if np.float32(s) == np.float32(v):
            return s
    return v


@dataclass
class SsdAnchorOptions:
    input_size_width: int
    input_size_height: int
    min_scale: float
    max_scale: float
    anchor_offset_x: float
    anchor_offset_y: float
    num_layers: int
    strides: list[int]
    aspect_ratios: list[float]
    reduce_boxes_in_lowest_layer: bool
    interpolated_scale_aspect_ratio: float
    fixed_anchor_size: bool
    feature_map_width: list[int] = field(default_factory=list)
    feature_map_height: list[int] = field(default_factory=list)

    @staticmethod
    def from_message(m: dict[int, list[object]]) -> "SsdAnchorOptions":
        if _f(m, 15, 0):
            raise GraphError("multiscale anchor generation is not supported")
        return SsdAnchorOptions(
            input_size_width=int(_f(m, 1, 0)), input_size_height=int(_f(m, 2, 0)),
            min_scale=_r(_f(m, 3, 0.0)), max_scale=_r(_f(m, 4, 0.0)),
            anchor_offset_x=_r(_f(m, 5, 0.5)), anchor_offset_y=_r(_f(m, 6, 0.5)),
            num_layers=int(_f(m, 7, 0)),
            feature_map_width=[int(v) for v in m.get(8, [])],
            feature_map_height=[int(v) for v in m.get(9, [])],
            strides=[int(v) for v in m.get(10, [])],
            aspect_ratios=[_r(v) for v in m.get(11, [])],
            reduce_boxes_in_lowest_layer=bool(_f(m, 12, 0)),
            interpolated_scale_aspect_ratio=_r(_f(m, 13, 1.0)),
            fixed_anchor_size=bool(_f(m, 14, 0)),
        )


def ssd_anchors(o: SsdAnchorOptions) -> np.ndarray:
    """(N, 4) float32 anchors [x_center, y_center, w, h] in normalized coordinates; a line-by-line
    port of mediapipe/calculators/tflite/ssd_anchors_calculator.cc (float32 arithmetic)."""
    f32 = np.float32

    def scale_of(i: int, n: int) -> np.float32:
        if n == 1:
            return f32((f32(o.min_scale) + f32(o.max_scale)) * f32(0.5))
        return f32(f32(o.min_scale) + f32(f32(o.max_scale) - f32(o.min_scale)) * f32(i) / f32(n - 1.0))

    anchors: list[tuple[float, float, float, float]] = []
    n_strides = len(o.strides)
    layer = 0
    while layer < o.num_layers:
        heights: list[np.float32] = []
        widths: list[np.float32] = []
        ratios: list[np.float32] = []
        scales: list[np.float32] = []
        last = layer
        while last < n_strides and o.strides[last] == o.strides[layer]:
            scale = scale_of(last, n_strides)
            if last == 0 and o.reduce_boxes_in_lowest_layer:
                ratios += [f32(1.0), f32(2.0), f32(0.5)]
                scales += [f32(0.1), scale, scale]
            else:
                for ar in o.aspect_ratios:
                    ratios.append(f32(ar))
                    scales.append(scale)
                if o.interpolated_scale_aspect_ratio > 0.0:
                    nxt = f32(1.0) if last == n_strides - 1 else scale_of(last + 1, n_strides)
                    scales.append(f32(np.sqrt(f32(scale * nxt))))
                    ratios.append(f32(o.interpolated_scale_aspect_ratio))
            last += 1
        for r, s in zip(ratios, scales):
            rs = f32(np.sqrt(r))
            heights.append(f32(s / rs))
            widths.append(f32(s * rs))
        if o.feature_map_height:
            fh, fw = o.feature_map_height[layer], o.feature_map_width[layer]
        else:
            stride = o.strides[layer]
            fh = math.ceil(o.input_size_height / stride)
            fw = math.ceil(o.input_size_width / stride)
        for y in range(fh):
            for x in range(fw):
                for k in range(len(heights)):
                    xc = f32(f32(x + o.anchor_offset_x) / f32(fw))
                    yc = f32(f32(y + o.anchor_offset_y) / f32(fh))
                    w, h = (f32(1.0), f32(1.0)) if o.fixed_anchor_size else (widths[k], heights[k])
                    anchors.append((xc, yc, w, h))
        layer = last
    return np.array(anchors, dtype=np.float32)


@dataclass
class DetectionDecoding:
    num_classes: int
    num_boxes: int
    num_coords: int
    box_coord_offset: int
    keypoint_coord_offset: int
    num_keypoints: int
    num_values_per_keypoint: int
    x_scale: float
    y_scale: float
    w_scale: float
    h_scale: float
    apply_exponential_on_box_size: bool
    reverse_output_order: bool
    sigmoid_score: bool
    score_clipping_thresh: float | None
    min_score_thresh: float
    ignore_classes: list[int]

    @staticmethod
    def from_message(m: dict[int, list[object]]) -> "DetectionDecoding":
        return DetectionDecoding(
            num_classes=int(_f(m, 1, 0)), num_boxes=int(_f(m, 2, 0)), num_coords=int(_f(m, 3, 0)),
            x_scale=_r(_f(m, 4, 0.0)), y_scale=_r(_f(m, 5, 0.0)),
            w_scale=_r(_f(m, 6, 0.0)), h_scale=_r(_f(m, 7, 0.0)),
            ignore_classes=[int(v) for v in m.get(8, [])],
            keypoint_coord_offset=int(_f(m, 9, 0)), num_keypoints=int(_f(m, 10, 0)),
            num_values_per_keypoint=int(_f(m, 11, 2)), box_coord_offset=int(_f(m, 12, 0)),
            apply_exponential_on_box_size=bool(_f(m, 13, 0)),
            reverse_output_order=bool(_f(m, 14, 0)), sigmoid_score=bool(_f(m, 15, 0)),
            score_clipping_thresh=_r(m[16][0]) if 16 in m else None,
            min_score_thresh=_r(_f(m, 19, 0.0)),
        )


@dataclass
class ImageToTensor:
    width: int
    height: int
    keep_aspect_ratio: bool
    range_min: float
    range_max: float

    @staticmethod
    def from_message(m: dict[int, list[object]]) -> "ImageToTensor":
        rng = parse_message(m[4][0]) if 4 in m else {}  # type: ignore[arg-type]
        return ImageToTensor(width=int(_f(m, 1, 0)), height=int(_f(m, 2, 0)),
                             keep_aspect_ratio=bool(_f(m, 3, 0)),
                             range_min=_r(_f(rng, 1, 0.0)), range_max=_r(_f(rng, 2, 1.0)))

    def mean_std(self) -> tuple[float, float]:
        """x_norm = (x - mean) / std for x in 0..255 maps to [range_min, range_max]."""
        std = 255.0 / (self.range_max - self.range_min)
        return -self.range_min * std + 0.0, std


@dataclass
class Nms:
    min_suppression_threshold: float
    overlap_type: str
    algorithm: str

    @staticmethod
    def from_message(m: dict[int, list[object]]) -> "Nms":
        overlap = {1: "jaccard", 2: "modified_jaccard", 3: "iou"}[int(_f(m, 4, 1))]
        algo = {0: "default", 1: "weighted"}[int(_f(m, 7, 0))]
        return Nms(_r(_f(m, 3, 1.0)), overlap, algo)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v)} to TOML")


def write_toml(path: Path, top: dict[str, object], tables: dict[str, dict[str, object]], header: str) -> None:
    lines = [f"# {line}" if line else "#" for line in header.strip().splitlines()]
    for k, v in top.items():
        if v is not None:
            lines.append(f"{k} = {_toml_value(v)}")
    for name, table in tables.items():
        lines.append("")
        lines.append(f"[{name}]")
        for k, v in table.items():
            if v is not None:
                lines.append(f"{k} = {_toml_value(v)}")
    path.write_text("\n".join(lines) + "\n")


def anchors_table(o: SsdAnchorOptions) -> dict[str, object]:
    t: dict[str, object] = {
        "generator": "mediapipe_ssd_anchors",
        "num_layers": o.num_layers,
        "min_scale": o.min_scale,
        "max_scale": o.max_scale,
        "input_size_width": o.input_size_width,
        "input_size_height": o.input_size_height,
        "anchor_offset_x": o.anchor_offset_x,
        "anchor_offset_y": o.anchor_offset_y,
        "strides": o.strides,
        "aspect_ratios": o.aspect_ratios,
        "reduce_boxes_in_lowest_layer": o.reduce_boxes_in_lowest_layer,
        "interpolated_scale_aspect_ratio": o.interpolated_scale_aspect_ratio,
        "fixed_anchor_size": o.fixed_anchor_size,
    }
    if o.feature_map_width:
        t["feature_map_width"] = o.feature_map_width
        t["feature_map_height"] = o.feature_map_height
    return t


def save_anchors(anchors: np.ndarray, base: Path) -> None:
    np.save(base.with_suffix(".npy"), anchors)
    np.savetxt(base.with_suffix(".csv"), anchors, delimiter=",", fmt="%.9g",
               header="x_center,y_center,w,h", comments="")
