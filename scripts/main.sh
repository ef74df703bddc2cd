#!/usr/bin/env bash
# The main job: set up (first run only), train a walking gait with PPO on the native batch
# with the embedded defaults (1.2M steps, 7-10 min of training on 2 cores), export the
# policy to ONNX (RUN/policy.onnx, run in Rust), evaluate it on 16 episodes recorded to MCAP,
# print the baseline tables (the policy beside standing still and the scripted gaits on the
# same held-out seeds: on the nominal robot, where the walk's aims are read, then with the
# training's domain randomisation and pushes), and say where the policy, the learning curve
# and the recorded rollouts are.
# Extra arguments go to `python -m tripod_gym train` (e.g. --task stand --timesteps 1e6).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-python.sh
run="runs/main-$(date +%Y%m%d-%H%M%S)"
.venv/bin/python -m tripod_gym train --task walk --algo ppo \
    --record-episodes 16 --run-dir "$run" "$@"
.venv/bin/python -m tripod_gym evaluate "$run" --baselines --set randomization_enabled=false
.venv/bin/python -m tripod_gym evaluate "$run" --baselines
echo "results: $run (policy.onnx: the exported policy; model.zip, vecnormalize.pkl, learning_curve.png, rollouts.mcap)"
