"""The electric d-c motor arm as a plant: psi on the motor shafts, normalised torque
commands, every section 2-3 law runs on it, and bad combinations are refused by name."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest

import rimp_arm
from rimp_arm.config.scenario import ScenarioError
from rimp_arm.controllers import REGISTRY
from rimp_arm.engine.runner import build_reference, load_for_run, quantise, run_scenario
from rimp_arm.reference import ArmGeometry

SECTION3 = [
    "pd_fixed",
    "mrac_dubowsky",
    "mrac_sensitivity",
    "mrac_lyapunov",
    "mrac_spr",
    "mrac_spr_integral",
    "computed_torque",
    "pd_gravity",
]


def test_holding_torque_holds_the_arm():
    """The keyframe's ctrl is the static torque at the motors: the arm stays put under it,
    and the torque is gravity over the gear (mj_inverse on the rigid-payload model)."""
    model = rimp_arm.load_model("electric", payload_mass=2.5)
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    q0 = d.qpos[:3].copy()
    for _ in range(2000):
        mujoco.mj_step(model, d)
    np.testing.assert_allclose(d.qpos[:3], q0, atol=2e-4)  # within the weld's compliance
    rigid = rimp_arm.model.rigid_payload_model(2.5)
    dr = mujoco.MjData(rigid)
    dr.qpos[:] = q0
    mujoco.mj_inverse(rigid, dr)
    gear = model.actuator_gear[:, 0]
    np.testing.assert_allclose(model.key_ctrl[0], dr.qfrc_inverse / gear, rtol=1e-3, atol=1e-6)
    assert model.key_ctrl[0][1] > 0.4  # the shoulder carries a real load (N m at the motor)


def test_psi_is_the_motor_shaft_angle():
    """Encoder readings are gear x joint angle, quantised in motor counts."""
    scn = load_for_run("electric_painting_line", {"scenario.duration": 0.2}, "pd_fixed")
    res = run_scenario(scn)
    model = rimp_arm.load_model("electric")
    gear = model.actuator_gear[:, 0]
    lsb = 2 * np.pi / 2**10
    assert res.metrics["lsb_rad"] == pytest.approx(lsb)
    # the reference in psi is gear x the joint reference the path gives
    joint_ref = build_reference(scn, ArmGeometry.from_model(model))(res.t)
    np.testing.assert_allclose(res.ref[0], joint_ref * gear, rtol=1e-12)
    # psi follows it within 0.1 rad of the joints (so psi is not the joint angle itself)
    assert np.all(np.abs(res.psi[0] - res.ref[0]) < 0.1 * gear)
    assert np.all(np.abs(res.psi[0, -1]) > 5 * np.abs(joint_ref[-1]) - 1e-9)
    np.testing.assert_array_equal(res.psi, quantise(res.psi, lsb))


@pytest.mark.parametrize("law", SECTION3)
def test_every_section3_law_runs_on_the_electric_arm(law):
    scn = load_for_run("electric_payload_pickup", {"scenario.duration": 2.5}, law)
    res = run_scenario(scn)
    m = res.metrics
    assert not m["diverged"] and not m["lost_tracking"], m["problems"]
    if law not in ("computed_torque", "pd_gravity"):
        assert res.internals["y"].shape == res.psi.shape  # the reference model's output
        assert {"kp", "kv"} <= set(res.internals)


def test_computed_torque_tracks_far_better_than_fixed_pd():
    """The centralised baseline with the nominal model: errors of a few counts, where
    law (6) without a model lags by hundreds (gravity, friction, the model's lag)."""
    over = {"scenario.duration": 3.0}
    ct = run_scenario(load_for_run("electric_painting_line", over, "computed_torque")).metrics
    pd = run_scenario(load_for_run("electric_painting_line", over, "pd_fixed")).metrics
    for j in ("waist", "shoulder", "elbow"):
        assert ct["joints"][j]["rms_error_lsb"] < 5.0
        assert pd["joints"][j]["rms_error_lsb"] > 50 * ct["joints"][j]["rms_error_lsb"]


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rimp_arm", *args], capture_output=True, text=True, timeout=120
    )


def test_non_spr_h_is_refused_with_exit_2():
    p = _cli(
        "run", "electric_waist_swing", "--set", "controller.h0=50", "--set", "scenario.duration=0.1"
    )
    assert p.returncode == 2, p.stderr
    assert "strictly positive real" in p.stderr and "h0/h1 < b/a = 40" in p.stderr
    assert "Traceback" not in p.stderr
    ok = _cli(
        "run",
        "electric_waist_swing",
        "--set",
        "controller.h0=50",
        "--set",
        "controller.allow_non_spr=true",
        "--set",
        "scenario.duration=0.1",
    )
    assert ok.returncode == 0, ok.stderr


def test_bad_combinations_name_the_key():
    with pytest.raises(
        ScenarioError,
        match=r"supply_pressure: the electric arm has no such parameter.*model = .rimp1000",
    ):
        load_for_run("electric_painting_line", {"plant.supply_pressure": 14e6}, None)
    with pytest.raises(ScenarioError, match=r"\[controller\].name: computed_torque .*electric"):
        load_for_run("painting_line", {}, "computed_torque")
    with pytest.raises(ScenarioError, match=r"payload_mass: .*7.5"):
        load_for_run("electric_painting_line", {"plant.payload_mass": 20.0}, None)
    with pytest.raises(ScenarioError, match=r"c: \(20\) needs c > 1"):
        load_for_run("electric_painting_line", {"controller.c": 0.5}, "mrac_lyapunov")


def test_list_shows_the_electric_model_and_the_laws():
    p = _cli("list")
    assert p.returncode == 0
    assert "electric" in p.stdout and "PUMA 560" in p.stdout
    for law in SECTION3:
        assert law in p.stdout
    assert set(SECTION3) <= set(REGISTRY)


def test_logs_of_the_electric_arm(tmp_path):
    """MCAP, Rerun and the PNG for a plant without act channels and a 1 ms law: the
    controller message carries the motor-torque command (one value per 1 ms interval) and
    the law's y; joint states every physics step."""
    from mcap.reader import make_reader

    from rimp_arm.logs import protopack
    from rimp_arm.logs.mcap_sink import McapSink
    from rimp_arm.logs.plot import PlotSink
    from rimp_arm.logs.rerun_sink import RerunSink

    scn = load_for_run("electric_payload_pickup", {"scenario.duration": 2.2}, "mrac_spr")
    paths = {k: tmp_path / f"e.{k}" for k in ("mcap", "rrd", "png")}
    res = run_scenario(
        scn, [McapSink(paths["mcap"]), RerunSink(path=paths["rrd"]), PlotSink(paths["png"])]
    )
    assert all(p.stat().st_size > 1000 for p in paths.values())
    with open(paths["mcap"], "rb") as f:
        msgs: dict[str, list] = {}
        for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            msgs.setdefault(channel.topic, []).append((schema, message))
    assert len(msgs["/arm/joint_states"]) == 2201  # t = 0 and every step after it
    schema, m = msgs["/controller"][100]
    cs = protopack.message_class(schema.data, schema.name).FromString(m.data)
    assert [len(j.motor_torque) for j in cs.joints] == [1, 1, 1]
    np.testing.assert_allclose([j.y for j in cs.joints], res.internals["y"][0, 100])
    assert [e for e in msgs["/events"]]  # the pick-up at 2 s


def test_nominal_inertias_of_the_laws_are_the_models():
    """The laws' K(0) = J_nominal phi_0 uses J_i = M_ii / G_i^2 over the peak torque at
    `home` with the rated payload, as the model gives it (model README)."""
    from rimp_arm.controllers.mrac import J_NOMINAL

    m = rimp_arm.model.rigid_payload_model(rimp_arm.model.ELECTRIC_RATED_PAYLOAD_KG)
    d = mujoco.MjData(m)
    d.qpos[:] = rimp_arm.model.HOME_QPOS
    mujoco.mj_forward(m, d)
    full = np.zeros((3, 3))
    mujoco.mj_fullM(m, d, full)
    j = np.diag(full) / m.actuator_gear[:, 0] ** 2 / m.actuator_ctrlrange[:, 1]
    np.testing.assert_allclose(J_NOMINAL, j, rtol=5e-3)


def test_batch_mixes_tachometer_and_filtered_velocity():
    """Simulations of one batch may read velocity differently (a per-simulation law
    parameter); each equals its single run."""
    from rimp_arm.engine.runner import load_batch

    over = {"scenario.duration": 0.5}
    batch = run_scenario(
        load_batch(
            "electric_painting_line", over, "mrac_spr", {"controller.tachometer": [False, True]}
        )
    )
    for i, tacho in enumerate((False, True)):
        one = run_scenario(
            load_for_run(
                "electric_painting_line", {**over, "controller.tachometer": tacho}, "mrac_spr"
            )
        )
        np.testing.assert_array_equal(batch.psi[i], one.psi[0])
