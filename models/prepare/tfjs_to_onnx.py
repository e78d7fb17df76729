"""Convert a TF.js graph model (model.json + weight shards) to ONNX, with only the `onnx`
package: our own converter, as tflite_to_onnx.py is for TFLite.

Scope: the ops of the MoveNet single-pose graphs (a MobileNetV2 FPN with heatmap heads and
in-graph keypoint decoding). An op outside that set is refused by name, never guessed.
Layout: the graph stays NHWC as in TensorFlow; convolutions and resizes are wrapped in
NHWC<->NCHW transposes (ONNX Runtime's optimiser fuses the back-to-back pairs).

Semantics that are not one-to-one (checked numerically by verify.py against TF.js itself):
- TF `SAME` padding = ONNX `auto_pad = SAME_UPPER` (the extra row/column at the end).
- `ResizeBilinear(half_pixel_centers=True, align_corners=False)` = ONNX `Resize` linear,
  `half_pixel` (both clamp to the edge pixel).
- `FloorDiv` on int32 = ONNX integer `Div` (truncation): equal for the non-negative indices
  (ArgMax results) MoveNet divides; any other FloorDiv input is refused.
- `ArgMax` gives int32 as TF asked (`output_type`), via a Cast of ONNX's int64.
- Weights stored float16 ("quantization": float16) are widened to float32, as TF.js does.
"""
from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 13

_DTYPES = {"DT_FLOAT": (np.float32, TensorProto.FLOAT), "DT_INT32": (np.int32, TensorProto.INT32),
           "DT_INT64": (np.int64, TensorProto.INT64)}
_NP = {"float32": np.float32, "int32": np.int32, "float16": np.float16, "uint8": np.uint8, "uint16": np.uint16}


class ConversionError(RuntimeError):
    pass


def load_weights(model_json: Path) -> dict[str, np.ndarray]:
    """The graph's constants from the weight shards (float16-stored weights widened)."""
    model = json.loads(model_json.read_text())
    out: dict[str, np.ndarray] = {}
    for group in model["weightsManifest"]:
        data = b"".join((model_json.parent / p).read_bytes() for p in group["paths"])
        off = 0
        for w in group["weights"]:
            shape = [int(s) for s in w["shape"]]
            n = int(np.prod(shape)) if shape else 1
            q = w.get("quantization")
            if q is not None:
                if q.get("dtype") != "float16" or "scale" in q or "min" in q:
                    raise ConversionError(f"weight {w['name']}: quantization {q} is not supported (float16 only)")
                raw = np.frombuffer(data, np.float16, n, off).astype(np.float32)
                off += 2 * n
            else:
                dt = _NP.get(w["dtype"])
                if dt is None:
                    raise ConversionError(f"weight {w['name']}: dtype {w['dtype']} is not supported")
                raw = np.frombuffer(data, dt, n, off).copy()
                off += np.dtype(dt).itemsize * n
            out[w["name"]] = raw.reshape(shape)
        if off != len(data):
            raise ConversionError(f"weight shards of {model_json.name}: {len(data)} bytes, manifest uses {off}")
    return out


def _attr(node: dict, key: str, default=None):
    a = node.get("attr", {}).get(key)
    if a is None:
        return default
    if "list" in a:
        lst = a["list"]
        if "s" in lst:
            return [base64.b64decode(x).decode() for x in lst["s"]]
        if "i" in lst:
            return [int(x) for x in lst["i"]]
        return []
    if "s" in a:
        return base64.b64decode(a["s"]).decode()
    if "i" in a:
        return int(a["i"])
    if "f" in a:
        return float(a["f"])
    if "b" in a:
        return bool(a["b"])
    if "type" in a:
        return a["type"]
    return default


class _Builder:
    def __init__(self, weights: dict[str, np.ndarray]) -> None:
        self.weights = weights
        self.nodes: list[onnx.NodeProto] = []
        self.inits: dict[str, onnx.TensorProto] = {}
        self.n = 0

    def fresh(self, hint: str) -> str:
        self.n += 1
        return f"{hint}__{self.n}"

    def const(self, value: np.ndarray, hint: str) -> str:
        name = self.fresh(hint)
        self.inits[name] = numpy_helper.from_array(np.asarray(value), name)
        return name

    def op(self, op_type: str, inputs: list[str], out: str | None = None, n_out: int = 1, **attrs) -> list[str]:
        outs = [out] if out is not None and n_out == 1 else [self.fresh(op_type) for _ in range(n_out)]
        self.nodes.append(helper.make_node(op_type, inputs, outs, name=self.fresh(op_type), **attrs))
        return outs

    def const_value(self, name: str) -> np.ndarray:
        if name not in self.weights:
            raise ConversionError(f"{name} must be a constant (a weight), it is computed in the graph")
        return self.weights[name]


def _tensor_name(ref: str) -> str:
    """A TF data input reference (`node`, `node:1`) as an ONNX value name."""
    node, _, idx = ref.partition(":")
    return node if idx in ("", "0") else f"{node}:{idx}"


def convert(model_json: Path, onnx_path: Path, doc: str, input_name: str = "input") -> onnx.ModelProto:
    """Convert `model_json` (+ its shards) to `onnx_path`; returns the ONNX model."""
    model = json.loads(model_json.read_text())
    if model.get("format") != "graph-model":
        raise ConversionError(f"{model_json}: format {model.get('format')!r} is not a TF.js graph model")
    weights = load_weights(model_json)
    b = _Builder(weights)
    nodes = model["modelTopology"]["node"]
    sig = model.get("signature", {})
    graph_inputs: list[onnx.ValueInfoProto] = []
    to_nchw, to_nhwc = [0, 3, 1, 2], [0, 2, 3, 1]
    for node in nodes:
        op, name = node["op"], node["name"]
        # `^node` control inputs only order execution in TF (no data): dropped.
        ins = [_tensor_name(i) for i in node.get("input", []) if not i.startswith("^")]
        if op == "Const":
            if name not in weights:
                raise ConversionError(f"Const {name} has no weight in the manifest")
            b.inits[name] = numpy_helper.from_array(weights[name], name)
        elif op == "Placeholder":
            dims = [int(d["size"]) for d in _attr(node, "shape", {}).get("shape", {}).get("dim", [])] \
                if isinstance(_attr(node, "shape"), dict) else []
            spec = sig.get("inputs", {}).get(f"{name}:0", {})
            dtype = spec.get("dtype") or _attr(node, "dtype")
            if dtype not in _DTYPES:
                raise ConversionError(f"input {name}: dtype {dtype} is not supported")
            if not dims:
                dims = [int(d["size"]) for d in spec.get("tensorShape", {}).get("dim", [])]
            graph_inputs.append(helper.make_tensor_value_info(input_name, _DTYPES[dtype][1], dims))
            if name != input_name:
                b.op("Identity", [input_name], name)
        elif op in ("_FusedConv2D", "FusedDepthwiseConv2dNative", "DepthwiseConv2dNative", "Conv2D"):
            _conv(b, node, ins, to_nchw, to_nhwc)
        elif op == "ResizeBilinear":
            if _attr(node, "align_corners", False) or not _attr(node, "half_pixel_centers", False):
                raise ConversionError(f"{name}: only half_pixel_centers=True, align_corners=False is supported")
            size = b.const_value(ins[1]).astype(np.int64)
            x = b.op("Transpose", [ins[0]], perm=to_nchw)[0]
            shape_src = b.op("Shape", [x])[0]
            nc = b.op("Slice", [shape_src, b.const(np.array([0], np.int64), "s0"), b.const(np.array([2], np.int64), "s2")])[0]
            sizes = b.op("Concat", [nc, b.const(size, "hw")], axis=0)[0]
            y = b.op("Resize", [x, "", "", sizes], mode="linear", coordinate_transformation_mode="half_pixel")[0]
            b.op("Transpose", [y], name, perm=to_nhwc)
        elif op in ("AddV2", "Add", "Sub", "Mul", "RealDiv"):
            b.op({"AddV2": "Add", "Add": "Add", "Sub": "Sub", "Mul": "Mul", "RealDiv": "Div"}[op], ins, name)
        elif op == "SquaredDifference":
            d = b.op("Sub", ins)[0]
            b.op("Mul", [d, d], name)
        elif op == "FloorDiv":
            if _attr(node, "T") != "DT_INT32":
                raise ConversionError(f"{name}: FloorDiv only on int32 (non-negative indices)")
            b.op("Div", ins, name)
        elif op in ("Sigmoid", "Sqrt", "Identity", "Relu"):
            b.op(op, ins, name)
        elif op == "Relu6":
            b.op("Clip", [ins[0], b.const(np.float32(0), "zero"), b.const(np.float32(6), "six")], name)
        elif op == "Cast":
            dst = _attr(node, "DstT")
            if dst not in _DTYPES:
                raise ConversionError(f"{name}: cast to {dst} is not supported")
            b.op("Cast", ins, name, to=_DTYPES[dst][1])
        elif op == "Reshape":
            b.op("Reshape", [ins[0], b.const(b.const_value(ins[1]).astype(np.int64), "shape")], name)
        elif op == "ExpandDims":
            axis = np.atleast_1d(b.const_value(ins[1])).astype(np.int64)
            b.op("Unsqueeze", [ins[0], b.const(axis, "axes")], name)
        elif op == "Squeeze":
            axes = _attr(node, "squeeze_dims", [])
            if not axes:
                raise ConversionError(f"{name}: Squeeze without squeeze_dims is not supported")
            b.op("Squeeze", [ins[0], b.const(np.array(axes, np.int64), "axes")], name)
        elif op == "Unpack":
            axis, num = _attr(node, "axis", 0), _attr(node, "num")
            parts = b.op("Split", [ins[0]], n_out=num, axis=axis) if num > 1 else [ins[0]]
            for k, p in enumerate(parts):
                b.op("Squeeze", [p, b.const(np.array([axis], np.int64), "axes")], name if k == 0 else f"{name}:{k}")
        elif op == "Pack":
            axis = _attr(node, "axis", 0)
            ax = b.const(np.array([axis], np.int64), "axes")
            parts = [b.op("Unsqueeze", [i, ax])[0] for i in ins]
            b.op("Concat", parts, name, axis=axis)
        elif op == "ConcatV2":
            axis = int(b.const_value(ins[-1]))
            b.op("Concat", ins[:-1], name, axis=axis)
        elif op == "ArgMax":
            axis = int(b.const_value(ins[1]))
            out_t = _attr(node, "output_type", "DT_INT64")
            r = b.op("ArgMax", [ins[0]], axis=axis, keepdims=0)[0]
            if out_t == "DT_INT64":
                b.op("Identity", [r], name)
            else:
                b.op("Cast", [r], name, to=_DTYPES[out_t][1])
        elif op == "GatherNd":
            idx = b.op("Cast", [ins[1]], to=TensorProto.INT64)[0]
            b.op("GatherND", [ins[0], idx], name)
        else:
            raise ConversionError(f"TF op {op} (node {name}) is not supported by tfjs_to_onnx.py")
    outputs = []
    for key, spec in sig.get("outputs", {}).items():
        tname = _tensor_name(key)
        dims = [int(d["size"]) for d in spec.get("tensorShape", {}).get("dim", [])]
        outputs.append(helper.make_tensor_value_info(tname, _DTYPES[spec["dtype"]][1], dims))
    if not outputs:
        raise ConversionError(f"{model_json}: the signature names no outputs")
    used = {i for n in b.nodes for i in n.input}
    inits = [t for k, t in b.inits.items() if k in used]
    graph = helper.make_graph(b.nodes, model_json.stem.replace("-", "_"), graph_inputs, outputs, inits)
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="aircap tfjs_to_onnx",
                          doc_string=doc)
    m.ir_version = 8
    m = onnx.shape_inference.infer_shapes(m)
    onnx.checker.check_model(m, full_check=True)
    onnx_path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(m, str(onnx_path))
    return m


def add_outputs(model: onnx.ModelProto, names: list[str]) -> onnx.ModelProto:
    """A copy of `model` that also outputs the named intermediate values (for verification)."""
    m = onnx.ModelProto()
    m.CopyFrom(model)
    known = {v.name: v for v in list(m.graph.value_info) + list(m.graph.output)}
    for n in names:
        if n in {o.name for o in m.graph.output}:
            continue
        v = known.get(n)
        if v is None:
            raise ConversionError(f"{n} is not a value of the converted graph")
        m.graph.output.append(v)
    return m


def _conv(b: _Builder, node: dict, ins: list[str], to_nchw: list[int], to_nhwc: list[int]) -> None:
    op, name = node["op"], node["name"]
    if _attr(node, "data_format", "NHWC") != "NHWC":
        raise ConversionError(f"{name}: data_format {_attr(node, 'data_format')} is not supported")
    strides = _attr(node, "strides", [1, 1, 1, 1])
    dil = _attr(node, "dilations", [1, 1, 1, 1])
    pad = _attr(node, "padding")
    if pad not in ("SAME", "VALID"):
        raise ConversionError(f"{name}: padding {pad} is not supported")
    fused = _attr(node, "fused_ops", []) if op.startswith(("_Fused", "Fused")) else []
    if any(f not in ("BiasAdd", "Relu", "Relu6") for f in fused) or (fused and fused[0] != "BiasAdd"):
        raise ConversionError(f"{name}: fused ops {fused} are not supported")
    w = b.const_value(ins[1])
    if "Depthwise" in op:
        kh, kw, cin, mult = w.shape
        wt = w.transpose(2, 3, 0, 1).reshape(cin * mult, 1, kh, kw)
        group = cin
    else:
        wt = w.transpose(3, 2, 0, 1)
        group = 1
    conv_in = [b.op("Transpose", [ins[0]], perm=to_nchw)[0], b.const(np.ascontiguousarray(wt, np.float32), "w")]
    if fused:
        conv_in.append(b.const(b.const_value(ins[2]).astype(np.float32), "b"))
    y = b.op("Conv", conv_in, strides=strides[1:3], dilations=dil[1:3], group=group,
             auto_pad="SAME_UPPER" if pad == "SAME" else "VALID")[0]
    if "Relu6" in fused:
        y = b.op("Clip", [y, b.const(np.float32(0), "zero"), b.const(np.float32(6), "six")])[0]
    elif "Relu" in fused:
        y = b.op("Relu", [y])[0]
    b.op("Transpose", [y], name, perm=to_nhwc)
