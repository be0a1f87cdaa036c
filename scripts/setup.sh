#!/usr/bin/env bash
# Set up linegraph from nothing: system libraries, a virtual environment in .venv,
# and the package. `setup.sh test` adds the test extras (notebook runner, the libraries the
# benchmarks compare against, dask). Safe to run again; it skips what is done.
set -euo pipefail
extras="${1:-}"
cd "$(dirname "$0")/.."

# open3d links against libusb at import time.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    SUDO=""
    if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
# A stamp keyed on the dependency list avoids a slow pip resolve on every call.
target="."
if [ -n "$extras" ]; then target=".[$extras]"; fi
key="$( (cat setup.cfg pyproject.toml; echo "$extras") | sha1sum | cut -c1-12)"
stamp=".venv/.linegraph-installed-$key"
if [ ! -f "$stamp" ]; then
    .venv/bin/python -m pip install -q --upgrade pip >/dev/null
    .venv/bin/python -m pip install -q -e "$target"
    touch "$stamp"
fi
