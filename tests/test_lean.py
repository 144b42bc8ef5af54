"""A model compiled for the run ([scenario] lean, `rimp_arm.plants.lean`) gives the run of
the model with every feature: every bundled scenario bit for bit, at the 1 kHz records and
the sampling instants; the forearm on the floor, where only the lean model's contact pair
can act, within a stated bound. Negative controls: an integrator that does change the
trajectories (implicit) and a lean model without its contact pair are caught."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import rimp_arm
from rimp_arm.config.scenario import ScenarioError, bundled
from rimp_arm.engine.runner import SinkBase, load_for_run, run_scenario
from rimp_arm.plants import get_plant
from rimp_arm.plants.electric import ElectricArm
from rimp_arm.plants.hydraulic.plant import HydraulicArm
from rimp_arm.plants.lean import FULL, Features
from rimp_arm.sim import Simulator
from rimp_arm.studies.sweep import WALL_COLUMNS

WALL = set(WALL_COLUMNS)  # the wall-clock figures, which no two runs share
LEAN = Features(free_payload=False, contacts="pairs", integrator="euler")
#: the forearm pressed on the floor: lean and full runs agree within this (rad). Their
#: contacts are equal field for field (test_lean_contact_equals_mujocos_own); the
#: constraint solver's sums over the full model's 9 dofs (the parked payload's among them)
#: and the lean model's 3 round differently (measured 4.4e-16 rad over 1.5 s)
FLOOR_BOUND_RAD = 1e-12


class Recorder(SinkBase):
    """The arm's joint angles and velocities and every actuator state at 1 kHz."""

    fields = ("qvel", "act")

    def start(self, run):
        self.q_adr, self.v_adr = run.sim.arm_qpos_adr, run.sim.arm_dof_adr
        self.rows: list[np.ndarray] = []

    def physics(self, step0, records, control):
        self.rows.append(
            np.concatenate(
                [
                    records["qpos"][:, :, self.q_adr],
                    records["qvel"][:, :, self.v_adr],
                    records["act"],
                    records["site_xpos"].reshape(*records["act"].shape[:2], -1),
                ],
                axis=2,
            )
        )

    def array(self) -> np.ndarray:
        return np.concatenate(self.rows, axis=1)


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items() if k not in WALL}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def _run(name: str, lean: bool):
    scn = load_for_run(name, {"scenario.lean": lean}, None)
    rec = Recorder()
    res = run_scenario(scn, [rec])
    return res, rec.array()


def _same_run(name: str) -> tuple[bool, float]:
    """Whether the lean and the full run are the same bit for bit, and the largest
    difference of their 1 kHz records."""
    (a, ra), (b, rb) = _run(name, True), _run(name, False)
    same = _clean(a.metrics) == _clean(b.metrics) and np.array_equal(ra, rb)
    for x, y in ((a.psi, b.psi), (a.ref, b.ref), (a.err_lsb, b.err_lsb), (a.t, b.t)):
        same = same and np.array_equal(x, y)
    for k in a.internals:
        same = same and np.array_equal(a.internals[k], b.internals[k], equal_nan=True)
    return same, float(np.max(np.abs(ra - rb)))


@pytest.mark.parametrize("name", list(bundled()))
def test_every_bundled_scenario_runs_the_same_lean_and_full(name):
    same, diff = _same_run(name)
    assert same, f"{name}: lean and full runs differ (1 kHz records by up to {diff:g})"


def test_an_integrator_that_changes_the_run_is_caught(monkeypatch):
    # negative control: "implicit" adds the Coriolis terms' velocity derivatives, a
    # different integration of the same plant (the plugin refuses RK4)
    monkeypatch.setattr(HydraulicArm, "lean_integrator", "implicit")
    same, diff = _same_run("painting_line")
    assert not same and diff > 1e-9


def test_features_follow_what_the_run_uses():
    plant = get_plant("rimp1000")
    cases = {
        "painting_line": LEAN,
        "pressure_drop": LEAN,
        "payload_drop": FULL,  # the payload is released
        "payload_pickup": FULL,  # ... and gripped
    }
    for name, want in cases.items():
        scn = load_for_run(name, {}, None)
        assert plant.features(scn) == want, name
        assert plant.features(scn, hold="weld") == FULL, name  # the weld needs the free body
        assert plant.features(load_for_run(name, {"scenario.lean": False}, None)) == FULL
    electric = get_plant("electric")  # keeps implicitfast (test_the_motor_rail...)
    want = Features(free_payload=False, contacts="pairs", integrator=None)
    assert electric.features(load_for_run("electric_painting_line", {}, None)) == want
    lean = plant.load_model(load_for_run("painting_line", {}, None)["plant"], LEAN)
    full = rimp_arm.load_model()
    assert (lean.nv, lean.neq, lean.npair, lean.ngravcomp) == (3, 0, 1, 0)
    assert lean.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert (full.nv, full.neq, full.npair) == (9, 1, 0)
    assert full.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # the lean model's geoms collide only through the pair: no broadphase candidates
    assert not np.any(lean.geom_contype) and not np.any(lean.geom_conaffinity)


def test_lean_is_a_checked_bool():
    with pytest.raises(ScenarioError, match=r"scenario\]?\.?lean.*true"):
        load_for_run("painting_line", {"scenario.lean": "yes"}, None)


def test_a_lean_model_refuses_what_needs_the_free_payload():
    scn = load_for_run("painting_line", {}, None)
    model = get_plant("rimp1000").load_model(scn["plant"], LEAN)
    with pytest.raises(ValueError, match="hold 'weld' needs the payload's free body"):
        Simulator(model, hold="weld")
    sim = Simulator(model)
    sim.reset((0.0, 0.3, -0.9))
    with pytest.raises(ValueError, match="a payload drop needs the payload's free body"):
        sim.payload_drop()


def _pose_on_floor() -> np.ndarray:
    return np.array([0.0, -0.6, -1.45])  # the forearm's capsule 0.23 m into the floor


def test_lean_contact_equals_mujocos_own():
    """The explicit pair gives the contact MuJoCo's own filter and mixing give, field for
    field (a forearm pose in the floor)."""
    contacts = {}
    for name, features in (("full", FULL), ("lean", LEAN)):
        model = rimp_arm.load_model(features=features)
        d = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
        for j, v in zip(("waist", "shoulder", "elbow"), _pose_on_floor(), strict=True):
            d.joint(j).qpos = v
        if name == "full":  # the payload away, as the rigid hold parks it
            d.joint("payload_free").qpos[:3] = (0.0, 0.0, 1000.0)
            d.eq_active[:] = 0
        mujoco.mj_forward(model, d)
        assert d.ncon == 1
        contacts[name] = d.contact
    for field in ("geom", "dist", "pos", "frame", "friction", "solref", "solimp", "mu", "dim"):
        np.testing.assert_array_equal(
            getattr(contacts["full"], field), getattr(contacts["lean"], field), err_msg=field
        )


def _pressed_on_floor(features: Features, contacts: bool = True) -> np.ndarray:
    model = rimp_arm.load_model(features=features)
    if not contacts:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    sim = Simulator(model)
    sim.reset(np.array([0.0, -0.45, -1.3]))
    u = sim.batch.bind("ctrl")[0] + np.array([0.0, -0.3, -0.3])  # down, into the floor
    rec = sim.rollout(np.ascontiguousarray(np.tile(u, (1, 1500, 1))))
    return rec["qpos"][0][:, sim.arm_qpos_adr].copy()


def test_the_forearm_on_the_floor_lean_and_full():
    full, lean = _pressed_on_floor(FULL), _pressed_on_floor(LEAN)
    assert np.max(np.abs(full - lean)) <= FLOOR_BOUND_RAD
    # negative control: the floor does act (without contacts the arm sinks 0.4 rad deeper)
    assert np.max(np.abs(full - _pressed_on_floor(LEAN, contacts=False))) > 0.1


RAIL_BOUND = 1e-13
#: the electric arm driven to its 40 V rail: the shoulder swung 1.05 rad in 0.4 s
RAIL = {
    "reference.times": [0.0, 0.1, 0.5, 1.5],
    "reference.waypoints": [[0, 0.3, -0.9], [0, 0.3, -0.9], [0, -0.75, -0.9], [0, -0.75, -0.9]],
    "scenario.duration": 1.5,
}


def _electric_rail(lean: bool) -> tuple[dict, np.ndarray]:
    scn = load_for_run("electric_waist_swing", {**RAIL, "scenario.lean": lean}, None)
    rec = Recorder()
    res = run_scenario(scn, [rec])
    return _clean(res.metrics), rec.array()


def test_the_motor_rail_lean_and_full(monkeypatch):
    """At the voltage rail the motors' torque depends on their speed (back EMF), which
    implicitfast integrates implicitly: the lean electric arm keeps implicitfast and gives
    the full run within RAIL_BOUND (its implicit solve over 3 dofs rounds otherwise than the
    full model's over 9; measured 1.5e-16 in the 1 kHz records), the same figures to 12
    digits."""
    (ma, ra), (mb, rb) = _electric_rail(True), _electric_rail(False)
    joints = ma["joints"]
    assert max(joints[j]["saturation_fraction"] for j in joints) > 0.01  # at the rail
    assert np.max(np.abs(ra - rb)) <= RAIL_BOUND
    for j in joints:
        for key, v in joints[j].items():
            assert v == pytest.approx(mb["joints"][j][key], rel=1e-12, abs=1e-12), (j, key)
    # negative control: Euler, which does not integrate the back EMF implicitly, differs
    monkeypatch.setattr(ElectricArm, "lean_integrator", "euler")
    _, re = _electric_rail(True)
    assert np.max(np.abs(re - rb)) > 1e-4


def _into_the_limits(features: Features) -> np.ndarray:
    sim = Simulator(rimp_arm.load_model(features=features))
    sim.reset(np.array([0.5, 0.8, 0.3]))
    u = sim.batch.bind("ctrl")[0] + np.array([0.6, 0.6, 0.6])  # every joint up, to its limit
    rec = sim.rollout(np.ascontiguousarray(np.tile(u, (1, 3000, 1))))
    return rec["qpos"][0][:, sim.arm_qpos_adr].copy()


def test_the_joint_limits_lean_and_full():
    full, lean = _into_the_limits(FULL), _into_the_limits(LEAN)
    model = rimp_arm.load_model()
    upper = model.jnt_range[[model.joint(j).id for j in ("shoulder", "elbow")], 1]
    assert np.all(full[-1, 1:] > upper)  # the limits act (the soft constraint lets them in)
    np.testing.assert_array_equal(full, lean)


def test_a_plant_with_a_one_argument_load_model_still_runs(monkeypatch):
    """A plant's load_model(plant_table) of the documented form: a full-feature run passes
    no features to it."""
    from rimp_arm.plants.base import Plant

    def load_model(self, plant):  # the form "Adding a plant" documents
        return self.build(payload_mass=plant.get("payload_mass"))

    monkeypatch.setattr(ElectricArm, "load_model", load_model)
    monkeypatch.setattr(ElectricArm, "supports_lean", False)
    assert "load_model" not in vars(Plant) or Plant.load_model is not load_model
    res = rimp_arm.run("electric_painting_line", scenario__duration=0.5)
    assert res.metrics["nsim"] == 1


def test_pairs_follow_mujocos_filter():
    """The lean pairs are the pairs MuJoCo's own filter collides (a mocap body never with
    the world, an explicit pair not twice), compared with the contacts MuJoCo makes."""
    from rimp_arm.plants.lean import _geom_pairs

    xml = """<mujoco><worldbody>
      <geom name="floor" type="plane" size="2 2 0.1"/>
      <body name="m" mocap="true" pos="0 0 0.05"><geom name="mg" size="0.1"/></body>
      <body name="a" pos="0 0 0.1"><freejoint/><geom name="ag" size="0.1"/></body>
      <body name="b" pos="0.05 0 0.08"><freejoint/><geom name="bg" size="0.1"/></body>
      </worldbody><contact><pair geom1="ag" geom2="bg"/></contact></mujoco>"""
    spec = mujoco.MjSpec.from_string(xml)
    model = spec.compile()
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    made = {frozenset(map(int, c.geom)) for c in d.contact}
    explicit = {frozenset((int(model.pair_geom1[0]), int(model.pair_geom2[0])))}
    found = {frozenset(p) for p in _geom_pairs(spec, model)}
    assert found == made - explicit
    g = {n: model.geom(n).id for n in ("floor", "mg", "ag", "bg")}
    assert frozenset((g["floor"], g["mg"])) not in found  # neither moves
    assert len(found) == 4  # floor and the mocap body each with both free bodies
