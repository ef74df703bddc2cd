#!/usr/bin/env bash
# Regenerates the golden policy file that pins the policy format (tests/golden/policy-vN.onnx
# with golden observation/action pairs in policy-vN.json). Run it only for a deliberate
# format change, after bumping tripod_policies::POLICY_FORMAT_VERSION; the Rust and Python
# tests then check every runtime and the exporter against it.
set -euo pipefail
cd "$(dirname "$0")/.."
version=$(grep -oP 'pub const POLICY_FORMAT_VERSION: u32 = \K[0-9]+' policies/src/contract.rs)
bash scripts/setup-python.sh >/dev/null
.venv/bin/python scripts/golden_policy.py tests/golden "$version"
