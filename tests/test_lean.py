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
from rimp_arm.plants.hydraulic.plant import HydraulicArm
from rimp_arm.plants.lean import FULL, Features
from rimp_arm.sim import Simulator

WALL = {"wall_time_s", "real_time_factor", "sim_seconds_per_wall_second"}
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
    electric = get_plant("electric")
    assert electric.features(load_for_run("electric_painting_line", {}, None)) == LEAN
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
