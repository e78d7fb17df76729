#!/usr/bin/env python3
"""Companion footprint: one real `aircap-companion` (release) flying in the hil, recording,
detecting and tracking, measured from /proc for a fixed time (issue 16's field budget).

    cargo build --release -p aircap-hil -p aircap-companion -p aircap-groundstation --bins
    python3 scripts/footprint.py [--duration-s 600] [--camera hil|testsrc40] [--report FILE]

--camera hil        the hil renders the person (the detector, CDT and formation planner all
                    work; the frame rate is what the software renderer reaches)
--camera testsrc40  a GStreamer `videotestsrc` at 40 fps, 640x480 (the recording and detector
                    load of a 40 Hz camera; no person in view, so CDT and planner idle)

Samples every 5 s: the companion's resident memory (VmRSS, VmHWM; at the end split by mapping
from /proc/PID/smaps) and each thread's CPU time
(utime + stime from /proc/PID/task/TID/stat), grouped by thread name; prints a table (RSS,
CPU % of one core per thread group) and the recorded message rates read back from the MCAP
file. Loopback only: Zenoh and MAVLink on 127.0.0.1.
"""

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TICKS = os.sysconf("SC_CLK_TCK")


def target_dir() -> Path:
    return Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))


def binary(name: str) -> Path:
    p = target_dir() / "release" / name
    if not p.exists():
        sys.exit(f"{p} missing: cargo build --release -p aircap-hil -p aircap-companion -p aircap-groundstation --bins")
    return p


def threads(pid: int) -> dict:
    """tid -> (name, cpu seconds)."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue
        name = stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2 :].split()
        out[int(tid)] = (name, (int(fields[11]) + int(fields[12])) / TICKS)
    return out


def memory_kb(pid: int) -> tuple:
    status = Path(f"/proc/{pid}/status").read_text()
    get = lambda k: int(re.search(rf"^{k}:\s+(\d+)", status, re.M).group(1))
    return get("VmRSS"), get("VmHWM")


def rss_by_mapping(pid: int) -> dict:
    """Resident KiB per mapping (a library's file, [heap], [stack], anonymous), from smaps:
    where the companion's memory goes."""
    out, name = {}, None
    for line in Path(f"/proc/{pid}/smaps").read_text().splitlines():
        head = line.split()
        if head and re.match(r"^[0-9a-f]+-[0-9a-f]+$", head[0]):
            name = head[5] if len(head) > 5 else "[anonymous]"
            name = Path(name).name if name.startswith("/") else name
            name = re.sub(r"\.so[.\d]*$", ".so", name)
        elif head and head[0] == "Rss:":
            out[name] = out.get(name, 0) + int(head[1])
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def group(name: str) -> str:
    # tokio-runtime-w, aircap-rec-enc-0 … → one row per kind of thread.
    return re.sub(r"[-_ ]?\d+$", "", name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration-s", type=float, default=600.0)
    ap.add_argument("--camera", choices=["hil", "testsrc40"], default="hil")
    ap.add_argument("--report", type=Path)
    a = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="aircap-footprint-"))
    hub, comp, base = 7697, 7698, 36000
    text = (ROOT / "companion/config/hil-mav1.toml").read_text()
    rec_dir = work / "rec"
    for old, new in [
        ("udpout:127.0.0.1:14550", f"udpout:127.0.0.1:{base}"),
        ("tcp/127.0.0.1:7451", f"tcp/127.0.0.1:{comp}"),
        ("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{hub}"),
        ('dir = "recordings"', f'dir = "{rec_dir}"'),
    ]:
        if old not in text:
            sys.exit(f"hil-mav1.toml has no {old!r}")
        text = text.replace(old, new)
    if a.camera == "testsrc40":
        old = 'source = { kind = "hil" }'
        pipeline = (
            "videotestsrc is-live=true pattern=ball ! "
            "video/x-raw,format=RGB,width=640,height=480,framerate=40/1 ! appsink name=aircap"
        )
        text = text.replace(old, f'source = {{ kind = "gstreamer", pipeline = "{pipeline}" }}')
    cfg = work / "mav1.toml"
    cfg.write_text(text)

    logs = work / "logs"
    logs.mkdir()
    procs = []

    def spawn(name, args, **kw):
        p = subprocess.Popen(args, cwd=ROOT, stdout=open(logs / f"{name}.log", "w"), stderr=subprocess.STDOUT, **kw)
        procs.append(p)
        return p

    gcs = [str(binary("aircap-gcs")), "--fleet", "aircap", "--connect", f"tcp/127.0.0.1:{hub}"]
    hil_args = [
        str(binary("aircap-hil")),
        "--scenario", "hil/scenarios/default.toml",
        "--zenoh-listen", str(hub),
        "--mavlink-base-port", str(base),
    ]
    if a.camera == "testsrc40":
        hil_args.append("--no-render")
    try:
        spawn("hil", hil_args)
        time.sleep(2)
        companion = spawn(
            "companion",
            [str(binary("aircap-companion")), "--config", str(cfg)],
            env={**os.environ, "RUST_LOG": "warn"},
        )
        for _ in range(60):
            out = subprocess.run(gcs + ["status", "--duration-s", "1"], capture_output=True, text=True).stdout
            if "mav1" in out:
                break
        else:
            sys.exit(f"the companion never answered; logs in {logs}")
        spawn("gcs-status", gcs + ["status", "--duration-s", "100000"])
        for cmd in (["record-start", "footprint"], ["takeoff", "8", "--wait", "completed"], ["follow"]):
            r = subprocess.run(gcs + ["cmd", *cmd, "--mav", "1", "--timeout-s", "90"], capture_output=True, text=True)
            print(f"gcs {' '.join(cmd)}: {r.stdout.strip().splitlines()[-1] if r.stdout.strip() else r.stderr.strip()}")
        pid = companion.pid
        t0 = time.monotonic()
        first = threads(pid)
        rss = []
        while time.monotonic() - t0 < a.duration_s:
            time.sleep(5)
            if companion.poll() is not None:
                sys.exit(f"the companion exited ({companion.returncode}); logs in {logs}")
            rss.append((time.monotonic() - t0, *memory_kb(pid)))
        last = threads(pid)
        mappings = rss_by_mapping(pid)
        wall = time.monotonic() - t0
        subprocess.run(gcs + ["cmd", "record-stop", "--mav", "1", "--timeout-s", "20"], capture_output=True)
        time.sleep(1)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()

    cpu = {}
    for tid, (name, t) in last.items():
        cpu[group(name)] = cpu.get(group(name), 0.0) + t - first.get(tid, (name, 0.0))[1]
    total = sum(cpu.values())
    values = sorted(r[1] for r in rss)
    median = values[len(values) // 2]
    files = sorted(rec_dir.glob("*.mcap"))
    rates = {}
    if files:
        from mcap.reader import make_reader

        with open(files[-1], "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            counts = summary.statistics.channel_message_counts
            # Rates over each topic's own span (latched calibrations sit at log time 0).
            span = {}
            for _schema, channel, message in reader.iter_messages():
                lo, hi = span.get(channel.topic, (message.log_time, message.log_time))
                span[channel.topic] = (min(lo, message.log_time), max(hi, message.log_time))
            for cid, n in counts.items():
                topic = summary.channels[cid].topic
                lo, hi = span.get(topic, (0, 0))
                rates[topic] = (n, (n - 1) / ((hi - lo) / 1e9) if hi > lo and n > 1 else 0.0)
    report = {
        "camera": a.camera,
        "duration_s": round(wall, 1),
        "rss_mib": {
            "first": round(rss[0][1] / 1024, 1),
            "median": round(median / 1024, 1),
            "max": round(values[-1] / 1024, 1),
            "last": round(rss[-1][1] / 1024, 1),
            "peak_hwm": round(rss[-1][2] / 1024, 1),
        },
        "rss_by_mapping_mib": {k: round(v / 1024, 1) for k, v in list(mappings.items())[:12]},
        "cpu_percent_of_one_core": {k: round(100 * v / wall, 1) for k, v in sorted(cpu.items(), key=lambda kv: -kv[1])},
        "cpu_percent_total": round(100 * total / wall, 1),
        "recorded": {k: {"messages": n, "hz": round(hz, 1)} for k, (n, hz) in sorted(rates.items())},
    }
    print(json.dumps(report, indent=2))
    if a.report:
        a.report.write_text(json.dumps(report, indent=2) + "\n")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
