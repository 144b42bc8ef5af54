"""`rimp-arm list` shows the defaults the runs of the selected arm use: a law's default that
follows the plant (the measured 1/g of model (5)) is the model's, as the engine builds the
law (`make_controller`); the fallback of a law built without a plant is a negative control."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rimp_arm.cli import _shown, list_defaults
from rimp_arm.config.laws import is_file_law
from rimp_arm.config.scenario import ScenarioError
from rimp_arm.controllers import REGISTRY
from rimp_arm.engine.bank import make_controller
from rimp_arm.engine.loading import load_for_run

SCENARIO = {"rimp1000": "painting_line", "electric": "electric_painting_line"}


def _plain_scenario(tmp_path: Path, model_scenario: str, law: str) -> str | None:
    """The bundled scenario with [controller] holding only the law's name and period (so
    every parameter takes its default), or None where the law does not run on that arm."""
    from rimp_arm.config.scenario import bundled

    text = bundled()[model_scenario].read_text()
    head = text.split("[controller]")[0]
    period = REGISTRY[law].default_period
    path = tmp_path / f"{law}.toml"
    path.write_text(head + f'[controller]\nname = "{law}"\nperiod = {period}\n')
    try:
        load_for_run(str(path), {}, None)
    except ScenarioError:
        return None
    return str(path)


@pytest.mark.parametrize("model", list(SCENARIO))
def test_listed_defaults_are_the_runs(tmp_path, model):
    listed = list_defaults(model)
    checked = 0
    for law in REGISTRY:
        if is_file_law(law):  # registered by another test in this process: not bundled
            continue
        path = _plain_scenario(tmp_path, SCENARIO[model], law)
        if path is None:
            continue
        scn = load_for_run(path, {}, None)
        lsb = 2 * math.pi / 2 ** scn["plant"]["encoder_bits"]
        built = make_controller(scn, lsb).values
        for key, value in listed[law].items():
            np.testing.assert_array_equal(np.asarray(built[key]), np.asarray(value), err_msg=law)
        checked += 1
    assert checked >= 5


def test_the_command_prints_them(tmp_path):
    exe = Path(sys.executable).with_name("rimp-arm")
    out = subprocess.run([str(exe), "list"], capture_output=True, text=True, check=True).stdout
    path = _plain_scenario(tmp_path, "painting_line", "sampled_proportional")
    scn = load_for_run(path, {}, None)
    kp = make_controller(scn, 2 * math.pi / 4096).values["kp"].tolist()
    assert f"      kp = {_shown(kp)}" in out
    # negative control: the fallback of a law built without a plant is not what runs use
    fallback = REGISTRY["sampled_proportional"].params["kp"].default
    assert _shown(fallback) != _shown(kp)
    assert f"      kp = {_shown(fallback)}:" not in out
    assert "7.199999999999999" not in out  # rounded as people read it


def test_an_unknown_model_is_refused():
    exe = Path(sys.executable).with_name("rimp-arm")
    p = subprocess.run([str(exe), "list", "--model", "nope"], capture_output=True, text=True)
    assert p.returncode == 2 and "--model nope" in p.stderr and "rimp1000" in p.stderr


def test_shown():
    assert _shown(7.199999999999999) == "7.2"
    assert _shown([0.91264, 2.32, 2.09]) == "[0.9126, 2.32, 2.09]"
    assert _shown(True) == "True" and _shown("off") == "'off'" and _shown(3) == "3"
