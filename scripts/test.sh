#!/usr/bin/env bash
# Runs every test of the project: the Rust workspace (unit, contract and doc tests), in
# release mode because the physics validation and determinism tests simulate minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install Rust (rustup)" >&2; exit 1; }
cargo test --release --workspace
