"""Exported policies: one ONNX file per run that the Rust runtime (tract) and an independent
runtime (onnxruntime) both run as SB3's own ``predict`` does; a golden file pins the format;
bad and mismatched files are typed errors naming what is wrong; a learned policy gives the
same returns through ``tripod rollout`` (Rust alone) as through ``evaluate``."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from tripod_gym import PolicyFileError, PolicyMismatchError, PolicySpecError, policies  # noqa: E402
from tripod_gym.datasets import load_episodes  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden"


def _train(out: Path, task: str, algo: str, steps: int) -> Path:
    cmd = [sys.executable, "-m", "tripod_gym", "train", "--task", task, "--algo", algo,
           "--timesteps", str(steps), "--n-envs", "4", "--run-dir", str(out), "--eval-every",
           "1000000", "--no-progress", "--set", "task_max_episode_steps=100"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("runs")
    return {"ppo": _train(base / "ppo", "walk", "ppo", 4096),
            "sac": _train(base / "sac", "stand", "sac", 2500)}


def _sb3_predict(run: Path, algo: str, obs: np.ndarray) -> np.ndarray:
    from stable_baselines3 import PPO, SAC

    model = {"ppo": PPO, "sac": SAC}[algo].load(run / "model.zip", device="cpu")
    with open(run / "vecnormalize.pkl", "rb") as f:
        vecnorm = pickle.load(f)
    # A policy whose critic sees privileged blocks (tripod_gym.critic) takes them after the
    # observation; its actor ignores them, so zeros do.
    extra = int(model.observation_space.shape[0]) - obs.shape[1]
    obs = np.concatenate([obs, np.zeros((len(obs), extra), obs.dtype)], axis=1)
    actions, _ = model.predict(vecnorm.normalize_obs(obs), deterministic=True)
    return np.asarray(actions)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_rust_and_onnxruntime_match_sb3_predict_on_recorded_observations(
        runs: dict[str, Path], algo: str, tmp_path: Path) -> None:
    run = runs[algo]
    from tripod_gym.rollout import rollout

    summary = rollout(str(run), tmp_path / "data", envs=20, episodes=100, seed=11,
                      max_episode_steps=100, heavy_envs=[])
    assert summary["policy"].endswith("policy.onnx")
    eps = list(load_episodes(tmp_path / "data"))
    obs = np.concatenate([e.observations[:-1] for e in eps])
    recorded = np.concatenate([e.actions for e in eps])
    assert len(obs) >= 10_000
    expected = _sb3_predict(run, algo, obs)
    rust = policies.load(run, num_envs=len(obs)).act(obs)
    onnxrt = ort.InferenceSession(str(run / "policy.onnx")).run(None, {"observation": obs})[0]
    assert np.abs(rust - expected).max() <= 1e-5
    assert np.abs(onnxrt - expected).max() <= 1e-5
    # The rollout ran that policy: its recorded actions are the policy's for its observations.
    assert np.abs(recorded - rust).max() <= 1e-5
    assert np.abs(expected).max() > 0.01, "a policy that outputs zeros would pass vacuously"


def test_the_walk_policy_is_mirror_symmetric_in_sb3_onnxruntime_and_rust(runs: dict[str, Path]) -> None:
    """Walk trains tripod_gym.symmetry.MirrorPolicy: mirrored observations give mirrored
    actions, in every runtime the policy runs in (observations in any memory order)."""
    from tripod_gym.symmetry import MirrorPolicy, mirror_maps
    from stable_baselines3 import PPO

    run = runs["ppo"]
    assert isinstance(PPO.load(run / "model.zip", device="cpu").policy, MirrorPolicy)
    maps = mirror_maps("walk")
    with open(run / "vecnormalize.pkl", "rb") as f:
        rms = pickle.load(f).obs_rms
    rng = np.random.default_rng(3)
    d = maps.obs_index.size  # the observation (statistics of any critic blocks follow it)
    obs = (rng.normal(size=(256, d)) * np.sqrt(rms.var[:d]) + rms.mean[:d]).astype(np.float32)
    mirrored = np.ascontiguousarray(maps.mirror_obs(obs))
    session = ort.InferenceSession(str(run / "policy.onnx"))
    for act in (lambda o: _sb3_predict(run, "ppo", o),
                lambda o: session.run(None, {"observation": o})[0],
                policies.load(run, num_envs=len(obs)).act):
        a, b = act(obs), act(mirrored)
        assert np.abs(maps.mirror_action(a) - b).max() <= 1e-5
        assert np.abs(a - maps.mirror_action(a)).max() > 1e-3, "a symmetric input set proves nothing"
    # A Fortran-order batch is the same observations (it once read as the buffer's order).
    rust = policies.load(run, num_envs=len(obs))
    assert np.array_equal(rust.act(np.asfortranarray(obs)), rust.act(obs))


def test_the_file_states_its_contract_in_one_self_contained_file(runs: dict[str, Path]) -> None:
    run = runs["ppo"]
    model = onnx.load(str(run / "policy.onnx"))
    onnx.checker.check_model(model, full_check=True)
    assert [o.version for o in model.opset_import if o.domain in ("", "ai.onnx")] == [17]
    assert not list(run.glob("*.data")), "weights inside the file, no external data"
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["tripod_gym.format_version"] == "1"
    assert meta["tripod_gym.task"] == "walk" and meta["tripod_gym.algo"] == "ppo"
    layout = json.loads(meta["tripod_gym.observation_layout"])
    assert [b["name"] for b in layout][:3] == ["joint_pos_from_nominal", "joint_vel", "imu_gravity_in_base"]
    assert all({"name", "size", "unit"} <= set(b) for b in layout)
    action_map = json.loads(meta["tripod_gym.action_map"])
    assert action_map["mode"] == "position" and action_map["position_action_scale_rad"] > 0
    assert len(json.loads(meta["tripod_gym.joint_names"])) == 9
    assert float(meta["tripod_gym.control_dt_secs"]) == pytest.approx(0.02)
    assert meta["tripod_gym.env_config"] == (run / "config.toml").read_text()
    p = policies.load(run)
    assert p.metadata == meta and p.contract["task"] == "walk"


def test_golden_file_pins_the_format() -> None:
    pairs = json.loads((GOLDEN / "policy-v1.json").read_text())
    obs = np.array(pairs["observations"], np.float32)
    want = np.array(pairs["actions"], np.float32)
    got = ort.InferenceSession(str(GOLDEN / "policy-v1.onnx")).run(None, {"observation": obs})[0]
    assert np.abs(got - want).max() <= 1e-5
    assert np.abs(policies.load(GOLDEN / "policy-v1.onnx", num_envs=len(obs)).act(obs) - want).max() <= 1e-5
    # Today's exporter writes the same graph and metadata from the same weights.
    sys.path.insert(0, str(ROOT / "scripts"))
    from golden_policy import golden_spec  # type: ignore[import-not-found]

    from tripod_gym import _native, build_config
    from tripod_gym.export import build_onnx

    golden = onnx.load(str(GOLDEN / "policy-v1.onnx"))
    now = onnx.load_from_string(build_onnx(golden_spec(obs.shape[1]), build_config("walk")))
    assert now.graph.SerializeToString() == golden.graph.SerializeToString()
    meta_now = {p.key: p.value for p in now.metadata_props}
    meta_golden = {p.key: p.value for p in golden.metadata_props}
    assert meta_now.keys() == meta_golden.keys()
    # The embedded env config is TOML written by the config of its day: it must read as the
    # config today's exporter writes (scripts/regen-golden-policy.sh rewrites the file when
    # the observation changes, as Walk's leg odometry did).
    key = "tripod_gym.env_config"
    assert {k: v for k, v in meta_now.items() if k != key} == {
        k: v for k, v in meta_golden.items() if k != key}
    now_cfg = tomllib.loads(meta_now[key])
    then_cfg = tomllib.loads(_native.normalize_config(tomllib.loads(meta_golden[key])))
    assert now_cfg == then_cfg


def _rewrite(src: Path, dst: Path, edit: Any) -> Path:
    model = onnx.load(str(src))
    edit(model)
    dst.write_bytes(model.SerializeToString())
    return dst


def test_bad_files_are_typed_errors(tmp_path: Path) -> None:
    src = GOLDEN / "policy-v1.onnx"
    data = src.read_bytes()
    (tmp_path / "truncated.onnx").write_bytes(data[: len(data) // 3])
    (tmp_path / "garbage.onnx").write_bytes(np.random.default_rng(0).bytes(5000))
    (tmp_path / "empty.onnx").write_bytes(b"")
    _rewrite(src, tmp_path / "no-metadata.onnx", lambda m: m.ClearField("metadata_props"))

    def rename_input(m: Any) -> None:
        m.graph.input[0].name = "obs"
        for n in m.graph.node:
            n.input[:] = ["obs" if i == "observation" else i for i in n.input]

    _rewrite(src, tmp_path / "renamed.onnx", rename_input)

    def new_version(m: Any) -> None:
        for p in m.metadata_props:
            if p.key == "tripod_gym.format_version":
                p.value = "2"

    _rewrite(src, tmp_path / "v2.onnx", new_version)
    for name, needle in [("truncated", "not a valid ONNX"), ("garbage", "not a valid ONNX"),
                         ("empty", ""), ("no-metadata", "format_version"),
                         ("renamed", "inputs"), ("v2", "version 2")]:
        with pytest.raises(PolicyFileError, match=needle or None) as e:
            policies.load(tmp_path / f"{name}.onnx")
        assert e.value.path == str(tmp_path / f"{name}.onnx")
    with pytest.raises(PolicySpecError, match="run folder"):
        policies.load(tmp_path / "absent.onnx")
    with pytest.raises(PolicySpecError, match="policy.onnx"):
        policies.load(tmp_path)


@pytest.mark.parametrize("override,field", [
    (dict(task="stand"), "task"),
    (dict(task="walk", sim_control_decimation=5), "control_dt_secs"),
    (dict(task="walk", motor_position_action_scale_rad=0.3), "action_map.position_action_scale_rad"),
    (dict(task="lift-leg"), "task"),
])
def test_mismatched_envs_are_refused_naming_the_field(override: dict[str, Any], field: str) -> None:
    from tripod_gym import build_config

    task = override.pop("task")
    with pytest.raises(PolicyMismatchError) as e:
        policies.load(GOLDEN / "policy-v1.onnx", config=build_config(task, **override))
    assert e.value.field == field
    assert field in str(e.value)


def test_observation_layout_mismatch_names_the_block(tmp_path: Path) -> None:
    def drop_block(m: Any) -> None:
        for p in m.metadata_props:
            if p.key == "tripod_gym.observation_layout":
                layout = json.loads(p.value)
                layout[4]["name"] = "leg_load_kg"
                p.value = json.dumps(layout)

    bad = _rewrite(GOLDEN / "policy-v1.onnx", tmp_path / "layout.onnx", drop_block)
    with pytest.raises(PolicyMismatchError) as e:
        policies.load(bad)
    assert e.value.field == "observation_layout[4]"


def test_rust_rollout_gives_the_returns_of_evaluate(runs: dict[str, Path], tmp_path: Path,
                                                     tripod_bin: Path) -> None:
    from tripod_gym.evaluate import evaluate
    from tripod_gym.report import run_episodes

    run = runs["ppo"]
    stats = evaluate(run, episodes=4, n_envs=2, seed=4242, record=tmp_path / "eval.mcap")
    # Episode-indexed: another env count gives the same episodes.
    r = subprocess.run([str(tripod_bin), "rollout", "--policy", str(run), "--envs", "3",
                        "--episodes", "4", "--seed", "4242", "--out", str(tmp_path / "ro"),
                        "--quiet", "--heavy-envs", ""], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    def rows(path: Path) -> list[tuple[int, int, float]]:
        return sorted((int(e.seed or -1), len(e), e.episode_return) for e in load_episodes(path))

    rust, recorded = rows(tmp_path / "ro"), rows(tmp_path / "eval.mcap")
    assert [s for s, _, _ in rust] == list(range(4242, 4246))
    assert rust == recorded
    assert stats["episodes"] == 4 and stats["returns"] == [ret for _, _, ret in rust]
    # An independent path, a Python loop over the gymnasium vector env with one env per
    # episode, gives the same returns.
    python = run_episodes(str(run), (run / "config.toml").read_text(), 4, 4242)
    np.testing.assert_allclose([e.episode_return for e in python], stats["returns"], rtol=1e-9)


def test_every_spec_drives_a_vector_env() -> None:
    from tripod_gym import TripodVectorEnv

    assert policies.NAMES[:2] == ["zero", "random[:SEED]"]
    venv = TripodVectorEnv(3, task="walk")
    obs, _ = venv.reset(seed=0)
    for spec in ["zero", "random:3", "shift-and-lift", "kick-and-swing"]:
        p = policies.load(spec, env=venv, num_envs=3)
        a = p.act(obs)
        assert a.shape == (3, 9) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
        obs, *_ = venv.step(a)
    assert np.all(policies.load("zero", env=venv, num_envs=3).act(obs) == 0)
    with pytest.raises(PolicySpecError, match="kick-and-swing"):
        policies.load("moonwalk")
    single = policies.load("random:1", env=venv).act(obs[0])
    assert single.shape == (9,)


def test_task_and_policy_lists_derive_from_the_rust_registries() -> None:
    import gymnasium as gym

    import tripod_gym
    from tripod_gym import _native, envs, gaits, vector
    from tripod_gym.config import TASKS

    assert TASKS == _native.task_names() == ["stand", "walk", "lift-leg"]
    assert sorted(tripod_gym.ENV_IDS.values()) == sorted(TASKS)
    for env_id, task in tripod_gym.ENV_IDS.items():
        spec = gym.spec(env_id)
        cls = getattr(envs, str(spec.entry_point).split(":")[1])
        assert cls.__name__.lower().startswith(task.replace("-", ""))
        assert callable(getattr(vector, str(spec.vector_entry_point).split(":")[1]))
    assert policies.NAMES == _native.policy_names()
    assert set(gaits.GAITS) <= set(policies.NAMES)
