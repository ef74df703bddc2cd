"""The configured robot as a model file: URDF (Pinocchio, rviz, Isaac, ``check_urdf``) or
MJCF (MuJoCo: ``tripod.xml`` and ``scene.xml`` with a floor, as in mujoco_menagerie).

The files are written in Rust (``tripod_env::model_export``) from the kinematic tree the
reduced backend simulates, so their mass matrix and bias forces are the simulation's; the
README written beside them says what each format cannot carry (URDF: joint armature) and how
the motor maps to MuJoCo's position actuators. ``python -m tripod_gym export-model`` is
``tripod export-model`` run in-process: the same flags and files.

Example::

    python -m tripod_gym export-model --format mjcf --out model/
    python -m mujoco.viewer --mjcf=model/scene.xml

    from tripod_gym.model_export import export_model
    export_model("model-simple/", "urdf", robot={"mass_preset": "simple"})
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from . import _native
from .config import build_config

__all__ = ["FORMATS", "export_model", "model_files"]

#: The formats ``format`` takes.
FORMATS = ("urdf", "mjcf")


def model_files(format: str = "mjcf", **config: Any) -> dict[str, str]:
    """The files of ``format`` for the env config of the keywords (those of
    :class:`tripod_gym.TripodEnv`), as file name -> text, without writing anything."""
    return _native.model_files(build_config(**config), format)


def export_model(out: str | os.PathLike[str], format: str = "mjcf", **config: Any) -> list[Path]:
    """Writes :func:`model_files` into ``out`` (created if missing); returns the paths."""
    return [Path(p) for p in _native.write_model(build_config(**config), format, out)]


def main(argv: list[str] | None = None) -> None:
    from .rollout import run_cli

    argv = sys.argv[1:] if argv is None else argv
    sys.exit(run_cli(["export-model", *argv]))


if __name__ == "__main__":
    main()
