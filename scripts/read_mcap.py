#!/usr/bin/env python3
"""Independent MCAP reader check (the Python `mcap` package, not our Rust code).

Usage: read_mcap.py FILE [--json] [--expect-image-hz HZ --duration-s S] [--min-pose-hz HZ]

Prints per-topic counts, schema names and rates, read in the reader's default mode
(`make_reader(f).iter_messages()`). A recording killed mid-way reads like any other (the
recorder keeps a provisional footer at the end of the file). A torn file (killed inside a
write; `aircap-companion recover FILE` repairs it) is read linearly up to the last complete
record and reported `truncated`. With expectations given, exits 1 when they are not met:
  * images: count within 2 % of HZ × S,
  * poses (/vehicle/pose): rate ≥ the minimum.
"""

import argparse
import json
import sys

from mcap.reader import NonSeekingReader, make_reader  # pip install mcap


def _count(topics, schema, channel, message):
    t = topics.setdefault(
        channel.topic,
        {"schema": schema.name if schema else "", "encoding": channel.message_encoding, "count": 0, "first_ns": None, "last_ns": None},
    )
    t["count"] += 1
    ns = message.log_time
    t["first_ns"] = ns if t["first_ns"] is None else min(t["first_ns"], ns)
    t["last_ns"] = ns if t["last_ns"] is None else max(t["last_ns"], ns)


def read(path):
    """Counts in the reader's default mode (what Foxglove-side tools and a field crew's script
    do). If that fails (a torn file), counts what an unordered linear read salvages and reports
    `truncated`; `aircap-companion recover FILE` then repairs the file."""
    topics = {}
    truncated = False
    summary = False
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary() is not None
        with open(path, "rb") as f:
            for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
                _count(topics, schema, channel, message)
    except Exception as e:
        truncated = True
        topics = {"_error": {"schema": "", "encoding": "", "count": 0, "first_ns": None, "last_ns": None, "error": repr(e)}}
        with open(path, "rb") as f:
            try:
                for schema, channel, message in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                    _count(topics, schema, channel, message)
            except Exception:  # the torn tail itself
                pass
    for t in topics.values():
        if t["count"] > 1 and t["last_ns"] > t["first_ns"]:
            t["rate_hz"] = (t["count"] - 1) / ((t["last_ns"] - t["first_ns"]) * 1e-9)
        else:
            t["rate_hz"] = None
    total = sum(t["count"] for t in topics.values())
    return {"file": path, "truncated": truncated, "summary": summary, "messages": total, "topics": topics}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--expect-image-hz", type=float)
    ap.add_argument("--duration-s", type=float)
    ap.add_argument("--min-pose-hz", type=float)
    a = ap.parse_args()
    r = read(a.file)
    ok = True
    checks = []
    if a.expect_image_hz and a.duration_s:
        n = r["topics"].get("/camera/image", {}).get("count", 0)
        want = a.expect_image_hz * a.duration_s
        good = abs(n - want) <= 0.02 * want
        checks.append(f"images {n} vs {want:.0f} expected (±2 %): {'ok' if good else 'FAIL'}")
        ok &= good
    if a.min_pose_hz:
        rate = r["topics"].get("/vehicle/pose", {}).get("rate_hz") or 0.0
        good = rate >= a.min_pose_hz
        checks.append(f"pose rate {rate:.1f} Hz vs ≥ {a.min_pose_hz}: {'ok' if good else 'FAIL'}")
        ok &= good
    r["checks"] = checks
    r["ok"] = ok
    if a.json:
        print(json.dumps(r, indent=1))
    else:
        print(f"{a.file}: {r['messages']} messages, summary={r['summary']}, truncated={r['truncated']}")
        for name, t in sorted(r["topics"].items()):
            rate = f"{t['rate_hz']:.1f} Hz" if t.get("rate_hz") else "-"
            print(f"  {name:28s} {t['schema']:28s} {t['count']:7d}  {rate}")
        for c in checks:
            print("  " + c)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
