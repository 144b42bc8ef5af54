"""The boundary map (rimp_arm.studies.boundary): its verdicts on hand-made cells (each can come out
either way), and the physics-step criterion that marks cells as unresolved, checked
against runs at a 4x finer step (with the negative control: a cell beyond it differs)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rimp_arm
import rimp_arm.model as model_mod
from rimp_arm.studies.boundary import RESOLVED_OMEGA_H, boundary_frequency, judge_nyquist


def cell(mode_hz: float, period: float, meets: bool, resolved: bool = True, law: str = "L"):
    return {
        "law": law,
        "actuator_scale": mode_hz / 10,
        "payload_kg": 40.0,
        "period_s": period,
        "nyquist_hz": 0.5 / period,
        "lowest_mode_hz": mode_hz,
        "resolved": resolved,
        "meets": meets,
    }


def test_nyquist_verdict_holds_is_refuted_and_untested():
    # f_N = 10 Hz at 50 ms
    ok = [cell(5, 0.05, False), cell(8, 0.05, False), cell(12, 0.05, True), cell(30, 0.05, True)]
    v = judge_nyquist(ok, "L")
    assert v["holds"] is True and v["met_below"] == 0 and v["met_above"] == 2
    assert v["lowest_ratio_met"] == pytest.approx(1.2)
    # the 4 f_N control is refuted by the cell at 12 Hz (< 40 Hz) that meets the claim
    assert judge_nyquist(ok, "L", factor=4.0)["holds"] is False
    bad = [*ok, cell(9, 0.05, True)]
    v = judge_nyquist(bad, "L")
    assert v["holds"] is False and v["exceptions"] == [(0.9, 40.0, 0.05, 9)]
    assert v["lowest_ratio_met"] == pytest.approx(0.9)
    assert judge_nyquist([cell(30, 0.05, True)], "L")["holds"] is None  # nothing below
    # an unresolved cell is not evidence either way
    assert judge_nyquist([*ok, cell(9, 0.05, True, resolved=False)], "L")["holds"] is True
    assert judge_nyquist(bad, "other law")["holds"] is None


def test_boundary_frequency_is_where_every_higher_cell_meets():
    cells = [cell(f, 0.025, m) for f, m in ((10, False), (18, True), (22, False), (30, True))]
    assert boundary_frequency(cells, "L", 0.025) == 30
    cells.append(cell(40, 0.025, True))
    assert boundary_frequency(cells, "L", 0.025) == 30
    cells.append(cell(50, 0.025, False))
    assert boundary_frequency(cells, "L", 0.025) is None


#: the rigid waist reducer: its oil column is then a mode of the arm, stepped at 1 ms, the
#: case the criterion is for (with the compliant reducer that column is inside the valve's
#: implicit sub-steps, and the waist no longer loses anything at 1 ms)
RIGID = {"waist_reducer_stiffness": 0.0, "waist_backlash": 0.0}


def _omega_h(scale: float, kg: float) -> float:
    from rimp_arm.studies.sizing import modes_on_paths

    m = model_mod.load_model(
        "rimp1000", payload_mass=kg, sizing=model_mod.Sizing(actuator_scale=scale, **RIGID)
    )
    return 2 * math.pi * modes_on_paths(m, ["pressure_drop"])[2] * m.opt.timestep


def _within(scale: float, monkeypatch, timestep: float | None) -> np.ndarray:
    step = {} if timestep is None else {"scenario.timestep": timestep}
    r = rimp_arm.run(
        "pressure_drop",
        controller="sampled_proportional",
        overrides={
            "plant.actuator_scale": scale,
            "plant.payload_mass": 1e-3,
            **{f"plant.{k}": v for k, v in RIGID.items()},
            **step,
        },
    )
    assert r.metrics["timestep_s"] == (timestep or 1e-3)
    return np.array([r.metrics["joints"][j]["within_1lsb_after_settle"] for j in model_mod.JOINTS])


def test_resolved_cells_match_a_4x_finer_step_and_unresolved_ones_do_not(monkeypatch):
    """Scale 1.6 empty (omega_max h 1.70, resolved): 1 ms and 0.25 ms agree within 2
    points on every joint. Scale 2.24 empty (2.4, beyond the criterion): the waist
    loses more than 5 points at 1 ms; the criterion is what keeps that cell out."""
    # the laws' nominal gains are measured once per sizing, at 1 ms, and reused
    assert _omega_h(1.6, 1e-3) <= RESOLVED_OMEGA_H < _omega_h(2.24, 1e-3)
    a = _within(1.6, monkeypatch, None)
    b = _within(1.6, monkeypatch, 0.00025)
    assert np.all(np.abs(a - b) <= 0.02), (a, b)
    c = _within(2.24, monkeypatch, None)
    d = _within(2.24, monkeypatch, 0.00025)
    assert np.max(np.abs(c - d)) > 0.05, (c, d)


@pytest.mark.slow
def test_the_map_reruns_into_the_same_folder(tmp_path):
    """The report's map folder is its own: a reproduce with --overwrite replaces it (a
    sweep's --out with an earlier sweep would be refused), and without --overwrite or
    --resume the earlier reproduce is refused before any work."""
    from rimp_arm.config.scenario import ScenarioError
    from rimp_arm.studies.reproduce import reproduce

    blob = reproduce(tmp_path, quick=True, echo=lambda *_: None, section="map", progress=False)
    with pytest.raises(ScenarioError, match="holds an earlier reproduce"):
        reproduce(tmp_path, quick=True, echo=lambda *_: None, section="map")
    again = reproduce(
        tmp_path, quick=True, echo=lambda *_: None, section="map", overwrite=True, progress=False
    )
    assert len(again["boundary"]["cells"]) == 24 and again["boundary"] == blob["boundary"]
    assert (tmp_path / "boundary" / "results.parquet").is_file()


def test_cell_labels_read_95_only_when_the_cell_meets_the_claim():
    """The map's table rounds down (issue 22: 94.6% read "95" without the star), so that a
    label of 95 or more is always starred; 57% stays 57 (0.57 * 100 is 56.999...)."""
    from rimp_arm.studies.boundary import _cell_text

    def text(w: float, resolved: bool = True) -> str:
        c = {"worst_within_1lsb": w, "meets": w >= 0.95, "resolved": resolved}
        return _cell_text({**c, "lowest_mode_hz": 12.3})

    assert text(0.946) == "94 (12)" and text(0.95) == "95* (12)"
    assert text(0.57) == "57 (12)" and text(1.0, resolved=False) == "100* x (12)"
    assert f"{100 * 0.946:.0f}" == "95"  # the negative control: what it printed before
