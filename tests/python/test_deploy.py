"""A deployed run from the command line, as a user runs it: `tripod hil` serves the
simulated robot on a pty, `tripod deploy` drives it, and the run's log opens with
`load_episodes` and `tripod info`."""

import subprocess
import time

import numpy as np
import pytest

from tripod_gym._native import observation_layout
from tripod_gym.datasets import load_episodes, read_info


@pytest.fixture
def hil(tripod_bin, tmp_path):
    path_file = tmp_path / "pty"
    config = tmp_path / "walk.toml"
    config.write_text('[task]\nkind = "walk"\n')
    proc = subprocess.Popen(
        [str(tripod_bin), "hil", "--config", str(config), "--path-file", str(path_file)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for _ in range(200):
        if path_file.exists() and path_file.read_text().strip():
            break
        time.sleep(0.05)
    else:
        proc.kill()
        pytest.fail("tripod hil printed no pty")
    yield path_file.read_text().strip(), config, proc
    proc.terminate()
    proc.wait(timeout=10)


def test_a_deployed_run_opens_with_load_episodes(tripod_bin, hil, tmp_path):
    port, config, proc = hil
    log = tmp_path / "run.mcap"
    out = subprocess.run(
        [str(tripod_bin), "deploy", "--policy", "shift-and-lift", "--config", str(config),
         "--port", port, "--command", "0.1,0,0", "--duration", "2", "--log", str(log)],
        capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "Stopped (completed)" in out.stderr
    assert "jitter p50" in out.stderr and "deadline misses" in out.stderr
    (ep,) = list(load_episodes(log))
    steps = len(ep.actions)
    assert 90 <= steps <= 101
    obs = np.asarray(ep.observations)
    layout = {name: (offset, size) for name, offset, size, _ in observation_layout("walk")}
    assert obs.shape == (steps + 1, sum(size for _, size in layout.values()))
    assert np.allclose(obs[:, -3:], [0.1, 0.0, 0.0])
    # The runtime's leg odometry starts at rest with Run and reads the gait walking forward.
    off, _ = layout["leg_odometry_velocity"]
    assert np.abs(obs[0, off:off + 3]).max() < 0.01
    assert obs[-1, off] > 0.005
    # Nothing measures reward or the simulator's ground truth on a robot.
    assert np.isnan(ep.rewards).all()
    assert np.isnan(ep.infos["base_x"]).all()
    info = read_info(log)
    assert info["num_envs"] == 1 and info["task"] == "walk"
    report = subprocess.run([str(tripod_bin), "sim2real", str(log)], capture_output=True,
                            text=True, timeout=60)
    assert report.returncode == 0, report.stderr
    assert "joint_pos_from_nominal" in report.stdout


def test_deploy_without_a_device_is_one_clear_line(tripod_bin, tmp_path):
    out = subprocess.run(
        [str(tripod_bin), "deploy", "--policy", "zero", "--port", str(tmp_path / "ttyUSB9"),
         "--log", str(tmp_path / "run.mcap")], capture_output=True, text=True, timeout=30)
    assert out.returncode == 1
    assert out.stderr.strip().count("\n") == 0, out.stderr
    assert "ttyUSB9" in out.stderr and "No such file or directory" in out.stderr


def test_bring_up_check_then_calibrate(tripod_bin, hil, tmp_path):
    port, config, proc = hil
    check = subprocess.run([str(tripod_bin), "check", "--port", port], capture_output=True,
                           text=True, timeout=30)
    assert check.returncode == 0, check.stderr
    rows = [l.split() for l in check.stdout.splitlines()[1:]]
    assert [r[0] for r in rows][-1] == "hub" and len(rows) == 10
    assert all(r[2] == "1120" for r in rows[:9])  # XM540-W270
    robot = tmp_path / "robot.toml"
    cal = subprocess.run(
        [str(tripod_bin), "calibrate", "--port", port, "--pose", "nominal", "--config",
         str(config), "--out", str(robot)], capture_output=True, text=True, timeout=30)
    assert cal.returncode == 0, cal.stderr
    assert "zero_offset_rad" in robot.read_text()
    # With the offsets, the robot (held still, torque off) reads its nominal pose.
    check = subprocess.run([str(tripod_bin), "check", "--robot", str(robot), "--port", port],
                           capture_output=True, text=True, timeout=30)
    assert check.returncode == 0, check.stderr
    pos = [float(l.split()[8]) for l in check.stdout.splitlines()[1:10]]
    nominal = [0.0, 0.5236, 1.0472] * 3
    assert np.allclose(pos, nominal, atol=2e-3), pos
