"""The runner's pieces: the continuous-time controller base against python-control, the
fast rollout path against mujoco.batch's own, the event schedule, `--set events.N.key`,
the reference and event registries, and the seed."""

import control
import numpy as np
import pytest

import rimp_arm
from rimp_arm.config.scenario import SCHEMA, ScenarioError
from rimp_arm.controllers import REGISTRY
from rimp_arm.engine.runner import EventSchedule, load_for_run
from rimp_arm.plants import get_plant
from rimp_arm.reference import REFERENCE_TYPES
from rimp_arm.sim import Simulator

LSB = 2 * np.pi / 4096
H = 0.001


def _drive(ctrl, psi_seq, ref_seq, nstep=1):
    ctrl.reset(1)
    out = [
        ctrl.step(psi[None], ref[None], nstep)[0] for psi, ref in zip(psi_seq, ref_seq, strict=True)
    ]
    return np.concatenate(out)


def test_continuous_base_is_python_controls_euler_map():
    """analog_pd (law (6), velocity by a first-order filter) on the ContinuousController
    base equals python-control's discrete-time nlsys x[k+1] = x + h f(x, u), y = g(x, u)
    driven by the same encoder readings, to rounding."""
    kp, kv, tf = np.array([5.0, 7.0, 6.0]), np.array([0.3, 0.2, 0.1]), 0.01
    c = REGISTRY["analog_pd"](H, 3, LSB, kp=kp, kv=kv, t_filter=tf)
    n = 400
    t = np.arange(n) * H
    psi = np.stack([0.2 * np.sin(2 * np.pi * f * t) for f in (1.0, 2.0, 3.0)], axis=1)
    ref = np.stack([0.21 * np.sin(2 * np.pi * f * t) for f in (1.0, 2.0, 3.0)], axis=1)
    u = _drive(c, psi, ref[..., None])

    def upd(t, x, inp, params):
        return x + H * (inp[:3] - x) / tf

    def out(t, x, inp, params):
        return kp * (inp[3:] - inp[:3]) - kv * (inp[:3] - x) / tf

    sys = control.nlsys(upd, out, states=3, inputs=6, outputs=3, dt=H)
    resp = control.input_output_response(sys, t, np.concatenate([psi, ref], axis=1).T, X0=psi[0])
    np.testing.assert_allclose(u, resp.outputs.T, rtol=1e-12, atol=1e-12)


def test_continuous_base_converges_to_the_continuous_law():
    """The stated rule is first-order Euler: over intervals of 8 ms with psi held, the
    filter state against the exact zero-order-hold solution x(t + T) = psi + (x - psi)
    exp(-T/T_f) (by hand) has an error that halves when the sub-steps double."""
    tf, period = 0.02, 0.008
    w = 2 * np.pi * 2.0
    times = np.arange(0, 0.4, period)
    psi = 0.1 * (1 - np.cos(w * times))
    exact = np.empty_like(times)
    x = psi[0]
    for k, p in enumerate(psi):
        x = p + (x - p) * np.exp(-period / tf)
        exact[k] = x
    errs = []
    for nsub in (4, 8, 16):
        c = REGISTRY["analog_pd"](period, 1, LSB, kp=1.0, kv=1.0, t_filter=tf)
        c.reset(1)
        got = []
        for p in psi:
            c.step(np.array([[p]]), np.array([[[p]]]), nsub)
            got.append(c.x[0, 0, 0])
        errs.append(np.max(np.abs(np.array(got) - exact)))
    assert 1.8 < errs[0] / errs[1] < 2.2 and 1.8 < errs[1] / errs[2] < 2.2, errs


def test_fast_rollout_equals_batch_rollout():
    """The engine's direct call of the Batch core gives the records of Batch.rollout."""
    model = rimp_arm.load_model()
    u = np.random.default_rng(3).uniform(-0.3, 0.3, (2, 60, model.nu))
    out = []
    for fast in (True, False):
        sim = Simulator(model, nsim=2)
        assert sim.fast_rollout  # the pinned MuJoCo has the core this path calls
        sim.fast_rollout = fast
        sim.reset(rimp_arm.model.HOME_QPOS)
        out.append({k: v.copy() for k, v in sim.rollout(np.ascontiguousarray(u)).items()})
    for key in out[0]:
        np.testing.assert_array_equal(out[0][key], out[1][key])


def test_event_schedule_cuts_intervals_per_simulation():
    a = load_for_run("combined_fault", {}, None)
    b = load_for_run("combined_fault", {"events.0.t": 4.437}, None)
    sched = EventSchedule([a, b], H)
    assert sched.pieces(4400, 50) == [(0, 37), (37, 50)]
    ((ev, ids),) = sched.at[4437]
    assert ev["type"] == "payload_drop" and list(ids) == [1]
    assert sorted(map(int, sched.at[4000][0][1])) == [0]
    groups = sched.at[7000]  # the supply step, the same for both: one group
    assert len(groups) == 1 and list(groups[0][1]) == [0, 1]
    assert sched.pieces(4450, 50) == [(0, 50)]


def test_set_event_key_and_errors():
    scn = load_for_run("combined_fault", {"events.1.scale": 0.7, "events.0.t": 3.0}, None)
    assert [e["t"] for e in scn["events"]] == [3.0, 7.0]
    assert scn["events"][1]["scale"] == 0.7
    with pytest.raises(ScenarioError, match=r"events.5.t: N must be the index.*indices 0..1"):
        load_for_run("combined_fault", {"events.5.t": 1.0}, None)
    with pytest.raises(ScenarioError, match=r"events.0.scale: unknown key of type"):
        load_for_run("combined_fault", {"events.0.scale": 0.7}, None)
    with pytest.raises(ScenarioError, match=r'events.0.type: must be "payload_drop"'):
        load_for_run("combined_fault", {"events.0.type": "earthquake"}, None)


def test_registries_are_what_validation_reads():
    """The scenario schema's allowed values come from the registries."""
    plant = get_plant("hydraulic")
    for kind in ("payload_drop", "payload_pickup", "supply_pressure"):
        assert kind in plant.events
    for name in REFERENCE_TYPES:
        assert SCHEMA["reference"]["type"].check(name)
    assert not SCHEMA["reference"]["type"].check("spiral")
    assert set(plant.events["supply_pressure"].keys) == {"scale"}


def test_seed_drives_identification():
    from rimp_arm.studies.reproduce import identify

    a = identify(duration=2.0).summary()  # the scenario's seed, 0
    b = identify(duration=2.0, seed=0).summary()
    c = identify(duration=2.0, seed=7).summary()
    assert a == b
    assert a != c


def test_failing_output_keeps_the_result():
    """A sink that fails to close: with keep_partial (the CLI) the metrics come back with the
    failure in `problems`; without it the failure is raised (after every sink closed)."""
    from rimp_arm.engine.runner import SinkBase, run_scenario

    class Broken(SinkBase):
        def close(self):
            raise OSError("disk full")

    scn = load_for_run("painting_line", {"scenario.duration": 0.5}, None)
    res = run_scenario(scn, [Broken()], keep_partial=True)
    assert any("disk full" in p for p in res.metrics["problems"])
    assert res.metrics["joints"]["waist"]["rms_error_lsb"] >= 0
    with pytest.raises(OSError, match="disk full"):
        run_scenario(scn, [Broken()])


def test_supply_pressure_setters_refuse_bad_values():
    model = rimp_arm.load_model()
    data = __import__("mujoco").MjData(model)
    for bad in (float("nan"), -5.0, 0.0, 1e12):
        with pytest.raises(ValueError, match="supply pressure"):
            rimp_arm.set_supply_pressure(model, data, bad)
        sim = Simulator(model)
        with pytest.raises(ValueError, match="supply pressure"):
            sim.set_drive_param("supply_pressure", bad)
    rimp_arm.set_supply_pressure(model, data, 0.8 * 14e6)  # control: a real value is taken
    assert data.plugin_state[rimp_arm.supply_pressure_adr(model)][0] == 0.8 * 14e6


def test_grid_signal_equals_the_whole_grid():
    """The reference computed a window at a time gives the values of the whole grid, bit
    for bit, for the reads the loop makes (ahead by a few intervals, behind by a block)."""
    from rimp_arm.engine.runner import GridSignal, build_reference
    from rimp_arm.reference import ArmGeometry

    scn = load_for_run("arc_welding_circle", {}, None)
    ref = build_reference(scn, ArmGeometry.from_model(rimp_arm.load_model()))
    n = 50_000
    full = ref(np.arange(n) * H)
    grid = GridSignal(ref, H, n)
    for s in range(0, n - 200, 997):
        np.testing.assert_array_equal(grid[s + np.arange(3) * 50], full[s + np.arange(3) * 50])
        np.testing.assert_array_equal(grid[max(0, s - 900) : s + 1], full[max(0, s - 900) : s + 1])
    assert len(grid.values) <= grid.window + grid.back  # never the whole run


def test_big_batches_roll_out_in_bounded_chunks():
    """An interval of a large batch is stepped in several rollout calls (Ctrl-C is seen
    between them) with the same results as in one."""
    from rimp_arm.engine.runner import Episode

    scn = load_for_run("painting_line", {"scenario.duration": 0.3, "scenario.nsim": 2}, None)
    results = []
    for max_steps in (1000, 7):
        ep = Episode([scn] * 2)
        ep.max_steps = max_steps
        calls = []
        inner = ep.sim.rollout

        def counted(u, inner=inner, calls=calls):
            calls.append(u.shape[1])
            return inner(u)

        ep.sim.rollout = counted
        ep.start()
        ctrl = ep.ctx.controller
        while not ep.done:
            r = ep.reference()
            ep.advance(ctrl.step(ep.psi, r, ep.n), ctrl.state(), r)
        results.append(ep.finish().psi)
        assert max(calls) <= max_steps
    np.testing.assert_array_equal(results[0], results[1])
