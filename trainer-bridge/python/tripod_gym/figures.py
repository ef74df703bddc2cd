"""``python -m tripod_gym figures --out DIR``: the counterparts of the thesis's figs. 4.1-4.10
from our analytic models (``tripod_gym.analysis``), for the robot as configured, plus a
mass-distribution study: how the legs' share of the mass changes the largest holding torque,
the two-leg tipping time and the scripted gaits' distance and falls in 10 s (simulated on
the reduced engine, :func:`tripod_gym.gaits.gait_trial`).

The thesis's own parameter sets are not geometrically closed (its support-triangle heights
do not follow from its leg lengths) and it prints neither its force profile nor its timing,
so these figures use the configured robot (by default the prototype) in the two poses of its
parameter sets (theta2, theta3) = (pi/6, pi/3) ("set 1") and (pi/3, pi/3) ("set 2"), and a
bang-coast-bang platform motion (eqs. 3.63-3.73) of 5 cm away from the back leg in 2 s.
The back leg is leg a (on the platform's +x axis); the platform moves along -x.
"""

from __future__ import annotations

import argparse
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from . import analysis
from .config import build_config
from .gaits import GAITS, gait_trial

POSES = {"set 1": (math.pi / 6, math.pi / 3), "set 2": (math.pi / 3, math.pi / 3)}


def _mounts(cfg: dict[str, Any]) -> list[tuple[np.ndarray, np.ndarray]]:
    r = cfg["robot"]["platform_radius_m"]
    out = []
    for a in cfg["robot"]["leg_mount_angles_rad"]:
        rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        out.append((np.array([r * math.cos(a), r * math.sin(a), 0.0]), rot))
    return out


def bang_coast_bang(distance_m: float, total_secs: float, mass_kg: float, n: int = 400,
                    coast_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time, displacement and acceleration of the symmetric profile (eqs. 3.63-3.73)."""
    ta = total_secs * (1 - coast_fraction) / 2
    tc = total_secs * coast_fraction
    k = distance_m * mass_kg / (ta * ta + ta * tc)
    t = np.linspace(0, total_secs, n)
    acc = np.where(t < ta, k / mass_kg, np.where(t < ta + tc, 0.0, -k / mass_kg))
    vel = np.concatenate([[0], np.cumsum((acc[1:] + acc[:-1]) / 2 * np.diff(t))])
    pos = np.concatenate([[0], np.cumsum((vel[1:] + vel[:-1]) / 2 * np.diff(t))])
    return t, pos, acc


def stance_motion(pose: tuple[float, float], extra_force_n: float = 0.0,
                  mass_scale: float = 1.0, **config: Any) -> dict[str, np.ndarray]:
    """The platform moves 5 cm along -x over 2 s with the feet fixed on the ground: per time
    step the stance legs' joint angles by IK, the CoP, and the holding torques with the
    inertial force -m a (and `extra_force_n` along -x, fig. 4.7) on the centre of mass."""
    if mass_scale != 1.0:
        base = tomllib.loads(build_config(**config))["robot"]
        for link in ("platform", "hip", "thigh", "shank"):
            config[f"robot_{link}_mass_kg"] = base[link]["mass_kg"] * mass_scale
    config["robot_nominal_pose_rad"] = [0.0, pose[0], pose[1]]
    cfg_toml = build_config(**config)
    cfg = tomllib.loads(cfg_toml)
    mass = sum(cfg["robot"][k]["mass_kg"] * (1 if k == "platform" else 3)
               for k in ("platform", "hip", "thigh", "shank"))
    q0 = np.tile([0.0, pose[0], pose[1]], 3)
    s0 = analysis.stance_statics(q0, config=cfg_toml)
    height = None
    mounts = _mounts(cfg)
    # Foot positions in the base frame at the start (the platform's origin over the world's).
    feet0 = [mounts[i][0] + mounts[i][1] @ analysis.leg_forward_kinematics(q0[3 * i:3 * i + 3], config=cfg_toml)
             for i in range(3)]
    t, x, acc = bang_coast_bang(0.05, 2.0, mass)
    qs, torques, cop_dist = [], [], []
    for xi, ai in zip(x, acc):
        q = np.zeros(9)
        for i, (mount_pos, rot) in enumerate(mounts):
            foot_in_base = feet0[i] + np.array([xi, 0.0, 0.0])  # platform moved by -x
            q[3 * i:3 * i + 3] = analysis.leg_inverse_kinematics(
                rot.T @ (foot_in_base - mount_pos), config=cfg_toml, check_limits=False)
        force = np.array([mass * ai - extra_force_n, 0.0, 0.0])  # -m a along -x, plus push
        com = s0["com_in_world_m"]
        s = analysis.stance_statics(q, base_height_m=height, external_force_n=force,
                                    external_point_m=com, config=cfg_toml)
        qs.append(q[:3])
        torques.append(s["joint_torque_nm"][:3])
        cop_dist.append(float(s["feet_xy_m"][0][0] - s["cop_xy_m"][0]))
    return {"time_secs": t, "displacement_m": x, "q_back_leg_rad": np.array(qs),
            "torque_back_leg_nm": np.array(torques), "cop_distance_m": np.array(cop_dist)}


def figures(out: Path, **config: Any) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    summary: dict[str, Any] = {}

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    for k, (label, pose) in enumerate(POSES.items()):
        base = stance_motion(pose, **config)
        pushed = stance_motion(pose, extra_force_n=1.0, **config)
        light = stance_motion(pose, mass_scale=0.5, **config)
        n0 = 1 + 3 * k
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(base["time_secs"], base["cop_distance_m"] * 100)
        ax.set(xlabel="time [s]", ylabel="back foot to CoP [cm]",
               title=f"Fig. 4.{n0}: CoP distance, {label} (theta2, theta3) = "
                     f"({pose[0]:.2f}, {pose[1]:.2f}) rad")
        ax.grid(alpha=0.3)
        save(fig, f"fig4_{n0}_cop_distance_{label.replace(' ', '')}")
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for j, name in enumerate(["theta1 (hip yaw)", "theta2 (hip pitch)", "theta3 (knee)"]):
            ax.plot(base["time_secs"], base["q_back_leg_rad"][:, j], label=name)
        ax.set(xlabel="time [s]", ylabel="angle [rad]", title=f"Fig. 4.{n0 + 1}: back-leg angles, {label}")
        ax.legend()
        ax.grid(alpha=0.3)
        save(fig, f"fig4_{n0 + 1}_angles_{label.replace(' ', '')}")
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for data, style, what in ((base, "-", "robot"), (pushed, "--", "+1 N along -x"),
                                  (light, ":", "half the mass")):
            if k == 0 and what != "robot":
                continue  # the thesis shows the variants for set 2 (figs. 4.7, 4.8)
            for j, name in ((1, "tau2"), (2, "tau3")):
                ax.plot(data["time_secs"], data["torque_back_leg_nm"][:, j], style,
                        label=f"{name}, {what}")
        ax.set(xlabel="time [s]", ylabel="motor torque [N m]",
               title=f"Fig. 4.{n0 + 2}{'/4.7/4.8' if k else ''}: back-leg torques, {label}")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save(fig, f"fig4_{n0 + 2}_torques_{label.replace(' ', '')}")
        summary[label] = {"peak_torque_nm": float(np.abs(base["torque_back_leg_nm"]).max()),
                          "peak_torque_pushed_nm": float(np.abs(pushed["torque_back_leg_nm"]).max()),
                          "peak_torque_half_mass_nm": float(np.abs(light["torque_back_leg_nm"]).max())}

    # Fig. 4.9: phi_1 under perpendicular force pulses of 0.5 s (leg a lifted).
    fig, ax = plt.subplots(figsize=(6, 3.5))
    tip = analysis.two_leg_tipping(0, [0.1], **config)
    for force in (-20.0, -10.0, -5.0, 0.0):
        r = analysis.two_leg_simulate(0, tip["phi0_rad"], 0.0, 1.0, 1e-4, force, 0.5, **config)
        ax.plot(r["time_secs"], r["phi_rad"], label=f"f_p = {force:g} N for 0.5 s")
    ax.set(xlabel="time [s]", ylabel="phi_1 [rad]",
           title="Fig. 4.9: two-leg stance under force pulses")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save(fig, "fig4_9_phi1_force_pulses")

    # Fig. 4.10: phase portrait (trajectories from a grid of initial states).
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for phi0 in np.linspace(-0.6, 0.6, 9):
        for w0 in np.linspace(-3, 3, 9):
            r = analysis.two_leg_simulate(0, phi0, w0, 0.25, 1e-3, **config)
            ax.plot(r["phi_rad"], r["phi_dot_rad_per_s"], lw=0.6, color="tab:blue")
            ax.annotate("", xy=(r["phi_rad"][-1], r["phi_dot_rad_per_s"][-1]),
                        xytext=(r["phi_rad"][-2], r["phi_dot_rad_per_s"][-2]),
                        arrowprops=dict(arrowstyle="->", lw=0.6, color="tab:blue"))
    ax.set(xlabel="phi_1 [rad]", ylabel="phi_1 dot [rad/s]", xlim=(-1, 1), ylim=(-6, 6),
           title="Fig. 4.10: phase portrait, two-leg stance")
    ax.grid(alpha=0.3)
    save(fig, "fig4_10_phase_portrait")

    # Mass distribution: leg share of the total mass vs holding torque and tipping time.
    cfg = tomllib.loads(build_config(**config))["robot"]
    total = cfg["platform"]["mass_kg"] + 3 * sum(cfg[k]["mass_kg"] for k in ("hip", "thigh", "shank"))
    leg_now = 3 * sum(cfg[k]["mass_kg"] for k in ("hip", "thigh", "shank"))
    fractions = np.linspace(0.05, 0.6, 12)
    torque, tip_time = [], []
    for f in fractions:
        s = f / (leg_now / total)
        kw = {f"robot_{k}_mass_kg": cfg[k]["mass_kg"] * s for k in ("hip", "thigh", "shank")}
        kw["robot_platform_mass_kg"] = total * (1 - f)
        torque.append(float(np.abs(analysis.stance_statics(**kw, **config)["joint_torque_nm"]).max()))
        tip_time.append(analysis.two_leg_tipping(0, [math.radians(10)], **kw, **config)["tip_times_secs"][0])
    # The scripted gaits' success over the same masses: 10 s on the reduced engine.
    gait_fractions = fractions[::2]
    trials: dict[str, list[dict[str, Any]]] = {name: [] for name in GAITS}
    for f in gait_fractions:
        s = f / (leg_now / total)
        kw = {f"robot_{k}_mass_kg": cfg[k]["mass_kg"] * s for k in ("hip", "thigh", "shank")}
        kw["robot_platform_mass_kg"] = total * (1 - f)
        for name in GAITS:
            trials[name].append(gait_trial(name, 10.0, **kw, **config))
    fig, (ax, ax3) = plt.subplots(1, 2, figsize=(11, 3.8))
    ax.plot(fractions * 100, torque, "o-", color="tab:red", label="largest holding torque")
    ax.set(xlabel="legs' share of the total mass [%]", ylabel="torque [N m]",
           title=f"Mass distribution ({total:.2f} kg in all)")
    ax2 = ax.twinx()
    ax2.plot(fractions * 100, tip_time, "s--", color="tab:blue", label="two-leg tip time to 10 deg")
    ax2.set_ylabel("time [s]")
    ax.legend(loc="upper left", fontsize=8)
    ax2.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    for (name, rows), style in zip(trials.items(), ("o-", "s--")):
        d = np.array([r["distance_m"] for r in rows])
        fell = np.array([r["fell"] for r in rows])
        ax3.plot(gait_fractions * 100, d, style, label=f"{name}")
        if fell.any():
            ax3.plot(gait_fractions[fell] * 100, d[fell], "kx", ms=9)
    ax3.plot([], [], "kx", label="fell")
    ax3.set(xlabel="legs' share of the total mass [%]", ylabel="distance in 10 s [m]",
            title="Scripted gaits vs mass distribution (reduced engine)")
    ax3.legend(fontsize=8)
    ax3.grid(alpha=0.3)
    save(fig, "mass_distribution")
    summary["mass_distribution"] = {
        "leg_fraction": fractions.round(3).tolist(),
        "max_holding_torque_nm": np.round(torque, 4).tolist(),
        "tip_time_10deg_secs": np.round(tip_time, 4).tolist(),
        "gait_leg_fraction": gait_fractions.round(3).tolist(),
        "gaits": {name: [{k: r[k] for k in ("distance_m", "speed_m_per_s", "max_tilt_rad", "fell")}
                         for r in rows] for name, rows in trials.items()},
    }
    (out / "figures.json").write_text(json.dumps(summary, indent=2))
    return written


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym figures", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("figures"))
    p.add_argument("--config", default=None, help="env config TOML (default: the prototype)")
    a = p.parse_args(argv)
    kw = {"config": a.config} if a.config else {}
    for path in figures(a.out, **kw):
        print(path)


if __name__ == "__main__":
    main()
