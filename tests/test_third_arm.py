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


def test_an_event_type_is_one_declaration_in_its_plant(tmp_path):
    """The arm's own motor_weak event: checked, applied, and its keys in the metrics and
    the sweep columns; a weaker shoulder motor tracks worse after it (negative control:
    scale 1 changes nothing)."""
    from rimp_arm.errors import ScenarioError
    from rimp_arm.studies.sweep import flatten_metrics

    text = Path(SCENARIO).read_text()
    path = tmp_path / "weak.toml"
    path.write_text(text + '\n[[events]]\nt = 1.0\ntype = "motor_weak"\njoint = 0\nscale = 0.5\n')

    def weak(scale):
        return rimp_arm.run(str(path), overrides={"events.1.scale": scale}).metrics

    base, half = weak(1.0), weak(0.3)
    ev = half["events"][1]
    assert (ev["type"], ev["joint"], ev["scale"]) == ("motor_weak", 0, 0.3)
    cols = flatten_metrics(half)
    assert cols["events.1.joint"] == 0 and cols["events.1.scale"] == 0.3
    rms = [m["events"][1]["after"]["rms_error_lsb"][0] for m in (base, half)]
    assert rms[1] > 1.5 * rms[0], rms
    plain = rimp_arm.run(SCENARIO).metrics
    assert base["joints"] == plain["joints"]
    with pytest.raises(ScenarioError, match=r"events.1.joint: must be 0 or 1, got 2"):
        rimp_arm.run(str(path), overrides={"events.1.joint": 2})


def test_a_metric_is_one_declaration():
    """A per-joint metric declared with joint_metric is in every run's metrics and sweep
    columns (checked against its definition on the run's own errors)."""
    from rimp_arm.engine.results import JOINT_METRICS, joint_metric
    from rimp_arm.studies.sweep import flatten_metrics

    @joint_metric("p90_abs_error_lsb", "90th percentile of |r - psi| (LSB)")
    def _p90(s):
        return np.percentile(np.abs(s.e), 90)

    try:
        res = rimp_arm.run(SCENARIO)
    finally:
        del JOINT_METRICS["p90_abs_error_lsb"]
    for j, name in enumerate(["shoulder", "elbow"]):
        want = np.percentile(np.abs(res.err_lsb[0, :, j]), 90)
        assert res.metrics["joints"][name]["p90_abs_error_lsb"] == pytest.approx(want)
        assert flatten_metrics(res.metrics)[f"joints.{name}.p90_abs_error_lsb"] == pytest.approx(
            want
        )
    assert "p90_abs_error_lsb" not in rimp_arm.run(SCENARIO).metrics["joints"]["elbow"]
