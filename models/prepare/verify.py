"""Verify a prepared models/cache. Exit status 0 only if every check passes.

1. Every converted ONNX model against its original TFLite model run by LiteRT, on random
   inputs in the model's input range (3 seeds). Per output: max abs error, rel_max =
   max|onnx - tflite| / max(max|tflite|, 1), rel_l2 = ||onnx - tflite||_2 / max(||tflite||_2, 1).
   Pass: rel_l2 <= 1e-4 and rel_max <= 1e-3. For scale, the same numbers between LiteRT's own
   two CPU kernel sets (XNNPACK vs built-in) are reported as `litert_noise`.
2. The SSD detector on a real photograph (models/photos.toml): the best person box must
   overlap the hand-checked box with IoU >= 0.5.
3. The body model npz: keys, shapes, row sums, a sane rest pose.
4. The retargeted motion clips: forward kinematics gives feet on the ground and the head at
   a standing height for upright clips; the walk advances along the body's facing direction.
5. Every model converted from a TF.js graph model (MoveNet) against its original run by TF.js
   itself (the pinned @tensorflow/tfjs-* CPU backend in node, models/prepare/tfjs_reference),
   on random images and on the real photographs (whole, and the person box as a square crop):
   the final output and every head (the sigmoid heatmaps and the tensors the in-graph decoding
   gathers from) within the same tolerances as 1.
"""
from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_MODELS = HERE.parent
REL_L2_TOL = 1e-4
REL_MAX_TOL = 1e-3


class VerificationError(RuntimeError):
    pass


def _errors(got: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    d = np.abs(got.astype(np.float64) - ref.astype(np.float64))
    return {"max_abs": float(d.max()),
            "rel_max": float(d.max() / max(float(np.abs(ref).max()), 1.0)),
            "rel_l2": float(np.linalg.norm(d) / max(float(np.linalg.norm(ref)), 1.0))}


def _worst(a: dict[str, float], b: dict[str, float]) -> dict[str, float]:
    return {k: max(a.get(k, 0.0), b[k]) for k in b}


def _is_tfjs(toml_path: Path) -> bool:
    return tomllib.loads(toml_path.read_text()).get("source_format") == "tfjs_graph_model"


def verify_onnx(cache: Path, tomls: list[Path], seeds: int = 3) -> dict[str, object]:
    import onnxruntime as ort
    from ai_edge_litert.interpreter import Interpreter, OpResolverType

    sys.path.insert(0, str(HERE))
    import pose_variants
    from detectors import input_range, tflite_sources

    sources = {**tflite_sources(cache), **pose_variants.tflite_sources(cache)}
    report: dict[str, object] = {}
    for toml_path in tomls:
        if _is_tfjs(toml_path):
            continue
        desc = tomllib.loads(toml_path.read_text())
        onnx_path = toml_path.parent / desc["file"]
        tfl = sources.get(desc["file"])
        if tfl is None or not tfl.exists():
            raise VerificationError(f"{onnx_path.name}: original TFLite model missing ({tfl}); re-run prepare --force")
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        sess = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
        ref_it = Interpreter(model_path=str(tfl), experimental_op_resolver_type=OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES)
        xnn_it = Interpreter(model_path=str(tfl))
        lo, hi = input_range(desc)
        per_out: dict[str, dict[str, float]] = {}
        noise: dict[str, dict[str, float]] = {}
        for it in (ref_it, xnn_it):
            it.allocate_tensors()
        inp = ref_it.get_input_details()[0]
        for seed in range(seeds):
            x = np.random.default_rng(seed).uniform(lo, hi, inp["shape"]).astype(np.float32)
            outs = {}
            for key, it in (("ref", ref_it), ("xnn", xnn_it)):
                it.set_tensor(it.get_input_details()[0]["index"], x)
                it.invoke()
                outs[key] = {o["name"]: it.get_tensor(o["index"]).copy() for o in it.get_output_details()}
            got = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {desc["input_name"]: x})))
            for name, ref in outs["ref"].items():
                if name not in got:
                    raise VerificationError(f"{onnx_path.name}: output {name} missing from the ONNX model")
                if got[name].shape != ref.shape:
                    raise VerificationError(f"{onnx_path.name}: {name} shape {got[name].shape} != {ref.shape}")
                per_out[name] = _worst(per_out.get(name, {}), _errors(got[name], ref))
                noise[name] = _worst(noise.get(name, {}), _errors(outs["xnn"][name], ref))
        bad = [n for n, e in per_out.items() if e["rel_l2"] > REL_L2_TOL or e["rel_max"] > REL_MAX_TOL]
        report[onnx_path.name] = {"outputs": per_out, "litert_noise": noise, "input_range": [lo, hi], "seeds": seeds}
        if bad:
            raise VerificationError(
                f"{onnx_path.name} does NOT match its TFLite original on outputs {bad}: "
                f"{json.dumps({n: per_out[n] for n in bad})} (tolerance rel_l2 <= {REL_L2_TOL}, rel_max <= {REL_MAX_TOL}). "
                "The converted model is refused.")
    return report


def _load_png_rgb(path: Path) -> np.ndarray:
    """Tiny PNG reader (8-bit RGB/RGBA, non-interlaced): keeps the venv free of image libraries."""
    import struct
    import zlib

    data = path.read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise VerificationError(f"{path} is not a PNG")
    i, idat, w = 8, b"", 0
    while i < len(data):
        n, kind = struct.unpack(">I4s", data[i:i + 8])
        body = data[i + 8:i + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if depth != 8 or ctype not in (2, 6) or interlace:
                raise VerificationError("only 8-bit non-interlaced RGB(A) PNG supported")
            ch = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += body
        i += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + w * ch)
    out = np.zeros((h, w * ch), np.int32)
    prev = np.zeros(w * ch, np.int32)
    for y in range(h):
        f, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        cur = np.zeros_like(line)
        if f == 0:
            cur = line
        elif f == 2:
            cur = (line + prev) & 255
        else:
            for x in range(len(line)):
                a = cur[x - ch] if x >= ch else 0
                b, c = prev[x], prev[x - ch] if x >= ch else 0
                if f == 1:
                    pred = a
                elif f == 3:
                    pred = (a + b) // 2
                else:
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[x] = (line[x] + pred) & 255
        out[y], prev = cur, cur
    return out.reshape(h, w, ch)[:, :, :3].astype(np.uint8)


def _resize_bilinear(img: np.ndarray, w: int, h: int) -> np.ndarray:
    H, W = img.shape[:2]
    ys = np.clip((np.arange(h) + 0.5) * H / h - 0.5, 0, H - 1)
    xs = np.clip((np.arange(w) + 0.5) * W / w - 0.5, 0, W - 1)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, H - 1), np.minimum(x0 + 1, W - 1)
    fy, fx = (ys - y0)[:, None, None], (xs - x0)[None, :, None]
    im = img.astype(np.float32)
    top = im[y0][:, x0] * (1 - fx) + im[y0][:, x1] * fx
    bot = im[y1][:, x0] * (1 - fx) + im[y1][:, x1] * fx
    return top * (1 - fy) + bot * fy


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return float(inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter))


def verify_photo(cache: Path) -> dict[str, object]:
    import onnxruntime as ort

    photos = tomllib.loads((REPO_MODELS / "photos.toml").read_text())["photo"]
    desc_path = cache / "detectors" / "ssd_mobilenetv2_oidv4.toml"
    desc = tomllib.loads(desc_path.read_text())
    sess = ort.InferenceSession(str(desc_path.parent / desc["file"]), providers=["CPUExecutionProvider"])
    anchors = np.load(desc_path.parent / desc["anchors_file"])  # x, y, w, h
    sy, sx, sh, sw = desc["box_scale"]
    report: dict[str, object] = {}
    for ph in photos:
        img = _load_png_rgb(cache / ph["file"])
        H, W = img.shape[:2]
        x = (_resize_bilinear(img, desc["input_width"], desc["input_height"]) - np.array(desc["normalize_mean"], np.float32)) \
            / np.array(desc["normalize_std"], np.float32)
        out = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {desc["input_name"]: x[None].astype(np.float32)})))
        raw = out[desc["boxes_output"]][0]
        scores = 1.0 / (1.0 + np.exp(-out[desc["scores_output"]][0]))
        cy = raw[:, 0] / sy * anchors[:, 3] + anchors[:, 1]
        cx = raw[:, 1] / sx * anchors[:, 2] + anchors[:, 0]
        h = np.exp(raw[:, 2] / sh) * anchors[:, 3]
        w = np.exp(raw[:, 3] / sw) * anchors[:, 2]
        boxes = np.c_[(cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H]
        best_class = int(np.argmax(scores.max(axis=0)[1:]) + 1)
        person = scores[:, desc["person_class"]]
        k = int(np.argmax(person))
        ref = np.array(ph["person"][0]["box"], np.float64)
        iou = _iou(boxes[k], ref)
        report[ph["name"]] = {"person_score": float(person[k]), "box": [round(float(v), 1) for v in boxes[k]],
                              "reference_box": ref.tolist(), "iou": iou, "top_class": best_class}
        if person[k] < desc["min_score_thresh"] or iou < 0.5 or best_class != desc["person_class"]:
            raise VerificationError(f"SSD on {ph['name']}: person score {person[k]:.2f}, IoU {iou:.2f}, "
                                    f"top class {best_class} (want person={desc['person_class']}, score >= "
                                    f"{desc['min_score_thresh']}, IoU >= 0.5)")
    return report


BODY_KEYS = {"v_template", "f", "shapedirs", "J_regressor", "weights", "kintree_table", "joint_names",
             "coco_regressor", "coco_foot_regressor", "part_label", "vertex_colors", "part_names"}


def verify_body(cache: Path) -> dict[str, object]:
    sys.path.insert(0, str(HERE))
    from anny_body import SMPL_JOINTS, SMPL_PARENTS

    report: dict[str, object] = {}
    for name in ("anny_smpl_layout.npz", "anny_smpl_layout_lowres.npz"):
        d = np.load(cache / "body" / name)
        missing = BODY_KEYS - set(d.files)
        if missing:
            raise VerificationError(f"{name}: missing keys {sorted(missing)}")
        v, f, sd, Jr, W = d["v_template"], d["f"], d["shapedirs"], d["J_regressor"], d["weights"]
        V = len(v)
        checks = {
            "v_template V x 3 float64": v.shape == (V, 3) and v.dtype == np.float64,
            "f F x 3 int32 in range": f.ndim == 2 and f.shape[1] == 3 and f.dtype == np.int32 and f.min() >= 0 and f.max() < V,
            "shapedirs V x 3 x K, K <= 10": sd.shape[:2] == (V, 3) and 0 < sd.shape[2] <= 10,
            "J_regressor 24 x V rows sum 1": Jr.shape == (24, V) and np.allclose(Jr.sum(1), 1) and Jr.min() >= 0,
            "weights V x 24 rows sum 1": W.shape == (V, 24) and np.allclose(W.sum(1), 1) and W.min() >= 0,
            "coco_regressor 17 x V rows sum 1": d["coco_regressor"].shape == (17, V) and np.allclose(d["coco_regressor"].sum(1), 1),
            "kintree_table": d["kintree_table"].dtype == np.int64 and d["kintree_table"][0].tolist() == SMPL_PARENTS,
            "joint_names SMPL-24": [str(n) for n in d["joint_names"]] == SMPL_JOINTS,
            "no posedirs": "posedirs" not in d.files,
        }
        J = Jr @ v
        height = float(v[:, 1].max() - v[:, 1].min())
        checks["height 1.5..2.0 m"] = 1.5 < height < 2.0
        checks["left joints at +x"] = bool(J[1, 0] > 0 and J[16, 0] > 0 and J[2, 0] < 0)
        checks["head above pelvis above knees"] = bool(J[15, 1] > J[0, 1] > J[4, 1] > J[7, 1])
        nose = d["coco_regressor"][0] @ v
        checks["nose in front of head joint (+z)"] = bool(nose[2] > J[15, 2])
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise VerificationError(f"{name}: failed checks {bad}")
        report[name] = {"vertices": V, "faces": int(len(f)), "betas": int(sd.shape[2]), "height_m": round(height, 3)}
    return report


def verify_motion(cache: Path) -> dict[str, object]:
    sys.path.insert(0, str(HERE))
    from deepmimic_motion import UPRIGHT_CLIPS, forward_kinematics

    body = np.load(cache / "body" / "anny_smpl_layout.npz")
    v = body["v_template"]
    J = body["J_regressor"] @ v
    parents = [int(p) for p in body["kintree_table"][0]]
    floor = float(v[:, 1].min())
    head_top = float(v[:, 1].max()) - J[15, 1]
    feet = [7, 8, 10, 11]
    report: dict[str, object] = {}
    clips = sorted((cache / "motion").glob("*.npz"))
    if not clips:
        raise VerificationError("no motion clips in models/cache/motion")
    for path in clips:
        m = np.load(path)
        pose, transl = m["pose_axis_angle"], m["root_translation_m"]
        if pose.ndim != 3 or pose.shape[1:] != (24, 3) or transl.shape != (len(pose), 3):
            raise VerificationError(f"{path.name}: bad shapes {pose.shape} {transl.shape}")
        P, G = forward_kinematics(J, parents, pose, transl)
        contact = (P[:, feet, 1] - (J[feet, 1] - floor)).min(axis=1)
        head = P[:, 15, 1]
        top = head + np.einsum("tab,b->ta", G[:, 15], np.array([0.0, head_top, 0.0]))[:, 1]
        r = {"frames": int(len(pose)), "fps": float(m["fps"]),
             "foot_contact_m_p10_p50": [round(float(np.percentile(contact, q)), 3) for q in (10, 50)],
             "head_joint_m_median": round(float(np.median(head)), 3),
             "head_top_m_median": round(float(np.median(top)), 3)}
        clip = path.stem
        problems = []
        if abs(np.percentile(contact, 10)) > 0.02:
            problems.append("feet not on the ground")
        if contact.min() < -0.15:
            problems.append("feet deep below the ground")
        if clip in UPRIGHT_CLIPS:
            if clip in ("walk", "run") and np.median(contact) > 0.12:
                problems.append("feet off the ground in a walk/run")
            if not 1.35 <= np.median(head) <= 1.85 or not 1.45 <= np.median(top) <= 2.0:
                problems.append("head not at standing height")
            if clip == "walk" and not 1.55 <= np.median(head) <= 1.8:
                problems.append("walking head joint not at 1.55..1.8 m")
        if clip == "walk":
            travel = P[-1, 0] - P[0, 0]
            facing = G[:, 0] @ np.array([0.0, 0.0, 1.0])
            along = float(np.dot(travel[[0, 2]] / (np.linalg.norm(travel[[0, 2]]) + 1e-9), facing.mean(0)[[0, 2]]))
            r["walk_travel_m"] = round(float(np.linalg.norm(travel[[0, 2]])), 3)
            r["walk_travel_along_facing"] = round(along, 3)
            stride = P[:, 7, 2] - P[:, 8, 2]  # L - R ankle along the walking direction (+z)
            if np.linalg.norm(travel[[0, 2]]) < 0.5 or along < 0.8:
                problems.append("walk does not advance along the facing direction")
            if not (stride.max() > 0.15 and stride.min() < -0.15):
                problems.append("walk feet do not alternate")
        r["problems"] = problems
        report[clip] = r
    bad = {k: v["problems"] for k, v in report.items() if v["problems"]}  # type: ignore[index]
    if bad:
        raise VerificationError(f"motion clips failed: {bad}")
    return report


TFJS_REFERENCE = HERE / "tfjs_reference"


def tfjs_runtime(cache: Path) -> Path:
    """The pinned TF.js reference runtime (`npm ci` from tfjs_reference/package-lock.json, no
    install scripts) in CACHE/tools/tfjs_reference, reinstalled when the lock file changes."""
    import hashlib
    import shutil
    import subprocess

    lock = TFJS_REFERENCE / "package-lock.json"
    key = hashlib.sha256(lock.read_bytes() + (TFJS_REFERENCE / "package.json").read_bytes()).hexdigest()[:16]
    dst = cache / "tools" / "tfjs_reference"
    stamp = dst / ".lock.sha256"
    if not (stamp.exists() and stamp.read_text().strip() == key and (dst / "node_modules").is_dir()):
        shutil.rmtree(dst, ignore_errors=True)
        dst.mkdir(parents=True)
        for f in ("package.json", "package-lock.json"):
            shutil.copy2(TFJS_REFERENCE / f, dst / f)
        for attempt in range(1, 4):
            res = subprocess.run(["npm", "ci", "--ignore-scripts", "--no-audit", "--no-fund", "--silent"], cwd=dst,
                                 capture_output=True, text=True)
            if res.returncode == 0:
                break
            if attempt == 3:
                raise VerificationError(f"npm ci of the TF.js reference runtime failed:\n{res.stdout}\n{res.stderr}")
        stamp.write_text(key + "\n")
    shutil.copy2(TFJS_REFERENCE / "run_graph_model.js", dst / "run_graph_model.js")
    return dst


def _tfjs_run(runtime: Path, model_json: Path, inputs: list[np.ndarray], outputs: list[str],
              work: Path) -> list[dict[str, np.ndarray]]:
    """Run the TF.js graph model once per input (int32 NHWC), returning the named outputs."""
    import subprocess

    work.mkdir(parents=True, exist_ok=True)
    runs = []
    for i, x in enumerate(inputs):
        x.astype(np.int32).tofile(work / f"in{i}.bin")
        runs.append({"input": {"file": f"in{i}.bin", "dtype": "int32", "shape": list(x.shape)}})
    (work / "request.json").write_text(json.dumps({"outputs": outputs, "runs": runs}))
    res = subprocess.run(["node", str(runtime / "run_graph_model.js"), str(model_json), str(work / "request.json"),
                          str(work / "out")], capture_output=True, text=True)
    if res.returncode != 0:
        raise VerificationError(f"TF.js reference run of {model_json.name} failed:\n{res.stderr[-3000:]}")
    index = json.loads((work / "out" / "index.json").read_text())
    result = []
    for entries in index:
        r = {}
        for e in entries:
            dt = np.int32 if e["dtype"] == "int32" else np.float32
            r[e["name"]] = np.fromfile(work / "out" / e["file"], dt).reshape(e["shape"])
        result.append(r)
    return result


def _square_crop(img: np.ndarray, box: list[float]) -> np.ndarray:
    """The box's square hull (centre kept, side = the longer edge), zero-padded outside the image."""
    x0, y0, x1, y1 = box
    side = int(round(max(x1 - x0, y1 - y0)))
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    left, top = int(round(cx - side / 2)), int(round(cy - side / 2))
    out = np.zeros((side, side, 3), np.uint8)
    H, W = img.shape[:2]
    sx0, sy0, sx1, sy1 = max(left, 0), max(top, 0), min(left + side, W), min(top + side, H)
    out[sy0 - top:sy1 - top, sx0 - left:sx1 - left] = img[sy0:sy1, sx0:sx1]
    return out


def verify_tfjs(cache: Path, tomls: list[Path], seeds: int = 1) -> dict[str, object]:
    import tempfile

    import onnx
    import onnxruntime as ort

    sys.path.insert(0, str(HERE))
    import movenet
    from tfjs_to_onnx import add_outputs

    tfjs_tomls = [t for t in tomls if _is_tfjs(t)]
    if not tfjs_tomls:
        return {}
    runtime = tfjs_runtime(cache)
    photos = tomllib.loads((REPO_MODELS / "photos.toml").read_text())["photo"]
    sources = movenet.tfjs_sources(cache)
    report: dict[str, object] = {}
    for toml_path in tfjs_tomls:
        desc = tomllib.loads(toml_path.read_text())
        onnx_path = toml_path.parent / desc["file"]
        src = sources.get(desc["file"])
        if src is None or not src.exists():
            raise VerificationError(f"{onnx_path.name}: original TF.js model missing ({src}); re-run prepare --force")
        graph = json.loads(src.read_text())["modelTopology"]["node"]
        by_name = {n["name"]: n for n in graph}
        # The heads: every sigmoid (heatmaps) and every tensor the in-graph decoding gathers from.
        heads = sorted({n["name"] for n in graph if n["op"] == "Sigmoid"}
                       | {n["input"][0] for n in graph if n["op"] == "GatherNd" and n["input"][0] in by_name
                          and by_name[n["input"][0]]["op"] != "GatherNd"})
        final = desc["landmarks_output"]
        w, h = desc["input_width"], desc["input_height"]
        cases: list[tuple[str, np.ndarray]] = [
            (f"random_seed{s}", np.random.default_rng(s).integers(0, 256, (1, h, w, 3)).astype(np.int32))
            for s in range(seeds)]
        for ph in photos:
            img = _load_png_rgb(cache / ph["file"])
            cases.append((f"{ph['name']}_whole", np.rint(_resize_bilinear(img, w, h))[None].astype(np.int32)))
            crop = _square_crop(img, ph["person"][0]["box"])
            cases.append((f"{ph['name']}_person_crop", np.rint(_resize_bilinear(crop, w, h))[None].astype(np.int32)))
        model = add_outputs(onnx.load(str(onnx_path)), heads)
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        sess = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
        with tempfile.TemporaryDirectory(dir=cache) as d:
            refs = _tfjs_run(runtime, src, [x for _, x in cases], [final, *heads], Path(d))
        per_out: dict[str, dict[str, float]] = {}
        per_case: dict[str, object] = {}
        for (case, x), ref in zip(cases, refs):
            got = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {desc["input_name"]: x})))
            for name in [final, *heads]:
                if got[name].shape != ref[name].shape:
                    raise VerificationError(f"{onnx_path.name}: {name} shape {got[name].shape} != TF.js {ref[name].shape}")
                e = _errors(got[name], ref[name])
                per_out[name] = _worst(per_out.get(name, {}), e)
                if name == final:
                    per_case[case] = {**e, "keypoints_yx_score_tfjs": np.round(ref[name].reshape(-1, 3), 4).tolist()}
        bad = [n for n, e in per_out.items() if e["rel_l2"] > REL_L2_TOL or e["rel_max"] > REL_MAX_TOL]
        report[onnx_path.name] = {"reference": "TF.js CPU backend (@tensorflow/tfjs-core/-converter/-backend-cpu 4.22.0, node)",
                                  "outputs": per_out, "cases": per_case, "input_range": [0, 255]}
        if bad:
            raise VerificationError(
                f"{onnx_path.name} does NOT match its TF.js original on outputs {bad}: "
                f"{json.dumps({n: per_out[n] for n in bad})} (tolerance rel_l2 <= {REL_L2_TOL}, rel_max <= {REL_MAX_TOL}). "
                "The converted model is refused.")
    return report


def run_all(cache: Path) -> dict[str, object]:
    tomls = sorted((cache / "detectors").glob("*.toml"))
    if not tomls:
        raise VerificationError(f"no model descriptions in {cache / 'detectors'}: run scripts/prepare-models.sh")
    return {"onnx_vs_litert": verify_onnx(cache, tomls), "onnx_vs_tfjs": verify_tfjs(cache, tomls),
            "photo_detection": verify_photo(cache), "body": verify_body(cache), "motion": verify_motion(cache)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=REPO_MODELS / "cache")
    ap.add_argument("--json", type=Path, help="write the report here (default: CACHE/verification.json)")
    a = ap.parse_args()
    return main_with(a.cache, a.json)


def main_with(cache: Path, out: Path | None = None) -> int:
    try:
        report = run_all(cache)
    except (VerificationError, FileNotFoundError) as e:
        print(f"VERIFICATION FAILED: {e}", file=sys.stderr)
        return 1
    out = out or cache / "verification.json"
    out.write_text(json.dumps(report, indent=2) + "\n")
    for model, r in report["onnx_vs_litert"].items():  # type: ignore[union-attr]
        worst = max(e["rel_l2"] for e in r["outputs"].values())
        print(f"  {model}: worst rel_l2 {worst:.2e} (max abs {max(e['max_abs'] for e in r['outputs'].values()):.2e})")
    for model, r in report["onnx_vs_tfjs"].items():  # type: ignore[union-attr]
        worst = max(e["rel_l2"] for e in r["outputs"].values())
        print(f"  {model} vs TF.js: worst rel_l2 {worst:.2e} (max abs {max(e['max_abs'] for e in r['outputs'].values()):.2e})")
    for ph, r in report["photo_detection"].items():  # type: ignore[union-attr]
        print(f"  SSD on {ph}: person {r['person_score']:.2f}, IoU {r['iou']:.2f}")
    print(f"  body: {json.dumps(report['body'])}")
    print(f"  motion: {len(report['motion'])} clips pass FK checks")  # type: ignore[arg-type]
    print(f"verification passed ({out})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
