"""Prepare models/cache: fetch, extract, convert, verify, write manifest + NOTICE.

Run through scripts/prepare-models.sh (which creates the venv). Each step is skipped when its
outputs exist and its inputs (the step's code and pinned package versions) are unchanged.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Callable

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import anny_body  # noqa: E402
import deepmimic_motion  # noqa: E402
import detectors  # noqa: E402
import manifest  # noqa: E402
import movenet  # noqa: E402
import pose_variants  # noqa: E402
import verify  # noqa: E402


def _code_hash(*modules: str) -> str:
    h = hashlib.sha256()
    for m in sorted(set(modules) | {"fetch.py", "requirements.txt"}):
        h.update((HERE / m).read_bytes())
    return h.hexdigest()[:16]


class Steps:
    def __init__(self, cache: Path, force: bool) -> None:
        self.cache = cache
        self.tmp = cache / "tmp"
        self.stamp_file = cache / "stamps.json"
        self.stamps: dict[str, str] = {} if force or not self.stamp_file.exists() else json.loads(self.stamp_file.read_text())
        self.info: dict[str, object] = json.loads((cache / "prepare_info.json").read_text()) if (cache / "prepare_info.json").exists() and not force else {}
        self.ran: list[str] = []

    def run(self, name: str, key: str, outputs: list[str], fn: Callable[[], object]) -> None:
        if self.stamps.get(name) == key and all((self.cache / o).exists() for o in outputs):
            print(f"[cached] {name}")
            return
        t0 = time.time()
        print(f"[run] {name} ...", flush=True)
        result = fn()
        missing = [o for o in outputs if not (self.cache / o).exists()]
        if missing:
            raise RuntimeError(f"step {name} did not produce {missing}")
        self.stamps[name] = key
        self.info[name] = {"seconds": round(time.time() - t0, 1), "result": result}
        self.ran.append(name)
        self.stamp_file.write_text(json.dumps(self.stamps, indent=2) + "\n")
        (self.cache / "prepare_info.json").write_text(json.dumps(self.info, indent=2, default=str) + "\n")
        print(f"[done] {name} in {time.time() - t0:.1f} s", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cache", type=Path, default=HERE.parent / "cache")
    ap.add_argument("--force", action="store_true", help="redo every step")
    ap.add_argument("--verify", action="store_true", help="only verify an existing cache")
    a = ap.parse_args()
    cache: Path = a.cache
    if a.verify:
        return verify.main_with(cache)
    cache.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    s = Steps(cache, a.force)
    try:
        s.run("onnxruntime", _code_hash("detectors.py"), ["onnxruntime/libonnxruntime.so.1.32.0"],
              lambda: detectors.prepare_onnxruntime(cache))
        s.run("ssd", _code_hash("detectors.py", "tflite_to_onnx.py", "mediapipe_graphs.py"),
              ["detectors/ssd_mobilenetv2_oidv4.onnx", "detectors/ssd_mobilenetv2_oidv4.toml",
               "sources/objectron/object_detection_ssd_mobilenetv2_oidv4_fp16.tflite"],
              lambda: (detectors.prepare_ssd(cache, s.tmp), detectors.drop_large_sources(cache))[0])
        s.run("blazepose", _code_hash("detectors.py", "tflite_to_onnx.py", "mediapipe_graphs.py"),
              ["detectors/blazepose_detector.onnx", "detectors/blazepose_landmark_full.onnx"],
              lambda: detectors.prepare_blazepose(cache, s.tmp))
        # Second keypoint family (TF.js graph -> ONNX) and the other BlazePose landmark sizes;
        # steps of their own so that adding them rebuilds none of the models above.
        s.run("movenet", _code_hash("movenet.py", "tfjs_to_onnx.py", "mediapipe_graphs.py"),
              ["detectors/movenet_thunder.onnx", "detectors/movenet_thunder.toml",
               "sources/human-models/models/movenet-thunder.json", "sources/human-models/models/movenet-thunder.bin"],
              lambda: movenet.prepare(cache, s.tmp))
        s.run("blazepose_variants", _code_hash("pose_variants.py", "detectors.py", "tflite_to_onnx.py", "mediapipe_graphs.py"),
              ["detectors/blazepose_landmark_lite.onnx", "detectors/blazepose_landmark_heavy.onnx",
               "detectors/blazepose_landmark_lite.toml", "detectors/blazepose_landmark_heavy.toml",
               "sources/mediapipe-pose/pose_landmark_lite.tflite", "sources/mediapipe-pose/pose_landmark_heavy.tflite"],
              lambda: pose_variants.prepare(cache, s.tmp))
        s.run("photo", _code_hash("manifest.py"), ["photos/astronaut.png"], lambda: manifest.copy_photo(cache, s.tmp))
        body_key = _code_hash("anny_body.py")
        s.run("body", body_key, ["body/anny_smpl_layout.npz", "body/anny_smpl_layout_lowres.npz"],
              lambda: anny_body.build(cache, s.tmp))
        s.run("motion", _code_hash("deepmimic_motion.py") + body_key, ["motion/walk.npz"],
              lambda: deepmimic_motion.build(cache, s.tmp))
        _cleanup(cache)
        if s.ran or not (cache / "verification.json").exists() or not (cache / "manifest.json").exists():
            print("[run] verify ...", flush=True)
            report = verify.run_all(cache)
            (cache / "verification.json").write_text(json.dumps(report, indent=2) + "\n")
            print("[done] verify")
            manifest.write(cache, {"preparation": s.info})
            manifest.write_repo_notice(HERE.parent)
        else:
            print("[cached] verify, manifest")
    except verify.VerificationError as e:
        print(f"\nPREPARATION REFUSED: {e}", file=sys.stderr)
        for f in ("verification.json", "manifest.json"):
            (cache / f).unlink(missing_ok=True)
        return 1
    print(f"models ready in {cache} ({time.time() - t0:.1f} s)")
    return 0


def _cleanup(cache: Path) -> None:
    """Keep only what verify.py and users need: the original .tflite and TF.js graph models
    (model.json + weight shards) and licence texts."""
    shutil.rmtree(cache / "tmp", ignore_errors=True)
    src = cache / "sources"
    if not src.exists():
        return
    for p in sorted(src.rglob("*"), reverse=True):
        tfjs = p.suffix in (".json", ".bin") and p.parent.name == "models" and "human-models" in p.parts
        if p.is_file() and not (p.suffix == ".tflite" or tfjs or "LICENSE" in p.name or p.name == "package.json"):
            p.unlink()
        elif p.is_dir() and not any(p.iterdir()):
            p.rmdir()


if __name__ == "__main__":
    sys.exit(main())
