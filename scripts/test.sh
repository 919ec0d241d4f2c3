#!/usr/bin/env bash
# The test command: ONNX Runtime from PyPI into a virtual environment of its
# own (so it works where the system Python refuses a global `pip install`,
# PEP 668), then every test, with p2x finding ONNX Runtime through that
# environment's Python. Extra arguments go to `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."
# the web view's browser test needs Debian's Chromium (or $P2X_CHROMIUM)
if [ ! -x /usr/bin/chromium ] && [ -z "${P2X_CHROMIUM:-}" ]; then
    SUDO=$([ "$(id -u)" = 0 ] || echo sudo)
    echo "installing Debian's chromium for the browser test" >&2
    $SUDO apt-get install -y -q chromium >/dev/null 2>&1 || { $SUDO apt-get update -q >/dev/null && $SUDO apt-get install -y -q chromium >/dev/null; } \
        || { echo "could not install chromium: install it (apt-get install chromium) or set P2X_CHROMIUM" >&2; exit 1; }
fi
VENV=${P2X_VENV:-.venv}
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV" || { echo "python3 -m venv failed: install the venv module (Debian: apt install python3-venv)" >&2; exit 1; }
fi
# ONNX Runtime (FPUNet), and the independent readers the tests check p2x
# against: mcap + mcap-protobuf-support (recordings), rosbags (ROS 2 CDR),
# eclipse-zenoh (a ROS 2 peer over Zenoh, the version p2x links)
"$VENV/bin/python" -m pip install -q --disable-pip-version-check onnxruntime==1.31.1 \
    mcap==1.3.0 mcap-protobuf-support==0.5.3 rosbags==0.11.9 eclipse-zenoh==1.10.2
# the venv's own python (not resolved: its symlink target is the base interpreter)
P2X_PYTHON="$(cd "$VENV/bin" && pwd)/python"
export P2X_PYTHON
exec cargo test --workspace --release --locked --all-features "$@"
