"""Type stubs of the native module (checked against the built module by mypy.stubtest)."""

import os
from typing import Any, final

import numpy as np
from numpy.typing import NDArray

__all__ = ["INFO_FIELDS", "JOINT_NAMES", "NativeEnv", "NativeGait", "NativePolicy", "NativeVecEnv", "__version__", "bench_batch", "cli_main", "default_config_toml", "leg_forward_kinematics", "leg_inverse_kinematics", "leg_jacobian", "load_config_file", "motor_feasibility", "normalize_config", "observation_layout", "policy_metadata", "policy_names", "read_episodes_native", "recover", "reduced_dynamics", "reduced_model", "replay_episode", "reward_terms", "split_normal_forces", "stance_statics", "task_names", "two_leg_simulate", "two_leg_tipping"]

__version__: str
INFO_FIELDS: list[tuple[str, str]]
JOINT_NAMES: list[str]

def default_config_toml() -> str: ...
def task_names() -> list[str]: ...
def normalize_config(overrides: dict[str, Any]) -> str: ...
def load_config_file(path: str) -> str: ...
def observation_layout(task: str) -> list[tuple[str, int, int, str]]: ...
def reward_terms(task: str) -> list[str]: ...
def bench_batch(
    config_toml: str,
    actions: NDArray[np.float32],
    num_steps: int,
    num_threads: int | None = None,
) -> float: ...

def leg_forward_kinematics(config_toml: str, q: NDArray[np.float64]) -> NDArray[np.float64]: ...
def leg_jacobian(config_toml: str, q: NDArray[np.float64]) -> NDArray[np.float64]: ...
def reduced_model(config_toml: str) -> dict[str, Any]: ...
def reduced_dynamics(
    config_toml: str,
    base_pose: NDArray[np.float64],
    q: NDArray[np.float64],
    v: NDArray[np.float64],
    tau: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
def leg_inverse_kinematics(
    config_toml: str,
    target: NDArray[np.float64],
    branch: str = "down",
    check_limits: bool = True,
) -> NDArray[np.float64]: ...
def split_normal_forces(
    feet_xy: NDArray[np.float64], cop_xy: NDArray[np.float64], load_n: float
) -> NDArray[np.float64]: ...
def stance_statics(
    config_toml: str,
    q: NDArray[np.float64],
    base_height_m: float | None = None,
    yaw_rad: float = 0.0,
    external_force_n: NDArray[np.float64] | None = None,
    external_point_m: NDArray[np.float64] | None = None,
) -> dict[str, Any]: ...
def motor_feasibility(
    config_toml: str,
    time_secs: NDArray[np.float64],
    torque_nm: NDArray[np.float64],
    speed_rad_per_s: NDArray[np.float64],
) -> dict[str, Any]: ...
def two_leg_tipping(
    config_toml: str, q: NDArray[np.float64], lifted_leg: int, tilts_rad: list[float]
) -> dict[str, Any]: ...

def two_leg_simulate(
    config_toml: str,
    q: NDArray[np.float64],
    lifted_leg: int,
    phi0_rad: float,
    phi_dot0: float,
    duration_secs: float,
    dt_secs: float = 0.0001,
    pulse_force_n: float = 0.0,
    pulse_secs: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]: ...

@final
class NativeEnv:
    def __new__(cls, config_toml: str) -> NativeEnv: ...
    @property
    def config_toml(self) -> str: ...
    @property
    def observation_dim(self) -> int: ...
    @property
    def reward_terms(self) -> list[str]: ...
    @property
    def elapsed_steps(self) -> int: ...
    @property
    def command(self) -> list[float]: ...
    def reset(
        self, seed: int | None = None
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]: ...
    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[
        NDArray[np.float32],
        float,
        bool,
        bool,
        bool,
        NDArray[np.float32],
        NDArray[np.float64],
    ]: ...
    def ground_truth(self) -> dict[str, Any] | None: ...
    def start_recording(
        self,
        path: str | os.PathLike[str],
        *,
        heavy_envs: list[int] = ...,
        policy: str = ...,
        compression: str = ...,
        shard: bool = ...,
        shard_max_mb: int | None = ...,
        shard_max_episodes: int | None = ...,
        metadata: dict[str, str] | None = ...,
    ) -> None: ...
    @property
    def recording(self) -> bool: ...
    def recording_stats(self) -> tuple[int, int, int, int, float] | None: ...
    def stop_recording(self) -> tuple[list[str], int, int, int, float]: ...

@final
class NativeVecEnv:
    def __new__(
        cls,
        config_toml: str,
        num_envs: int,
        autoreset_mode: str = "next-step",
        num_threads: int | None = None,
    ) -> NativeVecEnv: ...
    @property
    def config_toml(self) -> str: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def observation_dim(self) -> int: ...
    @property
    def reward_terms(self) -> list[str]: ...
    @property
    def num_threads(self) -> int: ...
    def reset(
        self,
        seed: int | None = None,
        seeds: list[int] | None = None,
        mask: NDArray[np.bool_] | None = None,
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]: ...
    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float32],
        NDArray[np.bool_],
        NDArray[np.bool_],
        NDArray[np.bool_],
        NDArray[np.float32],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.float32] | None,
        NDArray[np.float64] | None,
    ]: ...
    def set_num_threads(self, num_threads: int) -> None: ...
    def start_recording(
        self,
        path: str | os.PathLike[str],
        *,
        heavy_envs: list[int] = ...,
        policy: str = ...,
        compression: str = ...,
        shard: bool = ...,
        shard_max_mb: int | None = ...,
        shard_max_episodes: int | None = ...,
        metadata: dict[str, str] | None = ...,
    ) -> None: ...
    @property
    def recording(self) -> bool: ...
    def recording_stats(self) -> tuple[int, int, int, int, float] | None: ...
    def stop_recording(self) -> tuple[list[str], int, int, int, float]: ...

def replay_episode(
    path: str | os.PathLike[str], episode_id: int, out: str | os.PathLike[str] | None = None
) -> dict[str, Any]: ...
def recover(input: str | os.PathLike[str], output: str | os.PathLike[str]) -> dict[str, Any]: ...
def read_episodes_native(path: str | os.PathLike[str]) -> list[dict[str, Any]]: ...

@final
class NativeGait:
    def __new__(cls, config_toml: str, kind: str, gait_toml: str | None = None) -> NativeGait: ...
    def reset(self) -> None: ...
    def act(self, obs: NDArray[np.float32] | None = None) -> NDArray[np.float32]: ...
    @property
    def kind(self) -> str: ...
    @property
    def config_toml(self) -> str: ...
    @property
    def planned_speed_m_per_s(self) -> float: ...
    @property
    def state(self) -> tuple[int, str]: ...
    @property
    def repositioning_counts(self) -> list[tuple[str, int]]: ...
    @property
    def planned_kick_rates_rad_per_s(self) -> list[float] | None: ...
    @property
    def unreachable_targets(self) -> int: ...

@final
class NativePolicy:
    def __new__(
        cls, spec: str, config_toml: str | None = None, num_envs: int = 1, seed: int = 0
    ) -> NativePolicy: ...
    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]: ...
    def reset(self, env: int | None = None) -> None: ...
    @property
    def name(self) -> str: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def observation_dim(self) -> int: ...
    @property
    def config_toml(self) -> str: ...
    @property
    def contract(self) -> dict[str, Any]: ...
    @property
    def metadata(self) -> list[tuple[str, str]] | None: ...

def policy_metadata(config_toml: str) -> list[tuple[str, str]]: ...
def policy_names() -> list[str]: ...
def cli_main(argv: list[str]) -> int: ...
