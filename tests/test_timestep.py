"""`[scenario] timestep`: the physics step as a declared scenario key (issue 28, item 3:
the step is one of the choices a verdict's sensitivity is judged over).

The reference is independent of the key: the same model compiled and its `opt.timestep`
set by hand (what `benchmarks/bench_step_accuracy.py` and the boundary map's check did
before the key existed)."""

import copy

import numpy as np
import pytest

import rimp_arm
import rimp_arm.config.scenario as scenario_mod
from rimp_arm.config.scenario import load, scenario_timestep
from rimp_arm.errors import ScenarioError
from rimp_arm.plants.hydraulic import model as hydraulic_model

SHORT = {"scenario.duration": 6.0}


def test_the_default_step_is_the_models_and_naming_it_changes_nothing():
    scn = load("pressure_drop")
    assert scn["scenario"]["timestep"] == 1e-3
    assert scenario_timestep("pressure_drop") == 1e-3
    assert scenario_timestep("pressure_drop", {"scenario.timestep": 5e-4}) == 5e-4
    a = rimp_arm.run("pressure_drop", overrides=SHORT)
    b = rimp_arm.run("pressure_drop", overrides=SHORT | {"scenario.timestep": 1e-3})
    np.testing.assert_array_equal(a.psi, b.psi)
    assert a.metrics["timestep_s"] == b.metrics["timestep_s"] == 1e-3


def test_a_finer_step_is_the_model_stepped_finer(monkeypatch):
    """0.5 ms by the key equals, bit for bit, the model compiled as usual with its step set
    by hand; and it is not the 1 ms run (negative control: the key reaches the physics)."""
    by_key = rimp_arm.run("pressure_drop", overrides=SHORT | {"scenario.timestep": 5e-4})
    compiled = hydraulic_model._compiled

    def finer(*a, **k):
        m = copy.copy(compiled(*a, **k))
        m.opt.timestep = 5e-4
        return m

    # by hand, without the key: the model's step, and the step scenario validation checks
    # times against
    monkeypatch.setattr(hydraulic_model, "_compiled", finer)
    monkeypatch.setattr(scenario_mod, "physics_timestep", lambda variant=None: 5e-4)
    by_hand = rimp_arm.run("pressure_drop", overrides=SHORT)
    monkeypatch.undo()
    np.testing.assert_array_equal(by_key.psi, by_hand.psi)
    assert by_key.metrics["timestep_s"] == 5e-4
    coarse = rimp_arm.run("pressure_drop", overrides=SHORT)
    assert not np.array_equal(by_key.psi, coarse.psi)
    assert by_key.t.shape == coarse.t.shape  # the same sampling instants, 50 ms apart
    np.testing.assert_allclose(by_key.t, coarse.t)
    # the event still falls on its step: the supply drop's window has its samples
    assert by_key.metrics["events"][0]["after"]["n"] == coarse.metrics["events"][0]["after"]["n"]


@pytest.mark.parametrize(
    "overrides, names",
    [
        ({"scenario.timestep": 0.01}, "[scenario].timestep"),
        ({"scenario.timestep": 0.0}, "[scenario].timestep"),
        ({"scenario.timestep": "1ms"}, "[scenario].timestep"),
        ({"scenario.timestep": 7e-4}, "[controller].period"),
        ({"scenario.timestep": 5e-4, "events.0.t": 5.0002}, "t"),
    ],
)
def test_a_step_the_run_cannot_take_is_refused_naming_the_key(overrides, names):
    with pytest.raises(ScenarioError) as exc:
        load("pressure_drop", overrides)
    assert names in str(exc.value)
