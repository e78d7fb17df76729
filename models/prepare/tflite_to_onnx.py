"""Convert a float TFLite model (fp16/int8 weights allowed) to ONNX.

Written for the MediaPipe SSD / BlazePose models, which tflite2onnx cannot convert
(DENSIFY, PAD). Only the operators met in those models are supported; anything else is a
clear error, never a silent mis-conversion.

Constant sub-graphs (DENSIFY of a sparse weight, DEQUANTIZE of fp16/int8 weights) are
evaluated once at conversion time, so the ONNX graph holds plain float32 initializers.

The ONNX graph keeps the TFLite interface (NHWC input, same output shapes and names).
Internally 4-D activations are carried in NCHW; transposes are inserted only where an
operator needs the other layout (they are cached, so each tensor is transposed at most once).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import onnx
import tflite
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
TO_NCHW = [0, 3, 1, 2]
TO_NHWC = [0, 2, 3, 1]

_TFL_DTYPES: dict[int, np.dtype] = {
    tflite.TensorType.FLOAT32: np.dtype(np.float32),
    tflite.TensorType.FLOAT16: np.dtype(np.float16),
    tflite.TensorType.INT32: np.dtype(np.int32),
    tflite.TensorType.UINT8: np.dtype(np.uint8),
    tflite.TensorType.INT64: np.dtype(np.int64),
    tflite.TensorType.INT8: np.dtype(np.int8),
}
_OP_NAMES = {v: k for k, v in tflite.BuiltinOperator.__dict__.items() if not k.startswith("_")}


class ConversionError(RuntimeError):
    pass


def _options(op: "tflite.Operator", cls: type) -> object:
    table = op.BuiltinOptions()
    if table is None:
        raise ConversionError(f"operator without {cls.__name__}")
    opts = cls()
    opts.Init(table.Bytes, table.Pos)
    return opts


def _index_vector(kind: int, table: object) -> np.ndarray:
    classes = {
        tflite.SparseIndexVector.Int32Vector: tflite.Int32Vector,
        tflite.SparseIndexVector.Uint16Vector: tflite.Uint16Vector,
        tflite.SparseIndexVector.Uint8Vector: tflite.Uint8Vector,
    }
    if kind not in classes:
        raise ConversionError(f"unsupported sparse index vector type {kind}")
    vec = classes[kind]()
    vec.Init(table.Bytes, table.Pos)
    return vec.ValuesAsNumpy().astype(np.int64)


def densify(shape: list[int], values: np.ndarray, sp: "tflite.SparsityParameters") -> np.ndarray:
    """Expand a TFLite sparse tensor (TACO-style dim metadata, optional blocks) to dense."""
    rank = len(shape)
    order = sp.TraversalOrderAsNumpy().astype(np.int64)
    block_map = sp.BlockMapAsNumpy().astype(np.int64) if sp.BlockMapLength() else np.zeros(0, np.int64)
    levels = len(order)
    pos = np.zeros(1, np.int64)
    coords = np.zeros((1, levels), np.int64)
    for level in range(levels):
        md = sp.DimMetadata(level)
        dim = int(order[level])
        if md.Format() == tflite.DimensionType.DENSE:
            n = md.DenseSize()
            pos = (pos[:, None] * n + np.arange(n)[None, :]).reshape(-1)
            coords = np.repeat(coords, n, axis=0)
            coords[:, dim] = np.tile(np.arange(n), len(coords) // n)
        else:
            seg = _index_vector(md.ArraySegmentsType(), md.ArraySegments())
            idx = _index_vector(md.ArrayIndicesType(), md.ArrayIndices())
            starts, ends = seg[pos], seg[pos + 1]
            counts = ends - starts
            new_pos = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts) + np.arange(counts.sum())
            coords = np.repeat(coords, counts, axis=0)
            coords[:, dim] = idx[new_pos]
            pos = new_pos
    dense = np.zeros(shape, values.dtype)
    full = coords[:, :rank].copy()
    for k, orig_dim in enumerate(block_map):
        block = sp.DimMetadata(int(np.where(order == rank + k)[0][0])).DenseSize()
        full[:, orig_dim] = full[:, orig_dim] * block + coords[:, rank + k]
    dense[tuple(full.T)] = values[pos]
    return dense


@dataclass
class _Value:
    name: str  # ONNX name holding the tensor in its native (TFLite) layout
    shape: list[int]
    nchw: str | None = None  # ONNX name of the NCHW copy of a 4-D tensor, when made


class TfliteToOnnx:
    def __init__(self, model_bytes: bytes) -> None:
        self.model = tflite.Model.GetRootAsModel(model_bytes, 0)
        if self.model.SubgraphsLength() != 1:
            raise ConversionError("only single-subgraph models are supported")
        self.g = self.model.Subgraphs(0)
        self.nodes: list[onnx.NodeProto] = []
        self.inits: list[onnx.TensorProto] = []
        self.consts: dict[int, np.ndarray] = {}
        self.values: dict[int, _Value] = {}
        self._uid = 0

    # --- helpers -----------------------------------------------------------------------
    def _name(self, base: str) -> str:
        self._uid += 1
        return f"{base}__{self._uid}"

    def _tensor(self, i: int) -> "tflite.Tensor":
        return self.g.Tensors(i)

    def _tname(self, i: int) -> str:
        return self._tensor(i).Name().decode()

    def _shape(self, i: int) -> list[int]:
        t = self._tensor(i)
        return t.ShapeAsNumpy().tolist() if t.ShapeLength() else []

    def _raw_const(self, i: int) -> np.ndarray | None:
        t = self._tensor(i)
        buf = self.model.Buffers(t.Buffer())
        if buf is None or buf.DataLength() == 0:
            return None
        dtype = _TFL_DTYPES.get(t.Type())
        if dtype is None:
            raise ConversionError(f"tensor {t.Name()!r}: unsupported type {t.Type()}")
        data = np.frombuffer(buf.DataAsNumpy().tobytes(), dtype=dtype)
        if t.Sparsity() is not None:
            return data  # flat sparse values; DENSIFY expands them
        return data.reshape(self._shape(i))

    def const(self, i: int) -> np.ndarray | None:
        if i not in self.consts:
            raw = self._raw_const(i)
            if raw is None:
                return None
            self.consts[i] = raw
        return self.consts[i]

    def _init(self, arr: np.ndarray, base: str) -> str:
        name = self._name(base)
        self.inits.append(numpy_helper.from_array(np.ascontiguousarray(arr), name))
        return name

    def _node(self, op: str, inputs: list[str], base: str, **attrs: object) -> str:
        out = self._name(base)
        self.nodes.append(helper.make_node(op, inputs, [out], name=out, **attrs))
        return out

    def native(self, i: int) -> str:
        if i in self.values:
            return self.values[i].name
        c = self.const(i)
        if c is None:
            raise ConversionError(f"tensor {self._tname(i)!r} used before it is produced")
        return self._init(c.astype(np.float32) if c.dtype == np.float16 else c, self._tname(i))

    def as_nchw(self, i: int) -> str:
        v = self.values.get(i)
        if v is None:
            c = self.const(i)
            if c is None or c.ndim != 4:
                raise ConversionError(f"tensor {self._tname(i)!r} cannot be given in NCHW")
            return self._init(c.transpose(TO_NCHW).astype(np.float32), self._tname(i) + "_nchw")
        if v.nchw is None:
            v.nchw = self._node("Transpose", [v.name], self._tname(i) + "_nchw", perm=TO_NCHW)
        return v.nchw

    def set_nchw(self, i: int, name: str) -> None:
        """Record an op output produced in NCHW; its native copy is made lazily."""
        self.values[i] = _Value(name="", shape=self._shape(i), nchw=name)

    def set_native(self, i: int, name: str) -> None:
        self.values[i] = _Value(name=name, shape=self._shape(i))

    def resolve_native(self, i: int) -> str:
        v = self.values[i]
        if not v.name:
            v.name = self._node("Transpose", [v.nchw], self._tname(i), perm=TO_NHWC)
        return v.name

    def _activation(self, x: str, fused: int) -> str:
        A = tflite.ActivationFunctionType
        if fused == A.NONE:
            return x
        if fused == A.RELU:
            return self._node("Relu", [x], "relu")
        if fused == A.RELU6:
            return self._clip(x, 0.0, 6.0)
        if fused == A.RELU_N1_TO_1:
            return self._clip(x, -1.0, 1.0)
        if fused == A.TANH:
            return self._node("Tanh", [x], "tanh")
        raise ConversionError(f"unsupported fused activation {fused}")

    def _clip(self, x: str, lo: float, hi: float) -> str:
        lo_n = self._init(np.array(lo, np.float32), "clip_lo")
        hi_n = self._init(np.array(hi, np.float32), "clip_hi")
        return self._node("Clip", [x, lo_n, hi_n], "clip")

    @staticmethod
    def _same_pads(in_hw: list[int], k_hw: list[int], s_hw: list[int], d_hw: list[int]) -> list[int]:
        begins, ends = [], []
        for n, k, s, d in zip(in_hw, k_hw, s_hw, d_hw):
            out = -(-n // s)
            total = max((out - 1) * s + (k - 1) * d + 1 - n, 0)
            begins.append(total // 2)
            ends.append(total - total // 2)
        return begins + ends

    def _pads(self, padding: int, in_shape: list[int], k_hw: list[int], s_hw: list[int], d_hw: list[int]) -> list[int]:
        if padding == tflite.Padding.VALID:
            return [0, 0, 0, 0]
        return self._same_pads(in_shape[1:3], k_hw, s_hw, d_hw)

    # --- operators ---------------------------------------------------------------------
    def _ins(self, op: "tflite.Operator") -> list[int]:
        return [op.Inputs(k) for k in range(op.InputsLength())]

    def _outs(self, op: "tflite.Operator") -> list[int]:
        return [op.Outputs(k) for k in range(op.OutputsLength())]

    def _all_const(self, op: "tflite.Operator") -> bool:
        return all(i < 0 or (i not in self.values and self.const(i) is not None) for i in self._ins(op))

    def op_dequantize(self, op: "tflite.Operator") -> None:
        (i,), (o,) = self._ins(op), self._outs(op)
        c = self.const(i)
        if c is None or i in self.values:
            raise ConversionError("DEQUANTIZE of a non-constant tensor")
        t = self._tensor(i)
        q = t.Quantization()
        if c.dtype in (np.int8, np.uint8) and q is not None and q.ScaleLength():
            scale, zp = q.ScaleAsNumpy(), q.ZeroPointAsNumpy()
            axis = q.QuantizedDimension()
            shp = [1] * c.ndim
            if scale.size > 1:
                shp[axis] = scale.size
            c = (c.astype(np.float32) - zp.reshape(shp)) * scale.reshape(shp)
        self.consts[o] = c.astype(np.float32)

    def op_densify(self, op: "tflite.Operator") -> None:
        (i,), (o,) = self._ins(op), self._outs(op)
        t = self._tensor(i)
        vals = self.const(i)
        if vals is None or t.Sparsity() is None:
            raise ConversionError("DENSIFY of a non-constant or non-sparse tensor")
        self.consts[o] = densify(self._shape(o), vals.reshape(-1), t.Sparsity())

    def _conv(self, op: "tflite.Operator", depthwise: bool) -> None:
        ins, (o,) = self._ins(op), self._outs(op)
        x, w_i = ins[0], ins[1]
        b_i = ins[2] if len(ins) > 2 else -1
        w = self.const(w_i)
        if w is None:
            raise ConversionError("convolution with non-constant weights")
        in_shape = self._shape(x)
        if depthwise:
            opts = _options(op, tflite.DepthwiseConv2DOptions)
            cin = in_shape[3]
            weight = w.transpose(3, 0, 1, 2)  # [1,H,W,C*M] -> [C*M,1,H,W]
            group = cin
        else:
            opts = _options(op, tflite.Conv2DOptions)
            weight = w.transpose(0, 3, 1, 2)  # [O,H,W,I] -> [O,I,H,W]
            group = 1
        k_hw = [int(w.shape[1]), int(w.shape[2])]
        s_hw = [opts.StrideH(), opts.StrideW()]
        d_hw = [opts.DilationHFactor(), opts.DilationWFactor()]
        pads = self._pads(opts.Padding(), in_shape, k_hw, s_hw, d_hw)
        inputs = [self.as_nchw(x), self._init(weight.astype(np.float32), self._tname(w_i))]
        if b_i >= 0:
            inputs.append(self._init(self.const(b_i).astype(np.float32), self._tname(b_i)))
        y = self._node("Conv", inputs, "conv", kernel_shape=k_hw, strides=s_hw, dilations=d_hw, pads=pads, group=group)
        self.set_nchw(o, self._activation(y, opts.FusedActivationFunction()))

    def op_conv_2d(self, op: "tflite.Operator") -> None:
        self._conv(op, depthwise=False)

    def op_depthwise_conv_2d(self, op: "tflite.Operator") -> None:
        self._conv(op, depthwise=True)

    def op_max_pool_2d(self, op: "tflite.Operator") -> None:
        (x,), (o,) = self._ins(op), self._outs(op)
        opts = _options(op, tflite.Pool2DOptions)
        k_hw, s_hw = [opts.FilterHeight(), opts.FilterWidth()], [opts.StrideH(), opts.StrideW()]
        pads = self._pads(opts.Padding(), self._shape(x), k_hw, s_hw, [1, 1])
        y = self._node("MaxPool", [self.as_nchw(x)], "maxpool", kernel_shape=k_hw, strides=s_hw, pads=pads)
        self.set_nchw(o, self._activation(y, opts.FusedActivationFunction()))

    def op_add(self, op: "tflite.Operator") -> None:
        (a, b), (o,) = self._ins(op), self._outs(op)
        opts = _options(op, tflite.AddOptions)
        shp_o = self._shape(o)
        a_4d = a in self.values and len(self._shape(a)) == 4
        b_4d = b in self.values and len(self._shape(b)) == 4
        if a_4d and b_4d and self._shape(a) == self._shape(b) == shp_o:
            y = self._node("Add", [self.as_nchw(a), self.as_nchw(b)], "add")
            self.set_nchw(o, self._activation(y, opts.FusedActivationFunction()))
            return
        y = self._node("Add", [self.native(a) if a not in self.values else self.resolve_native(a),
                               self.native(b) if b not in self.values else self.resolve_native(b)], "add")
        self.set_native(o, self._activation(y, opts.FusedActivationFunction()))

    def op_logistic(self, op: "tflite.Operator") -> None:
        (x,), (o,) = self._ins(op), self._outs(op)
        v = self.values[x]
        if v.nchw is not None and not v.name:
            self.set_nchw(o, self._node("Sigmoid", [v.nchw], "sigmoid"))
        else:
            self.set_native(o, self._node("Sigmoid", [self.resolve_native(x)], "sigmoid"))

    def op_pad(self, op: "tflite.Operator") -> None:
        ins, (o,) = self._ins(op), self._outs(op)
        x, p = ins[0], ins[1]
        pads = self.const(p)
        if pads is None:
            raise ConversionError("PAD with non-constant paddings")
        pads = pads.astype(np.int64)
        if len(self._shape(x)) == 4:
            pads = pads[TO_NCHW]
            onnx_pads = np.concatenate([pads[:, 0], pads[:, 1]])
            y = self._node("Pad", [self.as_nchw(x), self._init(onnx_pads, "pads")], "pad", mode="constant")
            self.set_nchw(o, y)
        else:
            onnx_pads = np.concatenate([pads[:, 0], pads[:, 1]])
            y = self._node("Pad", [self.resolve_native(x), self._init(onnx_pads, "pads")], "pad", mode="constant")
            self.set_native(o, y)

    def op_depth_to_space(self, op: "tflite.Operator") -> None:
        (x,), (o,) = self._ins(op), self._outs(op)
        opts = _options(op, tflite.DepthToSpaceOptions)
        # TensorFlow's NHWC depth_to_space is the ONNX DCR mode.
        y = self._node("DepthToSpace", [self.as_nchw(x)], "d2s", blocksize=opts.BlockSize(), mode="DCR")
        self.set_nchw(o, y)

    def op_resize_bilinear(self, op: "tflite.Operator") -> None:
        (x, s), (o,) = self._ins(op), self._outs(op)
        opts = _options(op, tflite.ResizeBilinearOptions)
        size = self.const(s)
        if size is None:
            raise ConversionError("RESIZE_BILINEAR with non-constant size")
        n, _, _, c = self._shape(x)
        sizes = self._init(np.array([n, c, int(size[0]), int(size[1])], np.int64), "sizes")
        if opts.AlignCorners():
            mode = "align_corners"
        elif opts.HalfPixelCenters():
            mode = "half_pixel"
        else:
            mode = "asymmetric"
        y = self._node("Resize", [self.as_nchw(x), "", "", sizes], "resize", mode="linear",
                       coordinate_transformation_mode=mode)
        self.set_nchw(o, y)

    def op_reshape(self, op: "tflite.Operator") -> None:
        ins, (o,) = self._ins(op), self._outs(op)
        shape = self._init(np.array(self._shape(o), np.int64), "shape")
        self.set_native(o, self._node("Reshape", [self.resolve_native(ins[0]), shape], "reshape"))

    def op_concatenation(self, op: "tflite.Operator") -> None:
        ins, (o,) = self._ins(op), self._outs(op)
        opts = _options(op, tflite.ConcatenationOptions)
        rank = len(self._shape(o))
        axis = opts.Axis() % rank
        if rank == 4 and all(i in self.values for i in ins):
            y = self._node("Concat", [self.as_nchw(i) for i in ins], "concat", axis=TO_NCHW.index(axis))
            self.set_nchw(o, self._activation(y, opts.FusedActivationFunction()))
        else:
            names = [self.resolve_native(i) if i in self.values else self.native(i) for i in ins]
            y = self._node("Concat", names, "concat", axis=axis)
            self.set_native(o, self._activation(y, opts.FusedActivationFunction()))

    # --- driver ------------------------------------------------------------------------
    def convert(self, graph_name: str) -> onnx.ModelProto:
        g = self.g
        inputs = []
        for k in range(g.InputsLength()):
            i = g.Inputs(k)
            if self._tensor(i).Type() != tflite.TensorType.FLOAT32:
                raise ConversionError("only float32 model inputs are supported")
            self.set_native(i, self._tname(i))
            inputs.append(helper.make_tensor_value_info(self._tname(i), TensorProto.FLOAT, self._shape(i)))
        handlers: dict[str, Callable[["tflite.Operator"], None]] = {
            "DEQUANTIZE": self.op_dequantize,
            "DENSIFY": self.op_densify,
            "CONV_2D": self.op_conv_2d,
            "DEPTHWISE_CONV_2D": self.op_depthwise_conv_2d,
            "MAX_POOL_2D": self.op_max_pool_2d,
            "ADD": self.op_add,
            "LOGISTIC": self.op_logistic,
            "PAD": self.op_pad,
            "DEPTH_TO_SPACE": self.op_depth_to_space,
            "RESIZE_BILINEAR": self.op_resize_bilinear,
            "RESHAPE": self.op_reshape,
            "CONCATENATION": self.op_concatenation,
        }
        for k in range(g.OperatorsLength()):
            op = g.Operators(k)
            oc = self.model.OperatorCodes(op.OpcodeIndex())
            code = max(oc.BuiltinCode(), oc.DeprecatedBuiltinCode())
            name = _OP_NAMES.get(code, str(code))
            if name not in handlers:
                raise ConversionError(f"unsupported TFLite operator {name} (op #{k})")
            handlers[name](op)
        outputs = []
        for k in range(g.OutputsLength()):
            i = g.Outputs(k)
            out_name = self._tname(i)
            src = self.resolve_native(i)
            self.nodes.append(helper.make_node("Identity", [src], [out_name], name=out_name + "__out"))
            outputs.append(helper.make_tensor_value_info(out_name, TensorProto.FLOAT, self._shape(i)))
        graph = helper.make_graph(self.nodes, graph_name, inputs, outputs, self.inits)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                                  producer_name="aircap-models-prepare")
        model.ir_version = 8
        onnx.checker.check_model(model)
        return model


def convert_file(src: Path, dst: Path, doc: str = "") -> onnx.ModelProto:
    model = TfliteToOnnx(src.read_bytes()).convert(dst.stem)
    if doc:
        model.doc_string = doc
    dst.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(dst))
    return model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    a = ap.parse_args()
    convert_file(a.src, a.dst)
    print(f"wrote {a.dst}")


if __name__ == "__main__":
    main()
