"""The Python API refuses what the CLI refuses, with a ScenarioError (or ValueError) that
names the key and what is allowed, never a TypeError from deep inside; numpy numbers are
numbers (issue 22, item 2)."""

from __future__ import annotations

import numpy as np
import pytest

import rimp_arm
from rimp_arm.engine.loading import flatten_overrides
from rimp_arm.env import Environment
from rimp_arm.errors import ScenarioError

SWING = "electric_waist_swing"
SHORT = {"scenario__duration": 0.3}


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"per_sim": {"plant.payload_mass": 10}}, "must be a list of values"),
        ({"per_sim": {"plant.payload_mass": "10"}}, "must be a list of values"),
        ({"per_sim": {"plant.payload_mass": []}}, "same length >= 1"),
        ({"per_sim": {"plant.payload_mass": [1.0, 2.0], "plant.encoder_bits": [10]}},
         "plant.payload_mass: 2, plant.encoder_bits: 1"),
        ({"per_sim": {"plant.payload_mass": [1.0, 2.0]}, "scenario__nsim": 3},
         "per_sim gives 2 simulations"),
        ({"overrides": {"scenario.duration": 0.5}, "scenario__duration": 0.6}, "given twice"),
        ({"overrides": 3}, "must be a dict"),
    ],
)  # fmt: skip
def test_run_refuses_with_the_key_named(kwargs, words):
    with pytest.raises(ScenarioError, match=words):
        rimp_arm.run(SWING, **{**SHORT, **kwargs})


def test_numpy_numbers_are_numbers():
    a = rimp_arm.run(SWING, plant__encoder_bits=np.int64(10), **SHORT)
    b = rimp_arm.run(SWING, plant__encoder_bits=10, **SHORT)
    np.testing.assert_array_equal(a.psi, b.psi)
    c = rimp_arm.run(SWING, per_sim={"plant.payload_mass": np.array([1.0, 2.0])}, **SHORT)
    assert c.psi.shape[0] == 2
    assert flatten_overrides({"x__y": np.float32(0.5)}) == {"x.y": 0.5}


def test_sweep_grid_needs_lists():
    with pytest.raises(ScenarioError, match="must be a non-empty list of values; got 10"):
        rimp_arm.sweep(SWING, grid={"plant.payload_mass": 10})


@pytest.mark.parametrize("preview", [-1, 1.5, True])
def test_environment_preview_is_an_integer_at_least_zero(preview):
    with pytest.raises(ValueError, match="allowed: an integer >= 0"):
        Environment(SWING, preview=preview)
    assert Environment(SWING, preview=2).preview == 2


def test_no_payload_and_a_window_longer_than_the_run_are_answered():
    """payload_mass = 0 says how to run without a payload (and that value runs); a
    [metrics].window longer than the run is reported as the run's length, the window the
    figures had (a shorter one as given: the control)."""
    import rimp_arm

    with pytest.raises(ScenarioError, match=r"no payload: 0.001, the 1 g an empty gripper"):
        rimp_arm.run("painting_line", plant__payload_mass=0)
    with pytest.raises(ValueError, match=r"no payload: 0.001"):
        rimp_arm.load_model(payload_mass=0)
    assert rimp_arm.run("painting_line", plant__payload_mass=0.001, scenario__duration=0.5)
    long = rimp_arm.run("painting_line", metrics__window=100, scenario__duration=0.5)
    assert long.metrics["window_s"] == 0.5  # the window the figures had, not the one given
    assert rimp_arm.run("painting_line", metrics__window=0.2).metrics["window_s"] == 0.2
