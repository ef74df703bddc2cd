"""PPO through TripodVecEnv learns, and the train/evaluate commands produce a complete run.

Why the Stand smoke test measures what it does: the nominal pose already stands, so an
untrained policy rarely falls; what it loses is the penalty for its own exploration noise
(action rate, control effort, height and tilt error), about 0.1 per step against the 1.0
alive bonus. Learning shows as that penalty shrinking. 40k steps (about 25 s on 2 cores)
reduce it reliably (measured: 45.1 -> 46.2 of at most ~50, 14 standard errors, with
the exploration std falling from 1.0 to 0.78); the test asks that the mean return of the last 80 episodes exceed that of
the first 80 by more than four standard errors.
"""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")


def test_ppo_improves_stand_return() -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from tripod_gym.sb3 import TripodVecEnv

    torch.set_num_threads(1)
    returns: list[float] = []

    class Recorder(VecMonitor):
        def step_wait(self):  # type: ignore[no-untyped-def]
            obs, rew, done, infos = super().step_wait()
            returns.extend(info["episode"]["r"] for info in infos if "episode" in info)
            return obs, rew, done, infos

    # gamma 0.9: Stand's penalties are immediate, so a short horizon keeps the advantage
    # estimates quiet; VecNormalize discounts returns with the same gamma.
    env = VecNormalize(Recorder(TripodVecEnv(16, task="stand", task_max_episode_steps=50)),
                       gamma=0.9)
    env.seed(0)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=512, n_epochs=10,
                learning_rate=3e-3, gamma=0.9, seed=0, device="cpu",
                policy_kwargs=dict(log_std_init=0.0))
    model.learn(40_960)
    first, last = np.array(returns[:80]), np.array(returns[-80:])
    se = np.sqrt(first.var() / len(first) + last.var() / len(last))
    print(f"return first {first.mean():.3f}, last {last.mean():.3f}, se {se:.3f}")
    assert last.mean() > first.mean() + 4 * se, (first.mean(), last.mean(), se)


def test_train_and_evaluate_commands(tmp_path) -> None:
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "tripod_gym", "train", "--task", "walk", "--algo", "ppo",
           "--timesteps", "4096", "--n-envs", "4", "--run-dir", str(run), "--eval-every", "2048",
           "--eval-episodes", "2", "--no-progress", "--set", "task_max_episode_steps=40",
           "--record-episodes", "2",
           "--set", "sim_physics_dt_secs=2e-3",
           # rl-zoo3's overrides reach the model and the run's record.
           "--hyperparams", "learning_rate:lin_1e-3", "n_epochs:2",
           # The cap below starts from the policy's std: 0.61 here.
           "policy_kwargs:dict(log_std_init=-0.5, net_arch=[64, 64])",
           "callback:[{'tripod_gym.exploration.NoiseCeiling': {'final_std': 0.3}}]"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ("model.zip", "vecnormalize.pkl", "policy.onnx", "learning_curve.png",
                 "config.toml", "hyperparams.yml", "summary.json", "monitor.csv"):
        assert (run / name).exists(), name
    assert any((run / "tensorboard").iterdir())
    assert "evaluate" in out.stdout
    assert (run / "rollouts.mcap").exists() and "rollouts.mcap" in out.stdout
    summary = json.loads((run / "summary.json").read_text())
    assert summary["timesteps"] == 4096 and len(summary["eval_mean_return"]) >= 1
    # The hyperparameter file's env_kwargs reach the run's config: Walk trains with the robot
    # runtime's target rate limit, and the policy file states it in its contract.
    import tomllib

    config = tomllib.loads((run / "config.toml").read_text())
    assert config["motor"]["max_target_rate_rad_per_s"] == 16.0
    assert "motor_max_target_rate_rad_per_s" in (run / "hyperparams.yml").read_text()
    import yaml
    from stable_baselines3 import PPO

    used = yaml.safe_load((run / "hyperparams.yml").read_text())
    assert used["learning_rate"] == "lin_1e-3" and used["n_epochs"] == 2
    assert used["policy_kwargs"].startswith("dict("), "recorded as written, readable again"
    model = PPO.load(run / "model.zip", device="cpu")
    assert model.n_epochs == 2 and model.lr_schedule(0.5) == pytest.approx(5e-4)
    # The callback entry ran: 4 rollouts, the last capped at 0.61 + (0.3 - 0.61) * 0.75.
    assert used["callback"] == [{"tripod_gym.exploration.NoiseCeiling": {"final_std": 0.3}}]
    assert float(model.policy.log_std.exp().max()) < 0.4
    ev = subprocess.run([sys.executable, "-m", "tripod_gym", "evaluate", str(run),
                         "--episodes", "3", "--n-envs", "3", "--record", str(tmp_path / "r.mcap")],
                        capture_output=True, text=True, timeout=600)
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert "falls per episode" in ev.stdout and "forward velocity" in ev.stdout
    # Each evaluation has its own file: the main job's evaluation.json is not overwritten.
    assert json.loads((run / "evaluation.json").read_text())["episodes"] == 2
    own = run / "evaluation-deterministic-3ep-seed123456.json"
    stats = json.loads(own.read_text())
    assert stats["episodes"] == 3 and stats["mean_length"] <= 40 and str(own) in ev.stdout
    # The same evaluation again is refused (nothing is overwritten unasked), then forced.
    again = [sys.executable, "-m", "tripod_gym", "evaluate", str(run), "--episodes", "3",
             "--n-envs", "3"]
    ev = subprocess.run(again, capture_output=True, text=True, timeout=600)
    assert ev.returncode == 1 and "exists" in ev.stderr and "--force" in ev.stderr, ev.stderr
    assert "Traceback" not in ev.stderr
    # The baseline report: the run, standing still and both gaits on the same seeds.
    base = subprocess.run(again[:5] + ["--baselines", "--episodes", "2"], capture_output=True,
                          text=True, timeout=600)
    assert base.returncode == 0, base.stderr[-3000:]
    reports = json.loads((run / "baselines-2ep-seed123456.json").read_text())
    assert [r["policy"] for r in reports][1:] == ["zero", "shift-and-lift", "kick-and-swing"]
    assert all(len(r["episodes"]) == 2 for r in reports) and "zero" in base.stdout
    # It says which robot it ran on: the run's config keeps Walk's training randomisation.
    assert config["randomization"]["enabled"] and "randomisation on" in base.stdout, base.stdout
    ev = subprocess.run(again + ["--force"], capture_output=True, text=True, timeout=600)
    assert ev.returncode == 0, ev.stderr[-3000:]
    forced = json.loads(own.read_text())
    assert "recording" not in forced, "the forced run recorded nothing"
    assert forced == {k: v for k, v in stats.items() if k != "recording"}, "seeded: same numbers"
    # The recorded evaluation episodes: the exported policy, fed the recorded (raw)
    # observations, gives the recorded actions, and each episode replays bit for bit.
    from tripod_gym import policies
    from tripod_gym.datasets import load_episodes, read_info, replay

    eps = list(load_episodes(tmp_path / "r.mcap"))
    assert len(eps) >= 3
    assert str(run.resolve()) in read_info(tmp_path / "r.mcap")["policy"]
    for ep in eps[:3]:
        act = policies.load(run, num_envs=len(ep.actions)).act
        np.testing.assert_allclose(act(ep.observations[:-1]), ep.actions, atol=1e-5)
        assert replay(tmp_path / "r.mcap", ep.episode_id)["matches"]
    # The trained run as a batch-rollout policy.
    ro = subprocess.run([sys.executable, "-m", "tripod_gym", "rollout", "--policy", str(run),
                         "--envs", "2", "--episodes", "2", "--out", str(tmp_path / "ro"),
                         "--no-progress"], capture_output=True, text=True, timeout=600)
    assert ro.returncode == 0, ro.stderr[-3000:]
    assert len(list(load_episodes(tmp_path / "ro"))) >= 2


def test_hyperparameter_overrides_and_linear_schedules() -> None:
    """rl-zoo3's --hyperparams KEY:VALUE and lin_<start> schedules."""
    from stable_baselines3 import PPO

    from tripod_gym.train import _schedules, parse_hyperparams

    hp = parse_hyperparams("ppo", ["n_epochs:3", "learning_rate:lin_1e-3", "clip_range:0.1",
                                   "policy_kwargs:dict(net_arch=[8])", "use_sde:False",
                                   "target_kl:None", "n_timesteps:2e3"])
    # Literals as rl-zoo3 evaluates them ("False" is not a true string), the rest as text.
    assert hp == {"n_epochs": 3, "learning_rate": "lin_1e-3", "clip_range": 0.1,
                  "policy_kwargs": "dict(net_arch=[8])", "use_sde": False, "target_kl": None,
                  "n_timesteps": 2000.0}
    assert parse_hyperparams("ppo", ["learning_rate:'lin_1e-3'"]) == {"learning_rate": "lin_1e-3"}
    _schedules(hp)
    lr = hp["learning_rate"]
    # SB3's progress_remaining runs from 1 (start) to 0 (end of the budget).
    assert lr(1.0) == pytest.approx(1e-3) and lr(0.25) == pytest.approx(2.5e-4) and lr(0.0) == 0.0
    assert hp["clip_range"] == 0.1
    # The schedule survives SB3's save and load (the run's model.zip).
    import tempfile

    from tripod_gym.sb3 import TripodVecEnv

    model = PPO("MlpPolicy", TripodVecEnv(2), learning_rate=lr, n_steps=8, batch_size=16,
                device="cpu")
    with tempfile.TemporaryDirectory() as d:
        model.save(f"{d}/m.zip")
        assert PPO.load(f"{d}/m.zip", device="cpu").lr_schedule(0.5) == pytest.approx(5e-4)


def test_noise_ceiling_narrows_the_exploration_to_its_final_std() -> None:
    """The ``callback`` entry (rl-zoo3's format) builds NoiseCeiling; it caps every rollout's
    action std by a line from the start std to `final_std` over the budget, and leaves a std
    below the line learned."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from tripod_gym.sb3 import TripodVecEnv
    from tripod_gym.train import callbacks_from

    (ceiling,) = callbacks_from([{"tripod_gym.exploration.NoiseCeiling": {"final_std": 0.2}}])
    seen: list[tuple[float, float]] = []

    class Probe(BaseCallback):
        def _on_rollout_start(self) -> None:
            std = self.model.policy.log_std.detach().exp()
            seen.append((self.model.num_timesteps / self.model._total_timesteps,
                         float(std.max())))

        def _on_step(self) -> bool:
            return True

    model = PPO("MlpPolicy", TripodVecEnv(2, task="walk", task_max_episode_steps=20),
                n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"log_std_init": 0.0})
    with torch.no_grad():
        model.policy.log_std[0] = -3.0  # one action already narrower than the final std
    model.learn(320, callback=[ceiling, Probe()])
    assert len(seen) == 10 and seen[0] == (0.0, pytest.approx(1.0))
    for progress, std in seen:
        assert std <= 1.0 + (0.2 - 1.0) * progress + 1e-6, seen
    assert seen[-1][1] < 0.3
    assert float(model.policy.log_std[0]) < np.log(0.2), "a learned std below the cap stays"
    _refuses(["tripod_gym.exploration.Nothing", [{"tripod_gym.exploration.NoiseCeiling": 3}],
              "collections.OrderedDict",
              [{"tripod_gym.exploration.NoiseCeiling": {"final": 0.1}}],
              [{"tripod_gym.exploration.NoiseCeiling": {"final_std": -1.0}}]],
             {"tripod_gym.exploration.NoiseCeiling": {"final_std": 0.2}})


def _refuses(bad_entries: list[Any], entry: dict[str, Any]) -> None:
    """Each of `bad_entries` is a ConfigError, and `entry`'s callback refuses gSDE PPO (its
    log_std is the std of its noise weights: bounding it would mean something else)."""
    from stable_baselines3 import PPO

    from tripod_gym.errors import ConfigError
    from tripod_gym.sb3 import TripodVecEnv
    from tripod_gym.train import callbacks_from

    for bad in bad_entries:
        with pytest.raises(ConfigError):
            callbacks_from(bad)
    (callback,) = callbacks_from([entry])
    sde = PPO("MlpPolicy", TripodVecEnv(2, task="walk", task_max_episode_steps=20), use_sde=True,
              n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    with pytest.raises(ConfigError, match="gSDE"):
        sde.learn(32, callback=[callback])


def test_noise_floor_keeps_the_exploration_above_its_min_std() -> None:
    """NoiseFloor (the ``callback`` entry) raises every rollout's action std to `min_std`
    where PPO narrowed it below, and leaves a std above the floor learned."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from tripod_gym.sb3 import TripodVecEnv
    from tripod_gym.train import callbacks_from

    (floor,) = callbacks_from([{"tripod_gym.exploration.NoiseFloor": {"min_std": 0.2}}])
    seen: list[list[float]] = []

    class Probe(BaseCallback):
        def _on_rollout_start(self) -> None:
            seen.append(self.model.policy.log_std.detach().exp().tolist())

        def _on_step(self) -> bool:
            return True

    model = PPO("MlpPolicy", TripodVecEnv(2, task="walk", task_max_episode_steps=20),
                n_steps=16, batch_size=32, n_epochs=4, learning_rate=0.05, seed=0,
                device="cpu", policy_kwargs={"log_std_init": np.log(0.5)})
    with torch.no_grad():
        model.policy.log_std[0] = -3.0  # one action starts below the floor
    model.learn(160, callback=[floor, Probe()])
    assert len(seen) == 5 and seen[0][0] == pytest.approx(0.2)
    assert all(min(stds) >= 0.2 - 1e-6 for stds in seen), seen
    after = model.policy.log_std.detach().exp()
    assert float(after[1:].max()) != pytest.approx(0.5), "a std above the floor stays learned"
    _refuses([[{"tripod_gym.exploration.NoiseFloor": {"min_std": 0}}],
              [{"tripod_gym.exploration.NoiseFloor": {"min_std": float("nan")}}],
              [{"tripod_gym.exploration.NoiseFloor": {"floor": 0.1}}]],
             {"tripod_gym.exploration.NoiseFloor": {"min_std": 0.2}})


def test_train_sac_command(tmp_path) -> None:
    run = tmp_path / "sac"
    cmd = [sys.executable, "-m", "tripod_gym", "train", "--task", "stand", "--algo", "sac",
           "--timesteps", "2500", "--n-envs", "2", "--run-dir", str(run), "--eval-every", "100000",
           "--no-progress", "--set", "task_max_episode_steps=50"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    from tripod_gym import policies

    p = policies.load(run)
    assert p.contract["task"] == "stand" and p.metadata is not None
    assert p.metadata["tripod_gym.algo"] == "sac"


def test_bench_command_prints_every_api() -> None:
    out = subprocess.run([sys.executable, "-m", "tripod_gym", "bench", "--envs", "1,4",
                          "--seconds", "0.05", "--repeats", "1"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    rows = [line.split("|") for line in out.stdout.splitlines() if line.strip()[:1].isdigit()]
    assert [int(r[0]) for r in rows] == [1, 4]
    for r in rows:
        assert float(r[1].replace(",", "")) > 0  # Rust batch steps/s
        assert "%" in r[2] and "%" in r[3]       # both Python APIs, as a ratio to Rust


def test_every_evaluation_of_the_learning_curve_plays_the_same_episodes(tmp_path) -> None:
    """The training's evaluation callback reseeds its env: the same policy scores the same at
    every evaluation (SB3's own callback draws new commands each time); the first is at step
    0."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.logger import configure

    from tripod_gym.sb3 import TripodVecEnv
    from tripod_gym.train import _fixed_set_eval

    def returns(callback_class: Any, **kwargs: Any) -> np.ndarray:
        short = dict(task_max_episode_steps=20)
        model = PPO("MlpPolicy", TripodVecEnv(2, task="walk", **short), seed=0, device="cpu",
                    n_steps=8, batch_size=16)
        model.set_logger(configure(None, []))
        cb = callback_class(TripodVecEnv(2, task="walk", **short), n_eval_episodes=2,
                            eval_freq=1, verbose=0, log_path=str(tmp_path), **kwargs)
        cb.init_callback(model)
        cb.on_training_start({}, {})
        at_start = len(cb.evaluations_results)
        for _ in range(3 - at_start):
            cb.n_calls += 1
            cb._on_step()
        return np.array(cb.evaluations_results), at_start

    fixed, at_start = returns(_fixed_set_eval(EvalCallback), eval_seed=7)
    assert fixed.shape == (3, 2) and at_start == 1  # the curve starts at the untrained policy
    np.testing.assert_array_equal(fixed[0], fixed[1])
    np.testing.assert_array_equal(fixed[0], fixed[2])
    drawn, at_start = returns(EvalCallback)
    assert at_start == 0
    assert not np.array_equal(drawn[0], drawn[1])


def test_each_policy_update_gets_the_learner_threads() -> None:
    """`train` gives torch every core for PPO's update and one thread while collecting (where
    the simulation needs the cores)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from tripod_gym.sb3 import TripodVecEnv
    from tripod_gym.train import _learner_threads

    seen: dict[str, set[int]] = {"collect": set(), "update": set()}

    class Probe(PPO):
        def train(self) -> None:
            seen["update"].add(torch.get_num_threads())
            super().train()

    class Collect(BaseCallback):
        def _on_step(self) -> bool:
            seen["collect"].add(torch.get_num_threads())
            return True

    before = torch.get_num_threads()
    try:
        model = Probe("MlpPolicy", TripodVecEnv(2, task="walk", task_max_episode_steps=20),
                      n_steps=8, batch_size=16, n_epochs=1, seed=0, device="cpu")
        model.learn(32, callback=[_learner_threads(BaseCallback, 1, 2), Collect()])
    finally:
        torch.set_num_threads(before)
    assert seen == {"collect": {1}, "update": {2}}
