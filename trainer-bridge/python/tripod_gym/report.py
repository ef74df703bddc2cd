"""The evaluation report a locomotion researcher expects, per episode and per policy, with the
zero policy and the scripted gaits beside a trained one on the same seeds
(``python -m tripod_gym evaluate RUN --baselines``).

Every policy runs in Rust (:mod:`tripod_gym.policies`, the same code as datasets and
deployment) with one env per episode, so episode ``k`` of every policy starts from seed
``seed + k`` with the same command. Per episode:

- the command (forward, lateral m/s, yaw rate rad/s) and the achieved mean velocity and yaw
  rate (heading frame);
- tracking error, step by step (RMS over control steps) and over a gait-cycle window (RMS of
  the window means, 1 s windows: a statically walking tripod's speed and yaw swing within each
  step, so the step-by-step error measures the gait's rhythm as much as its tracking), and
  that windowed error split into the mean of the window errors (the bias: signed, how much
  too fast or too slow the episode walked) and their standard deviation (the spread), so
  that ``rms_window^2 = bias^2 + spread^2``. A memoryless policy's speed error is mostly a
  bias that varies with the command and the robot; its spread is the gait's own;
- each positive reward term's share of its maximum (the term's sum over the steps divided by
  its weight times the steps);
- a fall (terminated, not by a physics fault) and the electrical energy per metre travelled;
- how much the body rocks and bounces: the platform's mean tilt (rad) and the standard
  deviation of its height (m). Both scripted gaits tilt 0.03-0.05 rad and bounce 6-8 mm; a
  learned walk can match their return while rocking 0.19-0.25 rad and bouncing 27 mm, a gait no
  one deploys on servos and one that pushes tip over more easily (README "Learned gaits");
- for LiftLeg, the share of the steps in which the lifted foot's contact sensor reads no
  contact (the thesis's two-leg stance).

``--set KEY=VALUE`` evaluates every policy under a changed config (the robustness checks:
``sim_backend=rapier``, ``randomization_enabled=true`` for domain randomisation with pushes,
``robot_mass_preset=simple``); see :func:`tripod_gym.config.override_config`.
"""

from __future__ import annotations

import tomllib
from typing import Any

import numpy as np

from . import _native
from .datasets import Episode

#: Reward terms whose maximum per step is their weight (the share is meaningful for them).
POSITIVE_TERMS = ("alive", "lin_vel_tracking", "yaw_rate_tracking", "foot_clearance", "support")
#: The gait-cycle window of the windowed tracking error, s.
WINDOW_SECS = 1.0


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _windowed(x: np.ndarray, n: int) -> np.ndarray:
    """Means of consecutive windows of `n` steps (a shorter episode is one window)."""
    if x.size < n:
        return np.array([x.mean()]) if x.size else x
    k = x.size // n
    return x[: k * n].reshape(k, n).mean(axis=1)


def _bias_spread(x: np.ndarray) -> tuple[float, float]:
    """Mean and standard deviation of `x` (``rms^2 = mean^2 + std^2``); NaN when empty."""
    return (float(x.mean()), float(x.std())) if x.size else (float("nan"), float("nan"))


def episode_report(ep: Episode, config: dict[str, Any]) -> dict[str, Any]:
    """One episode's row of the report (see the module docs)."""
    sim = config["sim"]
    dt = float(sim["physics_dt_secs"]) * int(sim["control_decimation"])
    layout = {name: (offset, size) for name, offset, size, _ in
              _native.observation_layout(config["task"]["kind"])}
    if "command" in layout:
        off, size = layout["command"]
        command = [float(c) for c in ep.observations[0, off:off + size]]
    else:
        command = [0.0, 0.0, 0.0]
    v = ep.infos["forward_velocity"][1:]
    vy = ep.infos["lateral_velocity"][1:]
    w = ep.infos["yaw_rate"][1:]
    n = max(1, round(WINDOW_SECS / dt))
    v_win, w_win = _windowed(v, n) - command[0], _windowed(w, n) - command[2]
    (v_bias, v_spread), (w_bias, w_spread) = _bias_spread(v_win), _bias_spread(w_win)
    weights = config["task"]["weights"]
    shares = {}
    for term in POSITIVE_TERMS:
        key = f"reward_{term}"
        if key in ep.infos and weights.get(term, 0.0) > 0 and len(ep):
            shares[term] = float(ep.infos[key][1:].astype(np.float64).sum() / (weights[term] * len(ep)))
    lifted: dict[str, Any] = {}
    if "lift_leg_one_hot" in layout and len(ep):
        off, size = layout["lift_leg_one_hot"]
        leg = int(np.argmax(ep.observations[0, off:off + size]))
        contact_off, _ = layout["foot_contact"]
        in_air = ep.observations[1:, contact_off + leg] < 0.5
        lifted = {"lifted_leg": leg, "lifted_foot_fraction": float(in_air.mean())}
    x, y = ep.infos["base_x"], ep.infos["base_y"]
    distance = float(np.hypot(x[-1] - x[0], y[-1] - y[0]))
    energy = float(np.clip(ep.infos["electrical_power"][1:], 0, None).sum() * dt)
    fault = bool(ep.infos["physics_fault"][-1])
    mean_tilt, _ = _bias_spread(ep.infos["tilt"][1:])
    _, height_spread = _bias_spread(ep.infos["base_height"][1:])
    return {
        "seed": ep.seed,
        "steps": len(ep),
        "return": ep.episode_return,
        "command": command,
        "mean_forward_velocity_m_per_s": float(v.mean()),
        "mean_lateral_velocity_m_per_s": float(vy.mean()),
        "mean_yaw_rate_rad_per_s": float(w.mean()),
        "forward_velocity_rms_error_m_per_s": _rms(v - command[0]),
        "forward_velocity_rms_error_window_m_per_s": _rms(v_win),
        "forward_velocity_window_bias_m_per_s": v_bias,
        "forward_velocity_window_spread_m_per_s": v_spread,
        "yaw_rate_rms_error_rad_per_s": _rms(w - command[2]),
        "yaw_rate_rms_error_window_rad_per_s": _rms(w_win),
        "yaw_rate_window_bias_rad_per_s": w_bias,
        "yaw_rate_window_spread_rad_per_s": w_spread,
        "reward_share": shares,
        "fell": bool(ep.terminations[-1]) and not fault,
        "physics_fault": fault,
        "distance_m": distance,
        "energy_j": energy,
        "energy_per_metre_j_per_m": energy / distance if distance > 1e-3 else float("inf"),
        "mean_tilt_rad": mean_tilt,
        "height_spread_m": height_spread,
        **lifted,
    }


def run_episodes(policy: str, config_toml: str, episodes: int, seed: int,
                 threads: int | None = None) -> list[Episode]:
    """Runs `policy` (anything ``--policy`` takes, in Rust) in `episodes` envs stepped
    together, env ``k`` from seed ``seed + k``, until each env's first episode has ended;
    returns those episodes."""
    from . import policies
    from .vector import TripodVectorEnv

    venv = TripodVectorEnv(episodes, config=config_toml, num_threads=threads)
    act = policies.load(policy, config=config_toml, num_envs=episodes, seed=seed).act
    obs, reset_info = venv.reset(seed=seed)
    keys = [k for k in reset_info if not k.startswith("_")]
    first_obs = obs.copy()
    rows: list[list[dict[str, Any]]] = [[] for _ in range(episodes)]
    observations: list[list[np.ndarray]] = [[first_obs[k]] for k in range(episodes)]
    active = np.ones(episodes, bool)
    while active.any():
        action = act(obs)
        obs, reward, terminated, truncated, info = venv.step(action)
        for i in np.flatnonzero(active):
            rows[i].append({"action": action[i], "reward": reward[i],
                            "terminated": bool(terminated[i]), "truncated": bool(truncated[i]),
                            **{key: info[key][i] for key in keys}})
            # (Next-step autoreset: an ending step still returns the episode's last obs.)
            observations[i].append(obs[i].copy())
            if terminated[i] or truncated[i]:
                active[i] = False
    out = []
    for k in range(episodes):
        r = rows[k]
        infos = {key: np.concatenate([[reset_info[key][k]], [x[key] for x in r]]) for key in keys}
        out.append(Episode(
            episode_id=k, env_index=k, seed=seed + k,
            observations=np.stack(observations[k]), actions=np.stack([x["action"] for x in r]),
            rewards=np.array([x["reward"] for x in r], np.float32),
            terminations=np.array([x["terminated"] for x in r]),
            truncations=np.array([x["truncated"] for x in r]), infos=infos))
    venv.close()
    return out


def policy_report(policy: str, config_toml: str, episodes: int, seed: int,
                  threads: int | None = None) -> dict[str, Any]:
    """The per-episode rows of `policy` over seeds ``seed .. seed + episodes - 1`` and their
    means."""
    config = tomllib.loads(config_toml)
    rows = [episode_report(e, config) for e in run_episodes(policy, config_toml, episodes, seed, threads)]
    numeric = [k for k, v in rows[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    mean: dict[str, Any] = {k: float(np.mean([r[k] for r in rows])) for k in numeric if k not in ("seed", "lifted_leg")}
    mean["falls"] = sum(r["fell"] for r in rows)
    # Energy per metre over all the episodes (one that barely moves does not dominate).
    metres = sum(r["distance_m"] for r in rows)
    mean["energy_per_metre_j_per_m"] = (sum(r["energy_j"] for r in rows) / metres
                                        if metres > 1e-3 else float("inf"))
    mean["reward_share"] = {t: float(np.mean([r["reward_share"][t] for r in rows]))
                            for t in rows[0]["reward_share"]}
    return {"policy": policy, "episodes": rows, "mean": mean}


def baselines(run_or_policy: str, config_toml: str, episodes: int, seed: int,
              threads: int | None = None) -> list[dict[str, Any]]:
    """The report of `run_or_policy`, the zero policy and both scripted gaits, same seeds."""
    specs = [run_or_policy, "zero", "shift-and-lift", "kick-and-swing"]
    return [policy_report(s, config_toml, episodes, seed, threads) for s in specs]


def format_table(reports: list[dict[str, Any]]) -> str:
    """The baseline table, one line per policy (means over its episodes)."""
    head = (f"{'policy':<28} {'return':>8} {'falls':>5} {'v err':>6} {'v err 1s':>8} "
            f"{'v bias':>7} {'w err':>6} {'w err 1s':>8} {'lin share':>9} {'yaw share':>9} {'J/m':>7} "
            f"{'tilt':>5} {'h sd mm':>7} {'lifted':>6}")
    lines = [head]
    for r in reports:
        m = r["mean"]
        share = m["reward_share"]
        name = r["policy"] if len(r["policy"]) <= 28 else "..." + r["policy"][-25:]
        lines.append(
            f"{name:<28} {m['return']:>8.1f} {m['falls']:>5} "
            f"{m['forward_velocity_rms_error_m_per_s']:>6.3f} "
            f"{m['forward_velocity_rms_error_window_m_per_s']:>8.3f} "
            f"{m['forward_velocity_window_bias_m_per_s']:>+7.3f} "
            f"{m['yaw_rate_rms_error_rad_per_s']:>6.3f} {m['yaw_rate_rms_error_window_rad_per_s']:>8.3f} "
            f"{share.get('lin_vel_tracking', float('nan')):>9.2f} "
            f"{share.get('yaw_rate_tracking', float('nan')):>9.2f} "
            f"{m['energy_per_metre_j_per_m']:>7.1f} "
            f"{m['mean_tilt_rad']:>5.3f} {m['height_spread_m'] * 1e3:>7.1f} "
            f"{m.get('lifted_foot_fraction', float('nan')):>6.2f}")
    return "\n".join(lines)
