#!/usr/bin/env bash
# Set up (or refresh) .venv with ROS 2 Jazzy wheels and igp_sim; idempotent.
#   scripts/bootstrap.sh          runtime only
#   scripts/bootstrap.sh --dev    plus the test tools
# One line per step as it starts, and its time when it ends (pip itself runs quiet).
set -euo pipefail
cd "$(dirname "$0")/.."
# pip warns about find-links folders of this machine's pip config that may not exist: noise
quiet() { "$@" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2); }
STEPS=6
n=0
started=$SECONDS
step() {  # step "what is done now" command...
    local what=$1 t0=$SECONDS
    shift
    n=$((n + 1))
    printf 'bootstrap [%d/%d] %s ...\n' "$n" "$STEPS" "$what"
    "$@"
    printf 'bootstrap [%d/%d] done in %d s\n' "$n" "$STEPS" "$((SECONDS - t0))"
}
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
"$PY" -c 'import sys; assert sys.version_info[:2] == (3, 11), "igp_sim needs CPython 3.11 (the ROS 2 Jazzy wheels are cp311)"'
req=requirements.txt
[ "${1:-}" = "--dev" ] && req=requirements-dev.txt
make_venv() { [ -x .venv/bin/python ] || "$PY" -m venv .venv; }
step "virtual environment .venv ($("$PY" -c 'import sys; print(sys.executable)'))" make_venv
step "pip upgrade" quiet .venv/bin/python -m pip install -q --upgrade pip
step "$req: ROS 2 Jazzy wheels and the scientific stack (1-2 min on a fresh machine)" \
    quiet .venv/bin/python -m pip install -q -r "$req"
# setuptools' editable install warns (a banner, re-raised by pip as a BuildBackendWarning) that a
# folder named like the package in the working directory may shadow it on import; here that folder
# is the package itself, which is what an editable install points at. Drop that one warning only.
step "igp_sim itself (editable install)" \
    quiet .venv/bin/python -W 'ignore:Editable installation.:UserWarning' -m pip install -q --no-deps -e .
# The pip path: register the package in the ament index of .venv and put the node
# executables where `ros2 run igp_sim <node>` looks (<prefix>/lib/igp_sim/).
ros_install() { .venv/bin/igp-sim ros-install --prefix "$PWD/.venv" >/dev/null; }
step "ament index and node executables in .venv (igp-sim ros-install)" ros_install
# Compile the integrator once, so the first node start takes ~1 s, not a cold compilation: the
# cache is keyed by the source's content, so it also serves a colcon install of this tree.
step "compiled integrator (igp-sim precompile)" .venv/bin/igp-sim precompile
echo "igp_sim ready in $PWD/.venv after $((SECONDS - started)) s (export AMENT_PREFIX_PATH=$PWD/.venv for ros2 run)"
