#!/usr/bin/env bash
# All the set-up perch needs on a fresh Debian machine, and nothing when it is already done.
# - Debian packages that the build links: OpenBLAS/LAPACK for clarabel's SDP cones
#   (openblas-src's `system` feature finds them through pkg-config; its static link needs
#   libgfortran from gfortran).
# - Python 3 with venv: the tests' pymavlink/MAVProxy venv (`scripts/py-venv.sh`) and CI's
#   size rule (`scripts/size-check.py`).
# - The embedded target for the firmware size check, when it can be installed.
set -euo pipefail

packages=(libopenblas-dev pkg-config gfortran python3 python3-venv)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  echo "setup: installing ${missing[*]}" >&2
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found; install Rust with rustup (https://rustup.rs) first" >&2
  exit 1
fi

if command -v rustup >/dev/null 2>&1; then
  rustup target list --installed 2>/dev/null | grep -q thumbv7em-none-eabihf ||
    rustup target add thumbv7em-none-eabihf >/dev/null 2>&1 ||
    echo "setup: thumbv7em-none-eabihf could not be installed; the embedded size check will be skipped" >&2
fi
