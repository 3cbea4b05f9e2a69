"""Read the perch decisions from a .tlog with pymavlink, as a ground station would.

Usage: read_decisions.py FILE.tlog  ->  one JSON line per decision on stdout:
{"text": "PERCH GO inside-funnel V=0.421", "severity": 6, "verdict_value": 1, "v": 0.421}
Only standard common-dialect messages are used: STATUSTEXT, NAMED_VALUE_INT, NAMED_VALUE_FLOAT.
"""
import json
import math
import sys

from pymavlink import mavutil


def main(path):
    log = mavutil.mavlink_connection(path, dialect="common")
    pending = {}
    while True:
        msg = log.recv_match(type=["STATUSTEXT", "NAMED_VALUE_INT", "NAMED_VALUE_FLOAT"])
        if msg is None:
            break
        kind = msg.get_type()
        if kind == "NAMED_VALUE_INT" and msg.name == "PERCH_VRD":
            pending["verdict_value"] = msg.value
        elif kind == "NAMED_VALUE_FLOAT" and msg.name == "PERCH_V":
            pending["v"] = msg.value if math.isfinite(msg.value) else None  # NaN is no JSON
        elif kind == "STATUSTEXT" and msg.text.startswith("PERCH "):
            pending["text"] = msg.text
            pending["severity"] = msg.severity
            print(json.dumps(pending))
            pending = {}


if __name__ == "__main__":
    main(sys.argv[1])
