"""A third arm added from outside the package: tests/third_arm holds its plant module
(`twolink_plant.py`), its model folder (`models/twolink`) and a scenario. Nothing in
rimp_arm/ knows it: the simulator, the engine, the metrics, the events and the logs take
its two joints, its drive and its command from the plant and the model."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

import rimp_arm

HERE = Path(__file__).resolve().parent / "third_arm"
SCENARIO = str(HERE / "twolink_swing.toml")
sys.path.insert(0, str(HERE))
import twolink_plant  # noqa: E402  (registers the plant "twolink")


def test_the_arm_touches_only_its_own_files():
    """Its plant imports the plant seam and the arm helpers, nothing of the bundled arms;
    the package has no file that names it (a negative control: the bundled arm is found)."""
    tree = ast.parse((HERE / "twolink_plant.py").read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module} | {
        a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
    }
    ours = {m for m in imported if m.startswith("rimp_arm")}
    assert ours == {"rimp_arm.arm", "rimp_arm.plants.base"}
    package = Path(rimp_arm.__file__).resolve().parent
    sources = [p.read_text() for p in package.rglob("*.py")]
    assert not any("twolink" in text for text in sources)
    assert any("electric_frictionless" in text for text in sources)  # the search works


def test_the_model_follows_the_arm_conventions():
    from rimp_arm.arm import arm_joints, flange_body

    model = rimp_arm.load_model("twolink")
    assert arm_joints(model) == twolink_plant.TwoLinkArm.joints
    assert model.body(flange_body(model)).name == "fore_link"
    d = __import__("mujoco").MjData(model)
    __import__("mujoco").mj_resetDataKeyframe(model, d, model.key("home").id)
    np.testing.assert_allclose(d.qpos[:2], twolink_plant.HOME_QPOS)
    # held at home by the motors' static torque: it stays put for 0.2 s without control
    from rimp_arm.sim import Simulator

    sim = Simulator(model)
    sim.reset(twolink_plant.HOME_QPOS)
    hold = np.broadcast_to(sim.batch.bind("ctrl")[:, None, :], (1, 200, 2)).copy()
    sim.rollout(hold)
    assert np.abs(sim.arm_qpos()[0] - twolink_plant.HOME_QPOS).max() < 1e-4
    sim.reset(twolink_plant.HOME_QPOS)  # control: without the holding torque it falls
    sim.rollout(np.zeros((1, 200, 2)))
    assert np.abs(sim.arm_qpos()[0] - twolink_plant.HOME_QPOS).max() > 0.05
    # the generic payload events: dropped, the 0.1 m box lands on the floor
    sim.reset(twolink_plant.HOME_QPOS)
    assert sim.weld_active()[0]
    sim.payload_drop()
    sim.rollout(hold[:, :1].repeat(1000, axis=1))
    assert not sim.weld_active()[0]
    assert sim.data(0).xpos[sim.payload][2] == pytest.approx(0.05, abs=0.005)


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    from rimp_arm.logs import McapSink

    path = tmp_path_factory.mktemp("twolink") / "run.mcap"
    return rimp_arm.run(SCENARIO, sinks=[McapSink(path)]), path


def test_a_run_tracks_with_two_joints_and_drops_the_payload(logged):
    result, _ = logged
    m = result.metrics
    assert list(m["joints"]) == ["shoulder", "elbow"]
    assert not m["diverged"] and m["problems"] == []
    assert m["tool_path_rms_mm"] < 60.0
    assert [e["type"] for e in m["events"]] == ["payload_drop"]
    # negative control: a 100x weaker gain does not track the same path
    weak = rimp_arm.run(SCENARIO, controller__kp=0.4, controller__kv=0.02)
    assert weak.metrics["tool_path_rms_mm"] > 3 * m["tool_path_rms_mm"]


def test_the_log_carries_its_joints_and_command(logged):
    _, path = logged
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        schemas = {c.topic: s.name for s, c, _ in reader.iter_messages()}
    assert "rimp.TwoLinkJointStates" in schemas.values()


def test_its_scenario_is_checked_against_its_joints():
    from rimp_arm.config.scenario import DELETE
    from rimp_arm.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"waypoints: each point must be \[shoulder, elbow\]"):
        rimp_arm.run(SCENARIO, overrides={"reference.waypoints": [[0.3, -0.9, 0.0]] * 5})
    with pytest.raises(ScenarioError, match="the twolink arm has no such parameter"):
        rimp_arm.run(SCENARIO, plant__supply_pressure=14e6)
    with pytest.raises(ScenarioError, match="need a waist-shoulder-elbow arm"):
        rimp_arm.run(
            SCENARIO,
            overrides={
                "reference.type": "cartesian_line",
                "reference.times": DELETE,
                "reference.waypoints": DELETE,
                "reference.start": [0.9, 0.0, 0.6],
                "reference.end": [0.8, 0.0, 0.7],
                "reference.speed": 0.2,
            },
        )
