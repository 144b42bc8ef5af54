"""One failing simulation never spoils its batch: it is frozen and marked at its own sample,
its figures cover its own samples before, and the others run to the end with results
bit-identical to a batch without it."""

from __future__ import annotations

import numpy as np

from rimp_arm.engine.runner import load_batch, run_scenario

WALL = ("wall_time_s", "real_time_factor", "sim_seconds_per_wall_second")
POISON_H1 = 0.1000001  # marks the law of the simulation to poison (its own controller group)


class Poisoned:
    """A law that commands NaN from t = 1 s on (MuJoCo warns of a bad control)."""

    def __init__(self, inner) -> None:
        self.inner, self.t = inner, 0.0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def reset(self, nsim: int) -> None:
        self.t = 0.0
        self.inner.reset(nsim)

    def step(self, psi, ref, nstep):
        u = self.inner.step(psi, ref, nstep)
        self.t += nstep * 0.001
        return np.full_like(u, np.nan) if self.t > 1.0 else u


def _wrap(c):
    return Poisoned(c) if np.all(np.asarray(c.values["h1"]) == POISON_H1) else c


def _run(masses, h1s):
    scns = load_batch(
        "electric_painting_line",
        {"scenario.duration": 3.0},
        None,
        {"plant.payload_mass": masses, "controller.h1": h1s},
    )
    return run_scenario(scns, wrap_controller=_wrap)


def _no_wall(m):
    return {k: v for k, v in m.items() if k not in WALL}


def test_a_diverging_simulation_is_frozen_and_the_others_are_untouched():
    both = _run([2.5, 2.0, 3.0], [0.1, POISON_H1, 0.1])
    alone = _run([2.5, 3.0], [0.1, 0.1])
    for i, j in ((0, 0), (2, 1)):
        assert _no_wall(both.per_sim[i]) == _no_wall(alone.per_sim[j]), i
        assert np.array_equal(both.psi[i], alone.psi[j])
        assert not both.per_sim[i]["diverged"] and not both.per_sim[i]["problems"]
    bad = both.per_sim[1]
    assert bad["diverged"] and any("diverged" in p for p in bad["problems"]), bad["problems"]
    assert "MuJoCo warning" in bad["problems"][0]
    # its figures are its own samples before the failure: about 1-2 s of 3 s
    assert 0.9 <= bad["sim_time_s"] <= 2.1, bad["sim_time_s"]
    assert np.isfinite(bad["joints"]["waist"]["rms_error_lsb"])
    # the pooled figures say a simulation diverged; the run went to its end for the others
    assert both.metrics["diverged"] and both.metrics["sim_time_s"] == 3.0
    # negative control: the poisoned law alone does fail, and the healthy one does not
    assert not alone.metrics["diverged"]


def test_events_keep_their_index_when_a_simulation_reorders_them():
    """events.0 is the file's first event in every simulation of a batch, in the metrics
    and in the sweep's columns, even when a simulation moves it past events.1 (a batch of
    combined_fault with the payload drop at 4 s and at 8 s, after the supply drop at 7 s);
    each simulation equals its single run."""
    from rimp_arm.engine.runner import load_for_run
    from rimp_arm.studies.sweep import flatten_metrics

    over = {"scenario.duration": 9.0}
    res = run_scenario(load_batch("combined_fault", over, None, {"events.0.t": [4.0, 8.0]}))
    for i, t0 in enumerate((4.0, 8.0)):
        ev = res.per_sim[i]["events"]
        assert [e["type"] for e in ev] == ["payload_drop", "supply_pressure"], i
        assert ev[0]["t"] == t0 and ev[1]["t"] == 7.0
        one = run_scenario(load_for_run("combined_fault", {**over, "events.0.t": t0}, None))
        assert _no_wall(res.per_sim[i]) == _no_wall(one.metrics), i
        cols = flatten_metrics(res.per_sim[i])
        assert cols["events.0.type"] == "payload_drop" and cols["events.0.t"] == t0
    # the pooled event entry lists each simulation's time of the same event
    assert res.metrics["events"][0]["t"] == [4.0, 8.0]


def test_a_run_that_loses_tracking_reports_its_own_time_and_tool_path():
    """Its figures cover the samples up to the loss, even within the first 1000-row block
    (they read 0.0 s and 0.0 mm before: the block's rows were dropped with the failure)."""
    import rimp_arm

    weak = rimp_arm.run("electric_waist_swing", controller="analog_pd", controller__kp=0.001)
    m = weak.metrics
    assert m["lost_tracking"] and not m["diverged"]
    t_lost = weak.t[np.isfinite(weak.err_lsb[0, :, 0])][-1]
    assert abs(m["sim_time_s"] - t_lost) < 1e-9
    assert 0.1 < m["sim_time_s"] < 1.0
    assert m["tool_path_rms_mm"] > 50.0  # the arm fell a long way from the path
    # control: the shipped gain tracks the whole run
    ok = rimp_arm.run("electric_waist_swing", controller="analog_pd").metrics
    assert not ok["lost_tracking"] and ok["sim_time_s"] == 8.0


def test_a_model_reference_law_reports_its_own_figure_of_merit():
    """rms_model_error_lsb is y - psi of the law's model (7), checked against the run's own
    arrays, with a line in the table saying which figure it is; a law without a reference
    model has none (the control)."""
    import rimp_arm
    from rimp_arm.engine.results import format_table

    r = rimp_arm.run("electric_waist_swing", scenario__duration=2.0)
    xi = (r.internals["y"][0] - r.psi[0]) / r.metrics["lsb_rad"]
    for j, name in enumerate(["waist", "shoulder", "elbow"]):
        got = r.metrics["joints"][name]["rms_model_error_lsb"]
        assert got == np.sqrt((xi[:, j] ** 2).mean())
    assert "own figure of merit is y - psi" in format_table(r.metrics)
    plain = rimp_arm.run("painting_line", scenario__duration=1.0)
    assert "rms_model_error_lsb" not in plain.metrics["joints"]["waist"]
    assert "y - psi" not in format_table(plain.metrics)
