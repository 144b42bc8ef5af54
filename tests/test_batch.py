"""Per-simulation parameters: one batch whose simulation i runs the scenario with the i-th
values equals the single runs with those --set values."""

import json

import numpy as np
import pytest

import rimp_arm
from rimp_arm.config.scenario import ScenarioError

WALL = ("wall_time_s", "real_time_factor", "sim_seconds_per_wall_second")


def _strip(m):
    return json.dumps({k: v for k, v in m.items() if k not in WALL}, sort_keys=True)


def _single(scenario, duration, sets):
    return rimp_arm.run(scenario, scenario__duration=duration, overrides=sets)


@pytest.mark.parametrize(
    ("scenario", "per_sim"),
    [
        ("payload_drop", {"plant.payload_mass": [10.0, 35.0, 60.0]}),
        ("payload_drop", {"plant.payload_mass": [60.0, 20.0], "events.0.t": [1.0, 2.0]}),
        ("pressure_drop", {"plant.supply_pressure": [14e6, 12e6], "events.0.scale": [0.8, 0.9]}),
        ("painting_line", {"plant.encoder_bits": [10, 12], "controller.gamma": [0.02, 0.05]}),
        ("painting_line", {"controller.kp": [[0.7, 0.9, 0.8], [0.72, 0.87, 0.79]]}),
    ],
    ids=["payload", "payload+event_t", "supply+event_scale", "bits+gamma", "kp_per_channel"],
)
def test_batch_equals_single_runs(scenario, per_sim):
    """Bit for bit: the encoder readings, errors, controller internals and every metric
    (but wall-clock figures) of each simulation equal a single run. This holds for the
    payload mass set per simulation by `Simulator.set_payload_mass` (inertia scaled,
    set_const) against a model compiled with that mass, and for a supply pressure written
    to plugin_state against one compiled into the valve config, as long as no pressure
    reaches the relief valve (its setting follows the compiled supply)."""
    duration = 6.0  # past the bundled events at 5 s
    batch = rimp_arm.run(scenario, scenario__duration=duration, per_sim=per_sim)
    n = len(next(iter(per_sim.values())))
    assert batch.psi.shape[0] == n and len(batch.per_sim) == n
    assert "pooled" in batch.metrics and batch.metrics["nsim"] == n
    for i in range(n):
        single = _single(scenario, duration, {k: v[i] for k, v in per_sim.items()})
        np.testing.assert_array_equal(batch.psi[i], single.psi[0])
        np.testing.assert_array_equal(batch.err_lsb[i], single.err_lsb[0])
        for name, v in single.internals.items():
            np.testing.assert_array_equal(batch.internals[name][i], v[0])
        assert _strip(batch.per_sim[i]) == _strip(single.metrics)


def test_batch_control_other_values_differ():
    """Control for the test above: the simulations of a batch really differ (a payload of
    10 vs 60 kg changes the errors), so the equality is not that of identical copies."""
    b = rimp_arm.run(
        "payload_drop", scenario__duration=6.0, per_sim={"plant.payload_mass": [10.0, 60.0]}
    )
    assert not np.array_equal(b.psi[0], b.psi[1])


@pytest.mark.parametrize(
    ("per_sim", "message"),
    [
        ({"reference.speed": [0.4, 0.5]}, "reference.speed: cannot differ between"),
        ({"plant.payload_mass": [10.0, 20.0], "plant.encoder_bits": [12]}, "same length"),
        ({"events.3.t": [1.0, 2.0]}, "events.3.t: N must be the index"),
        ({"plant.payload_mass": [10.0, -1.0]}, r"\[plant\].payload_mass: must be a mass"),
    ],
)
def test_bad_per_sim_is_a_clear_error(per_sim, message):
    with pytest.raises(ScenarioError, match=message):
        rimp_arm.run("payload_drop", scenario__duration=6.0, per_sim=per_sim)
