#!/usr/bin/env bash
# The Python ground-station tools the MAVLink end-to-end tests drive, in a virtual environment:
# pymavlink (reads .tlog files, plays a foreign autopilot) and MAVProxy (the router ArduPilot
# SITL users run). The tests call this script; nobody installs them by hand.
#
# Usage: scripts/py-venv.sh DIR
#   Creates DIR (python3 -m venv) if needed and installs the pinned versions from PyPI when they
#   are missing. Exit 0: DIR/bin/python imports pymavlink and DIR/bin/mavproxy.py runs. Any other
#   outcome exits 1 naming what failed, and the calling test fails (never a silent pass).
set -euo pipefail

PYMAVLINK_VERSION=2.4.50
MAVPROXY_VERSION=1.8.75

dir=${1:?usage: scripts/py-venv.sh DIR}
lock="$dir.lock"
mkdir -p "$(dirname "$dir")"
# One installer at a time (tests run in parallel threads and processes).
exec 9>"$lock"
flock 9

ready() {
    "$dir/bin/python" -c "import pymavlink, MAVProxy" 2>/dev/null &&
        [ -x "$dir/bin/mavproxy.py" ] && [ -x "$dir/bin/mavlogdump.py" ]
}

if ready; then
    exit 0
fi
if [ ! -x "$dir/bin/python" ]; then
    python3 -m venv "$dir" || { echo "py-venv: python3 -m venv $dir failed (is python3-venv installed?)" >&2; exit 1; }
fi
if ! "$dir/bin/pip" install --quiet --disable-pip-version-check \
    "pymavlink==$PYMAVLINK_VERSION" "MAVProxy==$MAVPROXY_VERSION"; then
    echo "py-venv: pip install pymavlink==$PYMAVLINK_VERSION MAVProxy==$MAVPROXY_VERSION failed (PyPI unreachable?)" >&2
    exit 1
fi
ready || { echo "py-venv: $dir has no working pymavlink/MAVProxy after installing" >&2; exit 1; }
