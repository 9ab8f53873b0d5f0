#!/usr/bin/env bash
# Checks the system prerequisites of `make setup` and names the Debian package
# that provides each missing one.
set -u
PY=${1:-python3}
missing=()
command -v "$PY" >/dev/null 2>&1 || missing+=("python3 (apt-get install python3)")
if command -v "$PY" >/dev/null 2>&1; then
  "$PY" -c 'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 14) else 1)' \
    || missing+=("Python 3.10-3.14 (the ROS 2 Jazzy wheels exist for CPython 3.10-3.14; Debian 12: apt-get install python3)")
  "$PY" -c 'import venv, ensurepip' >/dev/null 2>&1 || missing+=("python3-venv (apt-get install python3-venv)")
  "$PY" -c 'import os, sysconfig, sys; sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")) else 1)' \
    || missing+=("python3-dev (apt-get install python3-dev)")
fi
command -v cmake >/dev/null 2>&1 || missing+=("cmake (apt-get install cmake)")
command -v g++ >/dev/null 2>&1 || missing+=("g++ (apt-get install g++)")
command -v make >/dev/null 2>&1 || missing+=("make (apt-get install make)")
if [ "$(uname -m)" != x86_64 ]; then
  missing+=("an x86_64 machine (the ROS 2 wheels are manylinux_2_28_x86_64 only)")
fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "make setup: missing system prerequisites:" >&2
  printf '  - %s\n' "${missing[@]}" >&2
  echo "On Debian 12: apt-get install python3-venv python3-dev cmake g++ make" >&2
  exit 1
fi
