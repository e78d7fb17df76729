#!/usr/bin/env python3
"""MAVLink conformance client for aircap-hil, written against pymavlink (an independent
MAVLink implementation). It drives one simulated ArduCopter like a ground station would:

  heartbeat handshake, only-HEARTBEAT-until-requested check, SET_MESSAGE_INTERVAL and
  REQUEST_DATA_STREAM, arming refused without a GPS fix (STATUSTEXT + MAV_RESULT_FAILED),
  GUIDED via DO_SET_MODE, arm, NAV_TAKEOFF to 8 m, SET_POSITION_TARGET_LOCAL_NED to a point,
  an unsupported command, NAV_LAND until disarmed — asserting the reported positions.

Exit status 0 and a final line "PASS" on success; 1 with the reason otherwise.
"""

import argparse
import math
import sys
import time

from pymavlink import mavutil

MAV_RESULT = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED", 5: "IN_PROGRESS"}


class Failure(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Failure(what)
    print(f"ok: {what}", flush=True)


class Client:
    def __init__(self, port, sysid):
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="ardupilotmega")
        self.sysid = sysid
        self.latest = {}
        self.texts = []
        self.last_hb_sent = 0.0

    def heartbeat(self):
        now = time.monotonic()
        if now - self.last_hb_sent > 0.5:
            self.m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_hb_sent = now

    def pump(self, duration_s, until=None):
        """Receive for up to duration_s; stop early when until(msg) is true. Returns the messages."""
        end = time.monotonic() + duration_s
        got = []
        while time.monotonic() < end:
            self.heartbeat()
            msg = self.m.recv_match(blocking=True, timeout=0.1)
            if msg is None:
                continue
            if msg.get_srcSystem() != self.sysid:
                continue
            t = msg.get_type()
            if t == "BAD_DATA":
                continue
            self.latest[t] = msg
            got.append(msg)
            if t == "STATUSTEXT":
                self.texts.append(msg.text)
                print(f"  STATUSTEXT: {msg.text}", flush=True)
            if until is not None and until(msg):
                return got
        return got

    def command(self, cmd, params, timeout_s=5.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        got = self.pump(timeout_s, until=lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd)
        acks = [m for m in got if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        if not acks:
            raise Failure(f"no COMMAND_ACK for command {cmd}")
        return acks[-1].result

    def wait_for(self, what, cond, timeout_s):
        got = self.pump(timeout_s, until=cond)
        if not got or not cond(got[-1]):
            raise Failure(f"timed out waiting for {what}")
        print(f"ok: {what}", flush=True)
        return got[-1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=14550)
    ap.add_argument("--sysid", type=int, default=1)
    a = ap.parse_args()
    c = Client(a.port, a.sysid)
    mav = mavutil.mavlink

    hb = c.wait_for("first HEARTBEAT", lambda m: m.get_type() == "HEARTBEAT", 15.0)
    check(hb.type == mav.MAV_TYPE_QUADROTOR, "HEARTBEAT type is MAV_TYPE_QUADROTOR")
    check(hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA, "HEARTBEAT autopilot is ArduPilot")
    check(hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, "custom mode flag set")

    got = c.pump(2.5)
    types = {m.get_type() for m in got}
    check(types <= {"HEARTBEAT", "STATUSTEXT"}, f"only HEARTBEAT before streams are requested (saw {sorted(types)})")

    r = c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1])
    check(r == mav.MAV_RESULT_FAILED, f"arming without a GPS fix is refused (got {MAV_RESULT.get(r, r)})")
    c.pump(0.5)
    check(any("3D Fix" in t for t in c.texts), "the refusal says why in a STATUSTEXT")

    for msg_id, interval_us in [(33, 20_000), (32, 20_000), (30, 20_000), (24, 200_000), (1, 500_000), (242, 1_000_000)]:
        r = c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [msg_id, interval_us])
        check(r == mav.MAV_RESULT_ACCEPTED, f"SET_MESSAGE_INTERVAL {msg_id} accepted")
    c.m.mav.request_data_stream_send(a.sysid, 1, mav.MAV_DATA_STREAM_EXTRA3, 2, 1)
    r = c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [9999, 1000])
    check(r == mav.MAV_RESULT_UNSUPPORTED, "an unknown stream is UNSUPPORTED")

    c.wait_for("GPS 3D fix", lambda m: m.get_type() == "GPS_RAW_INT" and m.fix_type >= 3, 30.0)
    got = c.pump(2.0)
    rates = {t: sum(1 for m in got if m.get_type() == t) / 2.0 for t in ("GLOBAL_POSITION_INT", "ATTITUDE", "BATTERY_STATUS")}
    check(rates["GLOBAL_POSITION_INT"] > 35, f"GLOBAL_POSITION_INT streams at ~50 Hz ({rates['GLOBAL_POSITION_INT']:.0f} Hz)")
    check(rates["ATTITUDE"] > 35, f"ATTITUDE streams at ~50 Hz ({rates['ATTITUDE']:.0f} Hz)")
    check(rates["BATTERY_STATUS"] >= 1, "BATTERY_STATUS streams after REQUEST_DATA_STREAM")

    r = c.command(mav.MAV_CMD_DO_SET_MODE, [mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4])
    check(r == mav.MAV_RESULT_ACCEPTED, "DO_SET_MODE GUIDED accepted")
    c.wait_for("HEARTBEAT reports GUIDED (4)", lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 4, 3.0)

    r = None
    for attempt in range(10):
        r = c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1])
        if r == mav.MAV_RESULT_ACCEPTED:
            break
        c.pump(1.0)
    check(r == mav.MAV_RESULT_ACCEPTED, "arming accepted once the GPS has a fix")
    c.wait_for("HEARTBEAT reports armed", lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED, 3.0)

    r = c.command(mav.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, 0, 0, 0, 8.0])
    check(r == mav.MAV_RESULT_ACCEPTED, "NAV_TAKEOFF to 8 m accepted")
    g = c.wait_for("relative altitude ≥ 7.5 m", lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt >= 7500, 30.0)
    c.pump(3.0)
    lp = c.latest["LOCAL_POSITION_NED"]
    g = c.latest["GLOBAL_POSITION_INT"]
    check(abs(g.relative_alt / 1000.0 - 8.0) < 0.5, f"holding 8 m above home (relative_alt {g.relative_alt / 1000.0:.2f} m)")
    check(abs(lp.z + 8.0) < 1.0, f"LOCAL_POSITION_NED z ≈ −8 m ({lp.z:.2f})")

    target = (10.0, 5.0, -8.0)
    r = c.command(mav.MAV_CMD_REQUEST_MESSAGE, [49])
    check(r == mav.MAV_RESULT_ACCEPTED, "REQUEST_MESSAGE GPS_GLOBAL_ORIGIN accepted")
    origin = c.latest.get("GPS_GLOBAL_ORIGIN")
    check(origin is not None, "GPS_GLOBAL_ORIGIN received")

    def send_target():
        c.m.mav.set_position_target_local_ned_send(0, a.sysid, 1, mav.MAV_FRAME_LOCAL_NED, 0x0DF8, *target, 0, 0, 0, 0, 0, 0, 0, 0)

    def near(m):
        if m.get_type() != "LOCAL_POSITION_NED":
            return False
        return math.dist((m.x, m.y, m.z), target) < 0.5

    end = time.monotonic() + 40.0
    reached = False
    while time.monotonic() < end and not reached:
        send_target()
        reached = bool(c.pump(0.5, until=near)) and near(c.latest["LOCAL_POSITION_NED"])
    check(reached, f"reached local NED {target} (reported within 0.5 m)")
    c.pump(2.0)
    lp = c.latest["LOCAL_POSITION_NED"]
    check(math.dist((lp.x, lp.y, lp.z), target) < 0.5, f"holds there: ({lp.x:.2f}, {lp.y:.2f}, {lp.z:.2f})")
    g = c.latest["GLOBAL_POSITION_INT"]
    # The global position agrees with local + origin (flat earth is plenty over 11 m).
    lat0, lon0 = origin.latitude * 1e-7, origin.longitude * 1e-7
    north = (g.lat * 1e-7 - lat0) * math.pi / 180 * 6_378_137.0
    east = (g.lon * 1e-7 - lon0) * math.pi / 180 * 6_378_137.0 * math.cos(math.radians(lat0))
    check(math.hypot(north - lp.x, east - lp.y) < 0.5, f"GLOBAL_POSITION_INT matches LOCAL_POSITION_NED ({north:.2f}, {east:.2f})")

    r = c.command(mav.MAV_CMD_DO_SET_SERVO, [5, 1500])
    check(r == mav.MAV_RESULT_UNSUPPORTED, "an unsupported command gets MAV_RESULT_UNSUPPORTED")
    r = c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [0])
    check(r == mav.MAV_RESULT_FAILED, "disarming in flight is refused")

    r = c.command(mav.MAV_CMD_NAV_LAND, [])
    check(r == mav.MAV_RESULT_ACCEPTED, "NAV_LAND accepted")
    c.wait_for("HEARTBEAT reports LAND (9)", lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 9, 3.0)
    c.wait_for("disarmed after landing", lambda m: m.get_type() == "HEARTBEAT" and not (m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED), 60.0)
    c.pump(1.0)
    g = c.latest["GLOBAL_POSITION_INT"]
    lp = c.latest["LOCAL_POSITION_NED"]
    check(abs(g.relative_alt) < 1500, f"on the ground (relative_alt {g.relative_alt / 1000.0:.2f} m)")
    check(math.hypot(lp.x - target[0], lp.y - target[1]) < 1.0, "landed below the target point")
    print("PASS", flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Failure as e:
        print(f"FAIL: {e}", flush=True)
        sys.exit(1)
