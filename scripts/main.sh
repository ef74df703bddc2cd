#!/usr/bin/env bash
# The main job. Until the Python trainer exists it runs the Rust demo: 64 simulated tripods
# holding their pose, then under a random policy, with returns, falls and speed.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release -p tripod-env --example demo -- "$@"
