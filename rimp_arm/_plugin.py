"""Loads the compiled `rimp.servo_valve` actuator plugin into MuJoCo, once."""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco

PLUGIN_NAME = "rimp.servo_valve"
_LIB_NAME = "librimp_servo_valve.so"


class PluginVersionError(RuntimeError):
    """The plugin was compiled against another MuJoCo release than the one running."""


def _find_library() -> Path:
    here = Path(__file__).resolve().parent
    candidates = [here / "_lib" / _LIB_NAME]
    # editable installs keep the compiled files in site-packages, not beside the sources
    try:
        from importlib import resources

        candidates.append(Path(str(resources.files("rimp_arm") / "_lib" / _LIB_NAME)))
    except (ModuleNotFoundError, TypeError):
        pass
    import sys

    candidates += [Path(p) / "rimp_arm" / "_lib" / _LIB_NAME for p in sys.path if p]
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(
        f"{_LIB_NAME} not found (looked in {', '.join(str(c) for c in candidates)}); "
        "install the package with `pip install .` so that the plugin is compiled"
    )


def _build_version() -> str:
    try:
        from rimp_arm._build_info import MUJOCO_BUILD_VERSION
    except ImportError as exc:  # a source tree that was never built
        raise FileNotFoundError(
            "rimp_arm._build_info is missing: the package was not built; run `pip install .`"
        ) from exc
    return MUJOCO_BUILD_VERSION


@functools.cache
def load_plugin() -> Path:
    """Load the servo-valve plugin library; returns its path. Idempotent."""
    built = _build_version()
    running = mujoco.__version__
    if built != running:
        raise PluginVersionError(
            f"rimp.servo_valve was compiled against MuJoCo {built} but MuJoCo {running} is "
            f"running; install mujoco=={built} or rebuild rimp-arm"
        )
    path = _find_library()
    # the header version compiled into the library, read before MuJoCo registers it
    lib = ctypes.CDLL(str(path))
    header = int(lib.rimp_servo_valve_mujoco_header_version())
    if header != mujoco.mj_version():
        raise PluginVersionError(
            f"{path.name} was compiled against MuJoCo headers {header} but the running "
            f"library is {mujoco.mj_version()} ({running})"
        )
    mujoco.mj_loadPluginLibrary(str(path))
    return path
