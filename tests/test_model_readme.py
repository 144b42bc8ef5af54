"""The model README's parameter table agrees with the compiled model."""

import re
from pathlib import Path

import numpy as np
import pytest

import rimp_arm

README = Path(rimp_arm.model.SCENE_XML).parent / "README.md"


def _table() -> dict[str, list[str]]:
    rows: dict[str, list[str]] = {}
    section = ""
    for line in README.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not line.startswith("|"):
            continue
        if cells[0].startswith("**"):
            section = cells[0].replace("**", "").split(" (")[0]
            continue
        rows[f"{section}/{cells[0]}"] = cells[1:]
    return rows


def _nums(text: str) -> list[float]:
    text = text.replace("−", "-")
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text)]


@pytest.fixture(scope="module")
def table():
    return _table()


def test_masses_ranges_and_areas(table, arm_model):
    m = arm_model
    assert _nums(table["Turret / waist/turret `mass`"][0])[0] == m.body("turret").mass[0]
    assert (
        _nums(table["Upper arm / shoulder/upper arm `mass`"][0])[0] == m.body("upper_arm").mass[0]
    )
    assert _nums(table["Forearm / elbow/forearm `mass`"][0])[0] == m.body("forearm").mass[0]
    for sec, joint in (
        ("Turret / waist", "waist"),
        ("Upper arm / shoulder", "shoulder"),
        ("Forearm / elbow", "elbow"),
    ):
        lo, hi = _nums(table[f"{sec}/{joint} `range`"][0])[:2]
        np.testing.assert_allclose([lo, hi], m.joint(joint).range)
    params = {p.actuator: p for p in rimp_arm.valve_params(m)}
    assert _nums(table["Shoulder actuator/`area_a` (cap side)"][0])[0] == params["shoulder"].area_a
    assert _nums(table["Shoulder actuator/`area_b` (rod side)"][0])[0] == params["shoulder"].area_b
    assert _nums(table["Elbow actuator/`area_a` (cap side)"][0])[0] == params["elbow"].area_a
    assert _nums(table["Elbow actuator/`area_b` (rod side)"][0])[0] == params["elbow"].area_b
    waist_area = _nums(table["Waist actuator/`area_a` (area_b defaults to it)"][0])[0]
    assert waist_area == params["waist"].area_a == params["waist"].area_b
    supply = _nums(table["Plugin defaults used by all three valves/`supply_pressure`"][0])[0]
    assert all(p.supply_pressure == supply for p in params.values())
    assert _nums(table["Simulation/`option/timestep`"][0])[0] == m.opt.timestep
    payload = _nums(table["Composed payload/`payload_box` `mass`"][0])[0]
    assert payload == m.body("payload").mass[0]
