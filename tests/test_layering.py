"""One-way dependencies: controllers import neither mujoco nor loggers; the simulator does
not import loggers."""

import ast
from pathlib import Path

import rimp_arm
import rimp_arm.controllers as controllers
import rimp_arm.sim as sim

LOGGERS = {"mcap", "rerun", "foxglove", "matplotlib", "rimp_arm.logs"}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _bad(names: set[str], banned: set[str]) -> set[str]:
    return {n for n in names if any(n == b or n.startswith(b + ".") for b in banned)}


def test_controllers_import_no_mujoco_or_loggers():
    files = sorted(Path(controllers.__file__).parent.glob("*.py"))
    assert len(files) >= 5
    for f in files:
        assert not _bad(_imports(f), LOGGERS | {"mujoco", "dm_control"}), f


def test_simulator_imports_no_loggers():
    assert not _bad(_imports(Path(sim.__file__)), LOGGERS)
    assert not _bad(_imports(Path(rimp_arm.model.__file__)), LOGGERS)


def test_detector_sees_imports():
    # the check above would catch a logger import (the test can fail)
    assert _bad({"mcap.writer", "numpy"}, LOGGERS) == {"mcap.writer"}
