#!/usr/bin/env python3
"""Frames per MAV at the end of a capture: rendered by the hil, recorded by each companion,
and the configured camera rate × the recording's span (sim time under `--clock sim`).

Usage: frame_report.py SESSION_DIR HIL_LOG SCENARIO_TOML

Reads each `*_mav<N>.mcap` of SESSION_DIR with the Python `mcap` package (images on
/camera/image), the hil's `aircap-hil: mav<N> frames rendered <n>` lines from HIL_LOG, and
`[camera] rate_hz` from SCENARIO_TOML. Exits 1 when something is missing.
"""

import pathlib
import re
import sys
import tomllib

from mcap.reader import make_reader  # pip install mcap


def images(path):
    stamps = []
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages(topics=["/camera/image"]):
            stamps.append(message.log_time)
    return stamps


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    session, hil_log, scenario = (pathlib.Path(a) for a in sys.argv[1:])
    rate_hz = tomllib.loads(scenario.read_text())["camera"]["rate_hz"]
    rendered = {
        int(m.group(1)): int(m.group(2))
        for m in re.finditer(r"aircap-hil: mav(\d+) frames rendered (\d+)", hil_log.read_text())
    }
    files = sorted(session.glob("*_mav*.mcap"))
    if not files:
        sys.exit(f"no *_mav*.mcap in {session}")
    print(f"{'MAV':<5} {'rendered':>9} {'recorded':>9} {'span s':>8} {'rate×span':>10} {'recorded %':>11}")
    for f in files:
        mav = int(re.search(r"_mav(\d+)\.mcap$", f.name).group(1))
        s = sorted(images(f))
        span_s = (s[-1] - s[0]) * 1e-9 if len(s) > 1 else 0.0
        expected = rate_hz * span_s + 1 if s else 0
        share = 100.0 * len(s) / expected if expected else 0.0
        r = rendered.get(mav, "?")
        print(f"mav{mav:<2} {r:>9} {len(s):>9} {span_s:>8.1f} {expected:>10.0f} {share:>10.1f}%")
    print(f"(configured camera rate {rate_hz} Hz; rendered counts the whole run, recorded the recording's span)")


if __name__ == "__main__":
    main()
