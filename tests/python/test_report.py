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
    # Same seeds, same commands, whatever the policy.
    assert [r["command"] for r in zero["episodes"]] == [r["command"] for r in gait["episodes"]]
    assert len({tuple(r["command"]) for r in zero["episodes"]}) == 3
    # Standing still: no distance worth the name, so its error is the command itself.
    for r in zero["episodes"]:
        assert abs(r["mean_forward_velocity_m_per_s"]) < 0.02
        assert np.isclose(r["forward_velocity_rms_error_window_m_per_s"],
                          abs(r["command"][0] - r["mean_forward_velocity_m_per_s"]), atol=0.02)
    # The gait walks: more distance than standing still, and a finite energy per metre.
    assert gait["mean"]["distance_m"] > 5 * zero["mean"]["distance_m"]
    assert np.isfinite(gait["mean"]["energy_per_metre_j_per_m"])
    table = format_table([zero, gait]).splitlines()
    assert len(table) == 3 and table[1].startswith("zero") and table[2].startswith("shift-and-lift")
