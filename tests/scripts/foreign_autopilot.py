"""Play a foreign autopilot (ArduPilot-like) to perch's supervisor over UDP with pymavlink.

Usage: foreign_autopilot.py PORT SAFE_Q_DEG SAFE_QD_DEG UNSAFE_Q_DEG UNSAFE_QD_DEG

Sends, from system 1 component 1 and in real time, what ArduPilot streams by default: HEARTBEAT
(MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA), ATTITUDE (Euler angles and body rates, never
ATTITUDE_QUATERNION) at 200 Hz and EXTENDED_SYS_STATE, for two touchdowns: one that glides into
(SAFE_Q_DEG, SAFE_QD_DEG) at contact and one into (UNSAFE_Q_DEG, UNSAFE_QD_DEG). Prints one JSON
line per decision the supervisor sends back (STATUSTEXT "PERCH ..." with its PERCH_VRD and
PERCH_V), then a summary line {"summary": ...} with the SET_MESSAGE_INTERVAL requests and the
supervisor heartbeats it saw.
"""
import json
import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink
RATE_HZ = 200
APPROACH_S = 0.6


class Autopilot:
    def __init__(self, port):
        self.conn = mavutil.mavlink_connection(
            "udpout:127.0.0.1:%d" % port, source_system=1, source_component=1, dialect="common"
        )
        self.boot = time.monotonic()
        self.pending = {}
        self.decisions = []
        self.intervals = []
        self.heartbeats_191 = 0

    def ms(self):
        return int((time.monotonic() - self.boot) * 1000) & 0xFFFFFFFF

    def heartbeat(self):
        self.conn.mav.heartbeat_send(
            mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0x81, 0, mav.MAV_STATE_ACTIVE
        )

    def landed(self, state):
        self.conn.mav.extended_sys_state_send(mav.MAV_VTOL_STATE_UNDEFINED, state)

    def attitude(self, q_deg, qd_deg_s):
        # ATTITUDE keeps pitch within +-90 deg: past the vertical it is roll 180, pitch 180 - q,
        # yaw 180 (wall heading 0). The body pitch rate is the same body axis either way.
        q = math.radians(q_deg)
        if q > math.pi / 2:
            roll, pitch, yaw = math.pi, math.pi - q, math.pi
        else:
            roll, pitch, yaw = 0.0, q, 0.0
        self.conn.mav.attitude_send(self.ms(), roll, pitch, yaw, 0.0, math.radians(qd_deg_s), 0.0)

    def drain(self):
        while True:
            m = self.conn.recv_match(blocking=False)
            if m is None:
                return
            if m.get_srcComponent() != 191:
                continue
            kind = m.get_type()
            if kind == "HEARTBEAT":
                self.heartbeats_191 += 1
            elif kind == "COMMAND_LONG" and m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.intervals.append([int(m.param1), int(m.param2)])
            elif kind == "NAMED_VALUE_INT" and m.name == "PERCH_VRD":
                self.pending["verdict_value"] = m.value
            elif kind == "NAMED_VALUE_FLOAT" and m.name == "PERCH_V":
                self.pending["v"] = m.value if math.isfinite(m.value) else None
            elif kind == "STATUSTEXT" and m.text.startswith("PERCH "):
                self.pending["text"] = m.text
                self.pending["severity"] = m.severity
                self.decisions.append(self.pending)
                print(json.dumps(self.pending), flush=True)
                self.pending = {}

    def touchdown(self, q_td, qd_td):
        self.heartbeat()
        self.landed(mav.MAV_LANDED_STATE_LANDING)
        start = time.monotonic()
        k = 0
        while True:
            now = time.monotonic()
            t = now - start
            if t >= APPROACH_S:
                break
            # The attitude of a constant-rate glide into (q_td, qd_td) at contact, at the send time.
            self.attitude(q_td + qd_td * (t - APPROACH_S), qd_td)
            k += 1
            if k % 20 == 0:
                self.heartbeat()
            self.drain()
            next_at = start + k / RATE_HZ
            time.sleep(max(0.0, next_at - time.monotonic()))
        self.landed(mav.MAV_LANDED_STATE_ON_GROUND)
        wanted = len([d for d in self.decisions if d.get("verdict_value", 0) > -200]) + 1
        until = time.monotonic() + 3.0
        while time.monotonic() < until:
            self.drain()
            if len([d for d in self.decisions if d.get("verdict_value", 0) > -200]) >= wanted:
                break
            time.sleep(0.002)
        # Airborne again: the latched verdict is released for the next touchdown.
        self.landed(mav.MAV_LANDED_STATE_IN_AIR)
        self.heartbeat()


def main(port, safe, unsafe):
    ap = Autopilot(port)
    for _ in range(10):
        ap.heartbeat()
        time.sleep(0.05)
        ap.drain()
    ap.touchdown(*safe)
    time.sleep(0.3)
    ap.touchdown(*unsafe)
    time.sleep(0.2)
    ap.drain()
    summary = {"intervals": ap.intervals, "heartbeats_191": ap.heartbeats_191}
    print(json.dumps({"summary": summary}), flush=True)


if __name__ == "__main__":
    a = [float(x) for x in sys.argv[2:6]]
    main(int(sys.argv[1]), (a[0], a[1]), (a[2], a[3]))
