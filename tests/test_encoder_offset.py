"""`[plant] encoder_offset`: the encoder's phase, where the joint's zero falls between two
counts (issue 28, item 2: encoder phase as a factor of the held-out family). Checked by
hand-computed readings, the readings of a run lying on the shifted grid, a batch against
single runs, and the default being the reading as it always was."""

import numpy as np
import pytest

import rimp_arm
from rimp_arm.config.scenario import load
from rimp_arm.engine.results import quantise
from rimp_arm.errors import ScenarioError

LSB = 2 * np.pi / 4096
SHORT = {"scenario.duration": 6.0}


def test_readings_by_hand():
    q = np.array([0.3, -0.2, 0.74, 2.5]) * LSB
    # offset 0: the nearest count; 0.5: counts at half-integers; 0.25: a quarter off
    np.testing.assert_allclose(quantise(q, LSB) / LSB, [0, 0, 1, 2], atol=1e-12)
    np.testing.assert_allclose(quantise(q, LSB, 0.5) / LSB, [0.5, -0.5, 0.5, 2.5], atol=1e-12)
    np.testing.assert_allclose(quantise(q, LSB, 0.25) / LSB, [0.75, -0.25, 0.75, 2.75], atol=1e-12)
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, 10_000)
    for off in (0.0, 0.1, 0.5, 0.9):
        e = (quantise(q, LSB, off) - q) / LSB
        assert np.all(np.abs(e) <= 0.5 + 1e-9)  # a reading is within half a count
        frac = (quantise(q, LSB, off) / LSB + off) % 1.0
        assert np.all(np.minimum(frac, 1 - frac) < 1e-6)  # on the shifted grid


def test_a_run_reads_on_the_shifted_grid_and_the_default_is_unchanged():
    zero = rimp_arm.run("pressure_drop", overrides=SHORT)
    named = rimp_arm.run("pressure_drop", overrides=SHORT | {"plant.encoder_offset": 0.0})
    np.testing.assert_array_equal(zero.psi, named.psi)
    half = rimp_arm.run("pressure_drop", overrides=SHORT | {"plant.encoder_offset": 0.5})
    frac = (half.psi / LSB + 0.5) % 1.0
    assert np.all(np.minimum(frac, 1 - frac) < 1e-6)
    assert not np.array_equal(half.psi, zero.psi)  # negative control: it reaches the reading


def test_a_batch_of_offsets_is_its_single_runs():
    b = rimp_arm.run("pressure_drop", overrides=SHORT, per_sim={"plant.encoder_offset": [0.0, 0.3]})
    for i, off in enumerate((0.0, 0.3)):
        one = rimp_arm.run("pressure_drop", overrides=SHORT | {"plant.encoder_offset": off})
        np.testing.assert_array_equal(b.psi[i], one.psi[0])
        assert b.per_sim[i]["joints"] == one.metrics["joints"]


@pytest.mark.parametrize("bad", [1.0, -0.1, "x", float("nan")])
def test_an_offset_outside_one_count_is_refused(bad):
    with pytest.raises(ScenarioError, match=r"\[plant\]\.encoder_offset"):
        load("pressure_drop", {"plant.encoder_offset": bad})


def test_the_environment_reads_the_same_encoder():
    from rimp_arm.env import Environment

    env = Environment("pressure_drop", overrides=SHORT | {"plant.encoder_offset": 0.5})
    ts = env.reset()
    frac = (ts.observation["encoder"] / LSB + 0.5) % 1.0
    assert np.all(np.minimum(frac, 1 - frac) < 1e-6)
