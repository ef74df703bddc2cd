#!/usr/bin/env bash
# The deploy acceptance, as a documented command: for each seed, `tripod rollout` runs the
# policy in simulation for SECS seconds (the episode's command comes from the seed), then
# `tripod deploy` drives the HIL robot (the same simulation, seeded alike, in real time on a
# pty) with that command for SECS seconds of Run; prints both mean forward speeds (heading
# frame: the command's own terms) and their ratio, and the mean yaw rates.
#   bash scripts/deploy-vs-rollout.sh RUN_OR_POLICY [SEED ...]    (default seeds 2000 2001 2002)
set -euo pipefail
cd "$(dirname "$0")/.."
policy="$1"; shift
seeds=("${@:-2000 2001 2002}")
secs="${SECS:-20}"
source scripts/lib/hil.sh
for seed in ${seeds[@]}; do
    steps=$(python3 -c "print(round($secs / 0.02))")
    "$bin" rollout --policy "$policy" --envs 1 --episodes 1 --seed "$seed" \
        --max-episode-steps "$steps" --out "$tmp/ro-$seed" --quiet >/dev/null
    read -r cmd sim_v sim_w < <(.venv/bin/python - "$tmp/ro-$seed" <<'PY'
import sys, numpy as np
from tripod_gym.datasets import load_episodes
e = list(load_episodes(sys.argv[1]))[0]
c = np.asarray(e.observations)[0, -3:]
print(",".join(f"{v:.6f}" for v in c), f"{np.mean(e.infos['forward_velocity'][1:]):.4f}", f"{np.mean(e.infos['yaw_rate'][1:]):.4f}")
PY
)
    start_hil --policy "$policy" --seed "$seed"
    "$bin" deploy --policy "$policy" --port "$port" --command "$cmd" \
        --duration "$secs" --log "$tmp/dep-$seed.mcap" 2>"$tmp/dep.err" || true
    stop_hil
    state=$(grep -oE "(Stopped|SafeStop) \([^)]*\)" "$tmp/dep.err" | head -1)
    python3 - "$seed" "$cmd" "$sim_v" "$sim_w" "$state" "$(tail -1 "$tmp/hil.err")" <<'PY'
import re, sys
seed, cmd, sim_v, sim_w, state, hil = sys.argv[1:]
v, w = map(float, re.search(r"mean forward (-?[0-9.]+) m/s, lateral -?[0-9.]+ m/s, yaw rate (-?[0-9.]+)", hil).groups())
sim_v, sim_w = float(sim_v), float(sim_w)
print(f"seed {seed} command {cmd}: forward rollout {sim_v:.4f} m/s, deploy {v:.4f} m/s, ratio {v / sim_v:.2f}; yaw rate rollout {sim_w:.3f}, deploy {w:.3f} rad/s; {state}")
PY
done
