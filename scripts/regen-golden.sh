#!/usr/bin/env bash
# Regenerates the golden MCAP file that pins the recording format (tests/golden/). Run it only
# for a deliberate format change, after bumping tripod_datasets::schema::FORMAT_VERSION; the
# tests then check every future recording against it. Small on purpose: 2 envs, 2 episodes
# of 10 steps, the zero policy (so the episode count does not depend on the physics).
set -euo pipefail
cd "$(dirname "$0")/.."
version=$(grep -oP 'pub const FORMAT_VERSION: u32 = \K[0-9]+' datasets/src/schema.rs)
# (TRIPOD_PROFILE=ci builds the test suite's profile instead: the same numbers, no LTO wait.)
profile="${TRIPOD_PROFILE:-release}"
cargo build --profile "$profile" -q --bin tripod
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"./target/$profile/tripod" rollout --task walk --policy zero --envs 2 --episodes 2 \
    --max-episode-steps 10 --seed 7 --quiet --out "$tmp"
cp "$tmp/rollout-00000.mcap" "tests/golden/rollout-v$version.mcap"
echo "wrote tests/golden/rollout-v$version.mcap"
