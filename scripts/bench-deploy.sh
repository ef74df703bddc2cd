#!/usr/bin/env bash
# The deploy loop's timing on this machine: `tripod hil` (the simulated robot on a pty,
# 1 Mbaud emulated) and `tripod deploy` at the policy's 50 Hz on the same machine, ROUNDS
# runs of SECS seconds each; prints each run's deadline-miss rate and jitter p50/p99/max,
# then the medians. POLICY defaults to the scripted shift-and-lift gait on the walk task; a
# policy file or run folder (POLICY=runs/main-.../policy.onnx) brings its own config.
#   bash scripts/bench-deploy.sh [ROUNDS] [SECS]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${1:-3}"
secs="${2:-20}"
policy="${POLICY:-shift-and-lift}"
source scripts/lib/hil.sh
printf '[task]\nkind = "walk"\n' > "$tmp/walk.toml"
config=()
case "$policy" in
    *.onnx|*/*) hil_src=(--policy "$policy") ;;
    *) hil_src=(--config "$tmp/walk.toml"); config=(--config "$tmp/walk.toml") ;;
esac
for r in $(seq "$rounds"); do
    start_hil "${hil_src[@]}"
    "$bin" deploy --policy "$policy" "${config[@]}" --port "$port" \
        --command 0.1,0,0 --duration "$secs" --log "$tmp/run-$r.mcap" 2>"$tmp/deploy-$r.err" || true
    stop_hil
    grep "timing:" "$tmp/deploy-$r.err" | sed "s/^tripod deploy: timing:/round $r:/"
done
# Medians over the rounds.
cat "$tmp"/deploy-*.err | grep "timing:" | python3 -c '
import re, statistics, sys
rows = [list(map(float, re.findall(r"([0-9.]+) ms", l))) + [float(re.search(r"misses ([0-9.]+)%", l).group(1))] for l in sys.stdin]
med = [statistics.median(c) for c in zip(*rows)]
print(f"median of {len(rows)}: deadline misses {med[4]:.2f}%, jitter p50 {med[0]:.3f} ms, p99 {med[1]:.3f} ms, max {med[2]:.3f} ms; work p50 {med[3]:.3f} ms")'
