"""The evaluation report (tripod_gym.report): per-episode tracking, reward shares, falls and
energy, for every policy on the same seeds."""

from __future__ import annotations

import numpy as np

from tripod_gym import build_config
from tripod_gym.report import format_table, policy_report


def test_every_policy_meets_the_same_commands_and_the_numbers_hang_together() -> None:
    config = build_config("walk", task_max_episode_steps=100)
    zero = policy_report("zero", config, episodes=3, seed=40)
    gait = policy_report("shift-and-lift", config, episodes=3, seed=40)
    for rep in (zero, gait):
        rows = rep["episodes"]
        assert [r["seed"] for r in rows] == [40, 41, 42]
        for r in rows:
            assert r["steps"] == 100 and not r["fell"]
            shares = r["reward_share"]
            assert set(shares) == {"alive", "lin_vel_tracking", "yaw_rate_tracking"}
            assert shares["alive"] == 1.0 and all(0.0 <= v <= 1.0 for v in shares.values())
            # 1 s windows tile the 2 s episode: the RMS of window means cannot exceed the
            # step-by-step RMS (Jensen).
            assert r["forward_velocity_rms_error_window_m_per_s"] <= r["forward_velocity_rms_error_m_per_s"] + 1e-12
            assert r["yaw_rate_rms_error_window_rad_per_s"] <= r["yaw_rate_rms_error_rad_per_s"] + 1e-12
            assert r["energy_j"] > 0
            # The windowed error is its bias and spread, exactly.
            for err, bias, spread in (("forward_velocity_rms_error_window_m_per_s",
                                       "forward_velocity_window_bias_m_per_s",
                                       "forward_velocity_window_spread_m_per_s"),
                                      ("yaw_rate_rms_error_window_rad_per_s",
                                       "yaw_rate_window_bias_rad_per_s",
                                       "yaw_rate_window_spread_rad_per_s")):
                assert np.isclose(r[err] ** 2, r[bias] ** 2 + r[spread] ** 2, rtol=1e-9)
    # Same seeds, same commands, whatever the policy.
    assert [r["command"] for r in zero["episodes"]] == [r["command"] for r in gait["episodes"]]
    assert len({tuple(r["command"]) for r in zero["episodes"]}) == 3
    # Standing still: no distance worth the name, so its error is the command itself.
    for r in zero["episodes"]:
        assert abs(r["mean_forward_velocity_m_per_s"]) < 0.02
        assert np.isclose(r["forward_velocity_rms_error_window_m_per_s"],
                          abs(r["command"][0] - r["mean_forward_velocity_m_per_s"]), atol=0.02)
        # ... all of it a bias: too slow by the command.
        assert np.isclose(r["forward_velocity_window_bias_m_per_s"], -r["command"][0], atol=0.02)
    # The gait walks: more distance than standing still, and a finite energy per metre.
    assert gait["mean"]["distance_m"] > 5 * zero["mean"]["distance_m"]
    assert np.isfinite(gait["mean"]["energy_per_metre_j_per_m"])
    # The body's motion: standing holds the platform level and still; a gait that shifts
    # its weight onto two feet tilts and moves the platform.
    for r in zero["episodes"]:
        assert 0.0 <= r["mean_tilt_rad"] < 0.02 and 0.0 <= r["height_spread_m"] < 0.002
    assert gait["mean"]["mean_tilt_rad"] > 2 * zero["mean"]["mean_tilt_rad"]
    assert gait["mean"]["height_spread_m"] > 2 * zero["mean"]["height_spread_m"]
    table = format_table([zero, gait]).splitlines()
    assert len(table) == 3 and table[1].startswith("zero") and table[2].startswith("shift-and-lift")


def test_the_lift_leg_report_says_how_long_the_lifted_foot_stays_up() -> None:
    config = build_config("lift-leg", task_max_episode_steps=150)
    zero = policy_report("zero", config, episodes=2, seed=5)
    gait = policy_report("shift-and-lift", config, episodes=2, seed=5)
    for rep in (zero, gait):
        for r in rep["episodes"]:
            assert r["lifted_leg"] in (0, 1, 2)
    # Standing on three feet lifts nothing; a gait that swings each leg in turn lifts the
    # episode's foot for part of the time.
    assert all(r["lifted_foot_fraction"] == 0.0 for r in zero["episodes"])
    assert all(0.0 < r["lifted_foot_fraction"] < 0.8 for r in gait["episodes"])
    assert "lifted" in format_table([zero, gait]).splitlines()[0]


def test_robustness_overrides_change_the_run_config_and_nothing_else() -> None:
    import tomllib

    from tripod_gym.config import override_config, parse_set

    base = build_config("walk", motor_max_target_rate_rad_per_s=16.0)
    sets = parse_set(["sim_backend=rapier", "randomization_enabled=true",
                      "robot_mass_preset=simple"])
    assert sets == {"sim_backend": "rapier", "randomization_enabled": True,
                    "robot_mass_preset": "simple"}
    a, b = tomllib.loads(base), tomllib.loads(override_config(base, **sets))
    assert b["sim"]["backend"] == "rapier" and b["randomization"]["enabled"] is True
    assert b["motor"] == a["motor"] and b["task"] == a["task"]
    # The preset replaces the inertials even though the run's config spells them out.
    assert b["robot"]["thigh"] != a["robot"]["thigh"]
    mass = lambda t: sum(t["robot"][k]["mass_kg"] * (1 if k == "platform" else 3)  # noqa: E731
                         for k in ("platform", "hip", "thigh", "shank"))
    assert abs(mass(a) - mass(b)) < 1e-9
    import pytest

    from tripod_gym.errors import ConfigError

    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_set(["sim_backend"])


def test_an_explicit_backend_runs_every_episode_on_it() -> None:
    """A training config's sim-to-sim share puts episodes on rapier; asking for a backend
    (the robustness checks, sim2sim) asks for it in every episode."""
    import tomllib

    from tripod_gym.config import build_config, override_config

    trained = build_config("walk", randomization_enabled=True,
                           randomization_rapier_episode_share=0.125)
    assert tomllib.loads(trained)["randomization"]["rapier_episode_share"] == 0.125
    for cfg in (override_config(trained, sim_backend="reduced"),
                build_config(None, trained, sim_backend="rapier")):
        assert tomllib.loads(cfg)["randomization"]["rapier_episode_share"] == 0.0
    both = override_config(trained, sim_backend="reduced", randomization_rapier_episode_share=0.5)
    assert tomllib.loads(both)["randomization"]["rapier_episode_share"] == 0.5
