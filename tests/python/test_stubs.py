"""The shipped type stubs match the native module, and the package type-checks."""

from __future__ import annotations

import subprocess
import sys
from importlib import resources


def test_stubtest_native_module() -> None:
    out = subprocess.run([sys.executable, "-m", "mypy.stubtest", "tripod_gym._native"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_py_typed_is_shipped() -> None:
    assert resources.files("tripod_gym").joinpath("py.typed").is_file()
    assert resources.files("tripod_gym").joinpath("_native.pyi").is_file()


def test_package_type_checks() -> None:
    # py.typed promises users' type checkers that the package's annotations hold: mypy over
    # the whole package, against the stubs of its dependencies, must find nothing.
    out = subprocess.run([sys.executable, "-m", "mypy", "-p", "tripod_gym"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
