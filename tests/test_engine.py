"""The engine: decentralisation, determinism, event timing, scenario validation, IK, and
the adaptive law against fixed gains under the paper's -20% pressure drop."""

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import rimp_arm
from rimp_arm.config import scenario as scenario_mod
from rimp_arm.config.scenario import ScenarioError
from rimp_arm.controllers import REGISTRY
from rimp_arm.engine.runner import Sink, SinkBase, load_for_run, quantise, run_scenario
from rimp_arm.reference import ArmGeometry, UnreachableError
from rimp_arm.sim import PlantParams, Simulator, steps_per_period

LSB = 2 * np.pi / 4096


# --- controllers -------------------------------------------------------------------------


DECENTRALISED = [n for n, c in REGISTRY.items() if not c.needs_model]


@pytest.mark.parametrize("name", DECENTRALISED)
def test_decentralised(name):
    """Perturbing joint 1's measurement (encoder and tachometer) and reference leaves joints
    0 and 2's outputs unchanged, over 6 intervals (internal state included), and does reach
    joint 1: the check a user's law file must pass too (`config.laws`, whose negative
    controls, a coupled and a deaf law, are in tests/test_file_law.py)."""
    from rimp_arm.config.laws import decentralisation_problem

    assert decentralisation_problem(REGISTRY[name]) == ""


def test_law_24_hand_computed():
    """(24): u = K_p [r(t+dt) - psi(t)] / dt, constant over the interval."""
    c = REGISTRY["fixed_p"](0.05, 3, LSB, kp=[0.8, 1.0, 0.5])
    c.reset(1)
    psi = np.array([[0.10, 0.20, -0.30]])
    ref = np.stack([psi, psi + np.array([[0.005, -0.01, 0.002]])], axis=-1)
    u = c.step(psi, ref, 50)
    expected = np.array([0.8 * 0.005, 1.0 * -0.01, 0.5 * 0.002]) / 0.05
    assert u.shape == (1, 50, 3)
    np.testing.assert_allclose(u[0], np.tile(expected, (50, 1)))


def test_law_23_multiplicative_step_and_sign():
    """(23): K_p(t+dt) = K_p (1 + gamma sgn eps), direction-aware by default (sgn eps sgn d),
    literal sgn eps with literal_sign; |eps| below half a count leaves K_p unchanged."""
    g = 0.1
    for literal in (False, True):
        c = REGISTRY["sampled_proportional"](0.05, 3, LSB, kp=1.0, gamma=g, literal_sign=literal)
        c.reset(1)
        psi = np.zeros((1, 3))
        # interval 1: commanded displacements +10, -10, +10 LSB
        d = np.array([[10, -10, 10]]) * LSB
        c.step(psi, np.stack([psi, psi + d], axis=-1), 50)
        # at t+dt: joints 0 and 1 fell short by 3 LSB, joint 2 is 0.3 LSB off
        psi1 = d - np.array([[3, -3, 0.3]]) * LSB
        r1 = d  # r(t+dt) of the first interval is r(t) now
        c.step(psi1, np.stack([r1, r1], axis=-1), 50)
        kp = c.state()["kp"][0]
        if literal:  # eps = +3, -3 LSB: the printed law lowers joint 1's gain
            np.testing.assert_allclose(kp, [1 + g, 1 - g, 1.0])
        else:  # both joints lagged in their direction of motion: both gains rise
            np.testing.assert_allclose(kp, [1 + g, 1 + g, 1.0])


def test_classical_p_hand_computed():
    c = REGISTRY["classical_p"](0.05, 3, LSB, k=[10.0, 20.0, 30.0])
    c.reset(1)
    psi = np.array([[0.0, 0.01, -0.01]])
    ref = np.array([[0.02, 0.01, 0.0]])[..., None]
    u = c.step(psi, ref, 5)
    np.testing.assert_allclose(u[0, 0], [0.2, 0.0, 0.3])


# --- simulator -----------------------------------------------------------------------------


def test_period_must_be_whole_steps():
    assert steps_per_period(0.05, 0.001) == 50
    with pytest.raises(ValueError, match="whole number of physics steps"):
        steps_per_period(0.0505, 0.001)


class _Recorder(SinkBase):
    def __init__(self):
        self.events, self.eq = [], []

    def start(self, run):
        self.sim = run.sim

    def physics(self, step0, records, control):
        self.eq.append((step0, records["qpos"].shape[1], int(self.sim.weld_active()[0])))

    def event(self, step, ev):
        self.events.append((step, ev["type"]))


def _variant(tmp_path, name, duration, event_t, controller=None):
    """A bundled scenario with another duration and its event at event_t (s)."""
    text = scenario_mod.bundled()[name].read_text()
    text = text.replace("duration = 12.0", f"duration = {duration}")
    text = text.replace("t = 5.0", f"t = {event_t}")
    path = tmp_path / f"{name}_{event_t}.toml"
    path.write_text(text)
    return load_for_run(str(path), {}, controller)


def test_event_splits_interval_at_its_step(tmp_path):
    """An event at t = 0.437 s happens before physics step 437: the interval [400, 450)
    runs as [400, 437) with the weld on and [437, 450) with it off."""
    scn = _variant(tmp_path, "payload_drop", 0.6, 0.437)
    rec = _Recorder()
    run_scenario(scn, sinks=[rec])
    assert rec.events == [(437, "payload_drop")]
    segs = [(s0, n) for s0, n, _ in rec.eq if 400 <= s0 < 450]
    assert segs == [(400, 37), (437, 13)]
    assert isinstance(rec, Sink)


def test_payload_drop_falls_and_pickup_holds():
    model = rimp_arm.load_model(payload_mass=10.0)
    sim = Simulator(model, nsim=1)
    sim.reset(rimp_arm.model.HOME_QPOS)
    z0 = sim.batch.get_data(0).qpos[model.joint("payload_free").qposadr[0] + 2]
    sim.payload_drop()
    sim.rollout(np.zeros((1, 300, 3)))
    z1 = sim.batch.get_data(0).qpos[model.joint("payload_free").qposadr[0] + 2]
    assert z0 - z1 > 0.2  # fell (0.3 s free fall ~ 0.44 m, or lands on the floor)
    # now far below the gripper: the pick-up is refused and noted, the weld stays off
    assert sim.payload_pickup() == [0]
    assert not sim.weld_active()[0]
    assert "refused" in sim.problems[0][1] and sim.problems[0][0] == 0
    # released and caught again within 40 ms (it fell < 1 cm): gripped where it is
    sim.reset(rimp_arm.model.HOME_QPOS)
    sim.payload_drop()
    sim.rollout(np.zeros((1, 40, 3)))
    assert sim.payload_pickup() == []
    q_before = sim.arm_qpos()
    sim.rollout(np.zeros((1, 50, 3)))
    assert np.all(np.abs(sim.arm_qpos() - q_before) < 0.01)
    assert sim.weld_active()[0] and sim.problems == []


def test_batch_identical_and_per_sim_params():
    """4 identical simulations give identical results; per-simulation supply pressure and
    payload mass take effect (the 0.8 supply simulation moves less at the same current)."""
    model = rimp_arm.load_model()
    sim = Simulator(model, nsim=4, nthread=2)
    sim.reset(rimp_arm.model.HOME_QPOS)
    u = np.zeros((4, 200, 3))
    u[:, :, 1] = 0.4
    rec = sim.rollout(u)
    q = rec["qpos"][:, :, sim.arm_qpos_adr].copy()
    for i in range(1, 4):
        np.testing.assert_array_equal(q[0], q[i])
    params = PlantParams(
        payload_mass=np.array([20.0, 20.0, 40.0, 20.0]),
        drive={"supply_pressure": np.array([14e6, 14e6 * 0.8, 14e6, 14e6])},
    )
    sim.reset(rimp_arm.model.HOME_QPOS, params)  # balanced with each simulation's plant
    assert sim.payload_mass().tolist() == [20.0, 20.0, 40.0, 20.0]
    rec = sim.rollout(u)
    dq = rec["qpos"][:, -1, sim.arm_qpos_adr[1]] - rimp_arm.model.HOME_QPOS[1]
    assert dq[1] < 0.95 * dq[0]
    assert dq[2] < dq[0]  # heavier payload, same current: the shoulder rises slower
    np.testing.assert_array_equal(dq[0], dq[3])


def test_reset_clears_supply_override():
    model = rimp_arm.load_model()
    sim = Simulator(model, nsim=2)
    sim.reset(rimp_arm.model.HOME_QPOS)
    sim.set_drive_param("supply_pressure", 1e6)
    sim.reset(rimp_arm.model.HOME_QPOS)
    np.testing.assert_allclose(sim.drive_param("supply_pressure"), 14e6)


# --- reference paths -----------------------------------------------------------------------


def test_ik_against_mujoco_fk(arm_model):
    geo = ArmGeometry.from_model(arm_model)
    d = mujoco.MjData(arm_model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform([-2, -0.5, -1.4], [2, 0.9, -0.05])
        d.qpos[:3] = q
        mujoco.mj_kinematics(arm_model, d)
        p = d.site("tool").xpos.copy()
        np.testing.assert_allclose(geo.forward(q), p, atol=1e-12)
        np.testing.assert_allclose(geo.inverse(p), q, atol=1e-9)
    with pytest.raises(UnreachableError, match=r"\(3.000, 0.000, 1.000\) m is unreachable"):
        geo.inverse(np.array([3.0, 0.0, 1.0]))


def test_encoder_quantisation():
    q = np.array([0.0, LSB * 0.49, LSB * 0.51, -LSB * 2.6])
    np.testing.assert_allclose(quantise(q, LSB) / LSB, [0, 0, 1, -3])


# --- scenarios -----------------------------------------------------------------------------


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return str(p)


GOOD = """
[scenario]
name = "t"
duration = 1.0
[reference]
type = "joint_spline"
times = [0.0, 1.0]
waypoints = [[0.0, 0.3, -0.9], [0.2, 0.3, -0.9]]
[controller]
name = "fixed_p"
"""


@pytest.mark.parametrize(
    "patch, message",
    [
        (("[scenario]", "[scenario]\ncolour = 1"), r"\[scenario\]\.colour: unknown key; allowed"),
        (("duration = 1.0", 'duration = "long"'), r"\[scenario\]\.duration: must be a number"),
        (("duration = 1.0", "duration = -1.0"), r"duration: must be a number of seconds in"),
        (('name = "fixed_p"', 'name = "fixed_p"\nperiod = 0.0125'), "whole multiple"),
        (('name = "fixed_p"', 'name = "pid"'), r"\[controller\]\.name: must be \"classical_p\""),
        (('name = "fixed_p"', 'name = "fixed_p"\ngamma = 0.1'), r"gamma: unknown parameter"),
        (
            ("[0.2, 0.3, -0.9]]", "[0.2, 0.3, -3.0]]"),
            r"waypoint \d+: \w+ = .* rad is outside its limits",
        ),
    ],
)
def test_bad_scenarios(tmp_path, patch, message):
    path = _write(tmp_path, GOOD.replace(*patch, 1))
    with pytest.raises(ScenarioError, match=message) as exc:
        scn = scenario_mod.load(path)
        run_scenario(scn)  # some problems (reachability) are found when building paths
    assert path in str(exc.value)


def test_unreachable_cartesian_point(tmp_path):
    text = GOOD.replace(
        'type = "joint_spline"\ntimes = [0.0, 1.0]\n'
        "waypoints = [[0.0, 0.3, -0.9], [0.2, 0.3, -0.9]]",
        'type = "cartesian_line"\nstart = [1.6, 0.0, 0.8]\nend = [2.9, 0.0, 0.8]\nspeed = 0.3',
    )
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError, match=r"\[reference\].*unreachable"):
        run_scenario(scenario_mod.load(path))


def test_case_b_needs_enough_preview(tmp_path):
    path = _write(
        tmp_path,
        GOOD.replace("[controller]", "[controller]").replace(
            'type = "joint_spline"', 'type = "joint_spline"\ncase = "B"\npreview = 0'
        ),
    )
    with pytest.raises(ScenarioError, match=r"preview: fixed_p needs 1 preview"):
        scenario_mod.load(path)


def test_cli_bad_file_exit_status_2(tmp_path):
    path = _write(tmp_path, GOOD.replace("[scenario]", "[scenario]\ncolour = 1"))
    p = subprocess.run(
        [sys.executable, "-m", "rimp_arm", "run", path],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert path in p.stderr and "colour" in p.stderr


# --- runs ----------------------------------------------------------------------------------


def test_deterministic_metrics(tmp_path):
    a = rimp_arm.run("painting_line", scenario__duration=2.0)
    b = rimp_arm.run("painting_line", scenario__duration=2.0)
    strip = ("wall_time_s", "real_time_factor", "sim_seconds_per_wall_second")
    ma = {k: v for k, v in a.metrics.items() if k not in strip}
    mb = {k: v for k, v in b.metrics.items() if k not in strip}
    assert json.dumps(ma, sort_keys=True) == json.dumps(mb, sort_keys=True)
    np.testing.assert_array_equal(a.psi, b.psi)


def test_metrics_keys_and_cli_json(tmp_path):
    out = tmp_path / "m.json"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "rimp_arm",
            "run",
            "pressure_drop",
            "--quiet",
            "--metrics",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    m = json.loads(out.read_text())
    for key in (
        "scenario",
        "controller",
        "sim_time_s",
        "wall_time_s",
        "real_time_factor",
        "diverged",
        "tool_path_rms_mm",
        "joints",
        "events",
    ):
        assert key in m
    for j in rimp_arm.JOINTS:
        assert {"rms_error_lsb", "max_abs_error_lsb", "within_1lsb", "rms_error_rad"} <= set(
            m["joints"][j]
        )
    assert m["sim_time_s"] == pytest.approx(12.0)
    assert m["events"][0]["type"] == "supply_pressure"
    assert m["events"][0]["after"]["n"] > 0


def _after_event(result, t0):
    sel = result.t > t0
    return (np.abs(result.err_lsb[:, sel]) <= 1.0).mean(axis=(0, 1))


def test_adaptive_beats_fixed_gain_under_pressure_drop(tmp_path):
    """The paper's claim on a short run, on the waist: after the -20% supply step (t = 1 s)
    and 2 s of adaptation, sampled_proportional keeps >= 95% of sampling instants within
    1 LSB; fixed_p (the same law, nominal gain, no adaptation) does measurably worse. Only
    the waist: its oil column (15-27 Hz) is above the 10 Hz Nyquist rate of the 50 ms
    sampling, while the shoulder-elbow mode of the rated-payload sizing (4-10 Hz) is not,
    and law (24) excites it on those joints whatever its gain (model README, `reproduce`)."""
    res = {}
    for name in ("sampled_proportional", "fixed_p"):
        scn = _variant(tmp_path, "pressure_drop", 8.0, 1.0, name)
        res[name] = run_scenario(scn)
    adaptive = _after_event(res["sampled_proportional"], 3.0)
    fixed = _after_event(res["fixed_p"], 3.0)
    assert adaptive[0] >= 0.95, adaptive
    assert fixed[0] < adaptive[0] - 0.05, (fixed, adaptive)


def test_every_command_helps_with_defaults_and_an_example(capsys):
    """--help of each subcommand ends with one example and shows real defaults (not None,
    False or [])."""
    import pytest as _pytest

    from rimp_arm import cli

    for name in ("run", "list", "view", "reproduce", "identify", "sweep"):
        with _pytest.raises(SystemExit):
            cli.main([name, "--help"])
        text = capsys.readouterr().out
        assert "example:\n  rimp-arm " + name in text, name
        assert "(default: None)" not in text and "(default: [])" not in text, name
    with _pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    text = capsys.readouterr().out
    assert "(default: 64)" in text and "(default: 0)" in text  # --chunk-size, --seed
