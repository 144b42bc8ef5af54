"""`make test` and `pytest` from the repository root test the working tree, not a copy."""

import json
from importlib.metadata import distribution
from pathlib import Path

import pytest

import rimp_arm
import rimp_arm.config.scenario
import rimp_arm.controllers
import rimp_arm.model

REPO = Path(__file__).resolve().parent.parent


def _editable() -> bool:
    """Whether rimp-arm is installed editable (PEP 610 direct_url.json), as `make` does."""
    text = distribution("rimp-arm").read_text("direct_url.json")
    return bool(text and json.loads(text).get("dir_info", {}).get("editable"))


# a wheel install (`pip install .`) runs the suite on its copy; these are the editable's
pytestmark = pytest.mark.skipif(not _editable(), reason="rimp-arm is not installed editable")


def test_packages_come_from_the_working_tree():
    """The editable install maps rimp_arm, rimp_arm.controllers, the models and the
    scenarios onto the repository's folders, so an edit there is what the next run uses."""
    assert Path(rimp_arm.__file__).resolve().parent == REPO / "rimp_arm"
    assert Path(rimp_arm.controllers.__file__).resolve().parent == REPO / "controllers"
    assert rimp_arm.model.MODELS_DIR.resolve() == REPO / "models"
    assert rimp_arm.config.scenario.SCENARIOS_DIR.resolve() == REPO / "scenarios"


def test_plugin_is_built_from_the_working_tree_source():
    """The loaded plugin library is the build tree's, newer than its C source (the import
    re-ran the CMake build after any edit of servo_valve.c)."""
    lib = rimp_arm.load_plugin()
    src = REPO / "models" / "plugins" / "servo_valve" / "servo_valve.c"
    assert (REPO / "build") in lib.resolve().parents, lib
    # the install step keeps whole-second file times
    assert lib.stat().st_mtime >= int(src.stat().st_mtime)
