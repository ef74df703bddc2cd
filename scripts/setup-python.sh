#!/usr/bin/env bash
# Sets up the Python side on a fresh machine (idempotent): a virtualenv in .venv with the
# tested dependencies, and the native module built by maturin (release) into it.
# Needs Python >= 3.10 with venv and pip, a Rust toolchain, and access to PyPI/crates.io.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    echo "==> creating .venv"
    "$PYTHON" -m venv .venv
fi
stamp=.venv/.requirements-installed
if [ ! -f "$stamp" ] || ! cmp -s trainer-bridge/requirements-dev.txt "$stamp"; then
    echo "==> installing Python dependencies (first time: ~2 min, torch is large)"
    .venv/bin/python -m pip install --quiet --upgrade pip
    .venv/bin/python -m pip install --quiet -r trainer-bridge/requirements-dev.txt
    cp trainer-bridge/requirements-dev.txt "$stamp"
fi
# check_urdf (Debian's liburdfdom-tools) checks the exported URDF in the tests; installed
# where apt can (as root), skipped by those tests elsewhere.
if ! command -v check_urdf >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1 \
        && [ "$(id -u)" = 0 ]; then
    echo "==> installing check_urdf (liburdfdom-tools)"
    apt-get install -y -qq --no-install-recommends liburdfdom-tools >/dev/null 2>&1 \
        || { apt-get update -qq >/dev/null 2>&1 \
             && apt-get install -y -qq --no-install-recommends liburdfdom-tools >/dev/null 2>&1; } \
        || echo "    (could not install liburdfdom-tools; the check_urdf test will skip)"
fi
# TRIPOD_PROFILE: the cargo profile (default release; scripts/test.sh uses ci).
profile="${TRIPOD_PROFILE:-release}"
echo "==> building the native module (maturin, $profile)"
VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH" \
    .venv/bin/maturin develop --profile "$profile" --quiet -m trainer-bridge/Cargo.toml
.venv/bin/python -c "import tripod_gym; print('tripod_gym', tripod_gym.__version__, 'ready in .venv')"
