"""CPU inference time of every prepared ONNX model with onnxruntime (1 and 2 intra-op threads).
Writes CACHE/benchmark.json and prints a table (median of 30 runs after 5 warm-up runs)."""
from __future__ import annotations

import argparse
import json
import os
import platform
import time
import tomllib
from pathlib import Path

import numpy as np
import onnxruntime as ort


def bench(path: Path, input_name: str, shape: list[int], threads: int, runs: int = 30) -> float:
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    x = np.random.default_rng(0).uniform(-1, 1, shape).astype(np.float32)
    for _ in range(5):
        sess.run(None, {input_name: x})
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        sess.run(None, {input_name: x})
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cache", type=Path, default=Path(__file__).resolve().parent.parent / "cache")
    a = ap.parse_args()
    res: dict[str, object] = {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                              "onnxruntime": ort.__version__, "models": {}}
    for toml in sorted((a.cache / "detectors").glob("*.toml")):
        d = tomllib.loads(toml.read_text())
        shape = [1, d["input_height"], d["input_width"], 3]
        r = {f"{t}_thread_ms": round(bench(toml.parent / d["file"], d["input_name"], shape, t), 2) for t in (1, 2)}
        res["models"][d["file"]] = r  # type: ignore[index]
        print(f"{d['file']:36s} 1 thread {r['1_thread_ms']:8.2f} ms   2 threads {r['2_thread_ms']:8.2f} ms")
    (a.cache / "benchmark.json").write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
