#!/usr/bin/env bash
# The deploy acceptance, as a documented command: for each seed, `tripod rollout` runs the
# policy in simulation for SECS seconds (the episode's command comes from the seed), then
# `tripod deploy` drives the HIL robot (the same simulation, seeded alike, in real time on a
# pty) with that command for SECS seconds of Run; prints both speeds (straight-line
# distance / time) and their ratio.
#   bash scripts/deploy-vs-rollout.sh RUN_OR_POLICY [SEED ...]    (default seeds 2000 2001 2002)
set -euo pipefail
cd "$(dirname "$0")/.."
policy="$1"; shift
seeds=("${@:-2000 2001 2002}")
secs="${SECS:-20}"
profile="${TRIPOD_PROFILE:-release}"
cargo build --profile "$profile" -q --bin tripod
bin="target/$profile/tripod"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
for seed in ${seeds[@]}; do
    steps=$(python3 -c "print(round($secs / 0.02))")
    "$bin" rollout --policy "$policy" --envs 1 --episodes 1 --seed "$seed" \
        --max-episode-steps "$steps" --out "$tmp/ro-$seed" --quiet >/dev/null
    read -r cmd sim_m sim_s < <(.venv/bin/python - "$tmp/ro-$seed" <<'PY'
import sys, numpy as np
from tripod_gym.datasets import load_episodes
e = list(load_episodes(sys.argv[1]))[0]
c = np.asarray(e.observations)[0, -3:]
x, y = e.infos["base_x"], e.infos["base_y"]
print(",".join(f"{v:.6f}" for v in c), f"{np.hypot(x[-1] - x[0], y[-1] - y[0]):.4f}", f"{len(e.actions) * 0.02:.2f}")
PY
)
    rm -f "$tmp/pty"
    "$bin" hil --policy "$policy" --seed "$seed" --path-file "$tmp/pty" >/dev/null 2>"$tmp/hil.err" &
    hil=$!
    for _ in $(seq 100); do [ -s "$tmp/pty" ] && break; sleep 0.05; done
    "$bin" deploy --policy "$policy" --port "$(cat "$tmp/pty")" --command "$cmd" \
        --duration "$secs" --log "$tmp/dep-$seed.mcap" 2>"$tmp/dep.err" || true
    kill -INT "$hil"; wait "$hil" || true
    state=$(grep -oE "(Stopped|SafeStop) \([^)]*\)" "$tmp/dep.err" | head -1)
    python3 - "$seed" "$cmd" "$sim_m" "$sim_s" "$secs" "$state" "$(tail -1 "$tmp/hil.err")" <<'PY'
import re, sys, math
seed, cmd, sim_m, sim_s, secs, state, hil = sys.argv[1:]
x, y = map(float, re.search(r"x (-?[0-9.]+) m, y (-?[0-9.]+) m", hil).groups())
dep = math.hypot(x, y) / float(secs)
sim = float(sim_m) / float(sim_s)
print(f"seed {seed} command {cmd}: rollout {sim:.4f} m/s, deploy {dep:.4f} m/s, ratio {dep / sim:.2f}; {state}")
PY
done
