"""Writes the golden policy file that pins the policy format (tests/golden/policy-v1.onnx)
and its golden observation/action pairs (policy-v1.json). Run through
scripts/regen-golden-policy.sh, only for a deliberate format change (after bumping
tripod_policies::POLICY_FORMAT_VERSION). The weights come from a seeded generator, not from
training, so the file does not depend on torch; the actions come from the numpy reference
forward pass (float64), independent of both runtimes the tests check."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from tripod_gym import build_config
from tripod_gym.export import ActorSpec, build_onnx, reference_forward


def golden_spec(obs_dim: int) -> ActorSpec:
    rng = np.random.default_rng(2019)
    sizes = [obs_dim, 256, 256, 9]  # the main job's actor (ppo.yml: pi=[256, 256], tanh)
    layers = [((rng.standard_normal((o, i)) / np.sqrt(i)).astype(np.float32),
               (0.1 * rng.standard_normal(o)).astype(np.float32)) for i, o in zip(sizes, sizes[1:])]
    return ActorSpec(layers=layers, activation="Tanh", squash=False,
                     action_low=np.full(9, -1.0, np.float32), action_high=np.full(9, 1.0, np.float32),
                     obs_mean=0.1 * rng.standard_normal(obs_dim), obs_var=rng.uniform(0.5, 2.0, obs_dim),
                     info={"algo": "golden", "run": "golden"})


def main(out_dir: Path, version: int) -> None:
    config = build_config("walk")
    from tripod_gym import _native

    obs_dim = sum(size for _, _, size, _ in _native.observation_layout("walk"))
    spec = golden_spec(obs_dim)
    (out_dir / f"policy-v{version}.onnx").write_bytes(build_onnx(spec, config))
    rng = np.random.default_rng(7)
    # Spread wide enough that some entries hit the observation clip and the action clip.
    obs = (3.0 * rng.standard_normal((32, obs_dim))).astype(np.float32)
    obs[0] = 0.0
    obs[1] = 50.0
    actions = reference_forward(spec, obs)
    pairs = {"observations": obs.tolist(), "actions": actions.tolist()}
    (out_dir / f"policy-v{version}.json").write_text(json.dumps(pairs))
    print(f"wrote {out_dir}/policy-v{version}.onnx and .json")


if __name__ == "__main__":
    main(Path(sys.argv[1]), int(sys.argv[2]))
