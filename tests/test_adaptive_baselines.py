"""The adaptive baselines of controllers/adaptive_baselines.py: the MuJoCo side of
Slotine-Li (the Christoffel form by the polarisation identity, the payload's regressor)
against independent computations, both laws in closed loop on the electric arm, and a
negative control for each."""

import functools

import mujoco
import numpy as np
import pytest

from rimp_arm.config.scenario import ScenarioError
from rimp_arm.controllers import REGISTRY
from rimp_arm.dynamics import ArmDynamics
from rimp_arm.engine.runner import load_for_run, run_scenario
from rimp_arm.model import load_model, rigid_payload_model
from rimp_arm.plants import get_plant

RNG = np.random.default_rng(7)
#: random joint states inside the working ranges (rad, rad/s, rad/s^2)
POINTS = [
    (
        RNG.uniform([-1.5, -0.5, -2.0], [1.5, 1.5, 0.5]),
        RNG.normal(0, 1.0, 3),
        RNG.normal(0, 1.0, 3),
        RNG.normal(0, 3.0, 3),
    )
    for _ in range(4)
]


@functools.cache
def dynamics(payload_mass: float = 2.5) -> ArmDynamics:
    plant = get_plant("electric")
    return ArmDynamics(load_model("electric", payload_mass=2.5), plant, payload_mass)


def full_m(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(model)
    d.qpos[:] = q
    mujoco.mj_forward(model, d)
    out = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, out)
    return out


def christoffel_c(model: mujoco.MjModel, q: np.ndarray, dq: np.ndarray) -> tuple:
    """C(q, q') from central differences of mj_fullM: c_ijk = (dM_ij/dq_k + dM_ik/dq_j -
    dM_jk/dq_i) / 2, C_ij = sum_k c_ijk q'_k; and M' = sum_k dM/dq_k q'_k."""
    eps = 1e-6
    dm = np.stack(
        [(full_m(model, q + eps * e) - full_m(model, q - eps * e)) / (2 * eps) for e in np.eye(3)],
        -1,
    )  # dm[i, j, k] = dM_ij / dq_k
    c = 0.5 * (dm + dm.transpose(0, 2, 1) - dm.transpose(2, 0, 1))
    return c @ dq, dm @ dq


@pytest.mark.parametrize("point", range(len(POINTS)))
def test_polarisation_identity_is_the_christoffel_c(point):
    """C(q, q') v = (h(q' + v) - h(q' - v)) / 4 with h = mj_rne(acc = 0) equals the
    Christoffel C from finite differences of MuJoCo's mass matrix, and M' - 2C is skew."""
    q, dq, v, _ = POINTS[point]
    dyn = dynamics()
    c, mdot = christoffel_c(dyn.model, q, dq)
    got = dyn.coriolis(q, dq, v)
    np.testing.assert_allclose(got, c @ v, rtol=0, atol=1e-7 * (1 + np.abs(c @ v).max()))
    skew = mdot - 2 * c
    assert np.abs(skew + skew.T).max() < 1e-7 * np.abs(skew).max()
    # and the law's form: M a + C(q, q') v + g from two mj_rne passes
    _, _, _, a = POINTS[point]
    d = mujoco.MjData(dyn.model)
    d.qpos[:] = q
    mujoco.mj_forward(dyn.model, d)
    g = np.zeros(3)
    d.qvel[:] = 0
    mujoco.mj_comVel(dyn.model, d)
    mujoco.mj_rne(dyn.model, d, 0, g)
    want = full_m(dyn.model, q) @ a + c @ v + g
    np.testing.assert_allclose(dyn.slotine_li_nominal(q, dq, v, a), want, atol=1e-6)


def test_cinert_map_reproduces_mujoco():
    """T theta is the payload's spatial inertia as mj_comPos computes it, for a payload
    whose centre of mass is off its frame's origin and whose principal axes are rotated."""
    model = rigid_payload_model(4.0)
    p = model.body("payload").id
    model.body_ipos[p] = [0.03, -0.02, 0.05]
    model.body_iquat[p] = np.array([0.9, 0.2, -0.3, 0.1]) / np.linalg.norm([0.9, 0.2, -0.3, 0.1])
    model.body_inertia[p] = [0.004, 0.007, 0.009]
    model.body_sameframe[p] = 0  # the compiler's shortcut for ipos = 0, iquat = 1: off
    dyn = ArmDynamics.__new__(ArmDynamics)  # this model as the nominal one
    base = dynamics()
    dyn.model, dyn.data = model, mujoco.MjData(model)
    dyn.scale, dyn.peak, dyn.dofs, dyn.qadr = base.scale, base.peak, base.dofs, base.qadr
    dyn._regressor_setup()
    for q, dq, v, a in POINTS:
        dyn.slotine_li_nominal(q, dq, v, a)  # leaves the kinematics of q in its data
        got = dyn._cinert_map(dyn._rd) @ dyn.payload_params()
        np.testing.assert_allclose(got, dyn._rd.cinert[p], rtol=0, atol=1e-14)


@pytest.mark.parametrize("mass", [2.5, 4.0])
def test_payload_regressor_is_exact(mass):
    """Y_p theta_true = the full model's inverse dynamics minus the arm's, for the
    rigid_payload_model box of 2.5 kg and 4 kg, to 1e-9 relative: in the Slotine-Li form at
    any (v, a), and at v = q' against mj_inverse of the full model (which adds the rotor
    inertia, friction and constraint forces: removed again here)."""
    arm = dynamics()  # its regressor: the arm without payload
    full = dynamics(mass)
    theta = arm.payload_params(rigid_payload_model(mass))
    assert theta[0] == mass and np.allclose(theta[1:4], 0.0)
    for q, dq, v, a in POINTS:
        tau_arm, y = arm.slotine_li(q, dq, v, a)
        want = full.slotine_li_nominal(q, dq, v, a)
        assert np.abs(tau_arm + y @ theta - want).max() <= 1e-9 * np.abs(want).max()
        # v = q': MuJoCo's own inverse dynamics of the full model
        m, d = full.model, mujoco.MjData(full.model)
        d.qpos[:], d.qvel[:] = q, dq
        mujoco.mj_forward(m, d)
        d.qacc[:] = a
        mujoco.mj_inverse(m, d)
        rigid = d.qfrc_inverse + d.qfrc_passive + d.qfrc_constraint
        tau_arm, y = arm.slotine_li(q, dq, dq, a)
        assert np.abs(tau_arm + y @ theta - rigid).max() <= 1e-9 * np.abs(rigid).max()
        # the payload's part is not negligible: the regressor carries it
        assert np.abs(y @ theta).max() > 0.05 * np.abs(rigid).max()
    # batched calls equal single ones
    qs, dqs, vs, accs = (np.stack(x) for x in zip(*POINTS, strict=True))
    tau_b, y_b = arm.slotine_li(qs[None], dqs[None], vs[None], accs[None])
    tau_1, y_1 = arm.slotine_li(qs[2], dqs[2], vs[2], accs[2])
    np.testing.assert_array_equal(tau_b[0, 2], tau_1)
    np.testing.assert_array_equal(y_b[0, 2], y_1)


def test_slotine_li_on_the_path_with_the_true_payload_is_computed_torque():
    """theta_hat = theta (start_nominal, the rated payload) and zero error: the law's
    command is the nominal model's inverse dynamics at the reference (M q_d'' + C q_d' + g +
    friction), i.e. ArmDynamics.inverse, which computed_torque uses."""
    dyn = dynamics()
    law = REGISTRY["slotine_li"](1e-3, 3, 2 * np.pi / 1024, start_nominal=True)
    law.reset(1)
    law.attach(dyn)
    dt = 1e-3
    r0 = np.array([1.0, 20.0, -45.0])  # psi (rad of the motor shafts)
    rd, rdd = np.array([5.0, -8.0, 6.0]), np.array([30.0, 40.0, -50.0])
    ref = np.stack([r0 + rd * k * dt + 0.5 * rdd * (k * dt) ** 2 for k in range(3)], -1)[None]
    law.observe(rd[None])
    u = law.step(r0[None], ref, 1)[0, 0]
    want = dyn.inverse(r0, rd, rdd)
    assert np.abs(want).max() < 0.9  # not clipped
    np.testing.assert_allclose(u, want, rtol=1e-6, atol=1e-9)


def test_slotine_li_needs_a_torque_driven_arm():
    with pytest.raises(ScenarioError, match="centralised baseline"):
        load_for_run("painting_line", {}, "slotine_li")


# --- closed loop on the electric arm --------------------------------------------------


@functools.cache
def run(scenario: str, law: str, **params):
    over = {f"controller.{k}": list(v) if isinstance(v, tuple) else v for k, v in params.items()}
    return run_scenario(load_for_run(scenario, over, law))


def at(res, t: float) -> int:
    return int(np.searchsorted(res.t, t))


@pytest.mark.slow
def test_slotine_li_pickup_adapts_the_payload():
    """On the pick-up of the 4 kg part: the tool path is far better than pd_gravity's
    (measured 1.2 mm against 49 mm), the mass estimate stays near 0 before the grip (the
    arm is empty), moves to the 4 kg after it; without adaptation (Gamma = 0) the same law
    is clearly worse (measured 17 mm)."""
    sl = run("electric_payload_pickup", "slotine_li")
    pd = run("electric_payload_pickup", "pd_gravity")
    frozen = run("electric_payload_pickup", "slotine_li", gamma_m=0.0, gamma_h=0.0, gamma_i=0.0)
    for r in (sl, pd, frozen):
        assert not r.metrics["diverged"] and not r.metrics["lost_tracking"]
    tool = {k: r.metrics["tool_path_rms_mm"] for k, r in [("sl", sl), ("pd", pd), ("0", frozen)]}
    assert tool["sl"] < 3.0 and tool["sl"] < 0.1 * tool["pd"], tool
    assert tool["0"] > 4.0 * tool["sl"], tool  # the negative control
    mass = sl.internals["mass_hat"][0, :, 0]
    assert REGISTRY["slotine_li"].state_units["mass_hat"] == "kg"
    assert abs(mass[at(sl, 1.99)]) < 0.5  # empty gripper: nothing to adapt to
    assert abs(mass[-1] - 4.0) < 1.0  # after the grip: towards the 4 kg part
    assert mass[at(sl, 3.0)] > 2.0  # within 1 s of the grip
    assert np.all(frozen.internals["mass_hat"] == 0.0)


@pytest.mark.slow
def test_slotine_li_painting_estimates_the_rated_payload():
    """Painting with the rated 2.5 kg gun from theta_hat = 0: tracks well below pd_gravity
    and the mass estimate converges to 2.5 kg (measured 0.66 mm against 39 mm, 2.46 kg)."""
    sl = run("electric_painting_line", "slotine_li")
    pd = run("electric_painting_line", "pd_gravity")
    assert sl.metrics["tool_path_rms_mm"] < 0.1 * pd.metrics["tool_path_rms_mm"]
    mass = sl.internals["mass_hat"][0, :, 0]
    assert abs(mass[-1] - 2.5) < 0.5
    assert np.isfinite(sl.internals["s"]).all()


def _seraji_gains(res) -> np.ndarray:
    from rimp_arm.controllers.adaptive_baselines import SERAJI_GAINS

    return np.stack([res.internals[g][0] for g in SERAJI_GAINS], -1)  # (K, 3, 6)


@pytest.mark.parametrize(
    "scenario, pd_mm", [("electric_payload_pickup", 49.0), ("electric_painting_line", 39.0)]
)
def test_seraji_tracks_with_bounded_gains(scenario, pd_mm):
    """Seraji's decentralised law tracks within a few mm (measured 1.2 and 1.1 mm, against
    pd_gravity's 49 and 39 mm) and its gains stay bounded: k_p, k_v within 3 x their
    initial values (they only grow with the integral of rho e), |f| within the peak
    command's reach, every feedforward gain well below 10 x J_nominal."""
    res = run(scenario, "seraji")
    m = res.metrics
    assert not m["diverged"] and not m["lost_tracking"]
    assert m["tool_path_rms_mm"] < 3.0 and m["tool_path_rms_mm"] < 0.1 * pd_mm
    g = _seraji_gains(res)
    assert np.isfinite(g).all()
    cls = REGISTRY["seraji"]
    kp0, kv0 = np.array(cls.params["kp"].default), np.array(cls.params["kv"].default)
    assert np.all(g[..., 1] > 0) and np.all(g[..., 1] < 3 * kp0)
    assert np.all(g[..., 2] > 0) and np.all(g[..., 2] < 3 * kv0)
    assert np.abs(g[..., 0]).max() < 2.0
    from rimp_arm.controllers.mrac import J_NOMINAL

    assert np.abs(g[..., 5]).max() < 10 * max(J_NOMINAL)


def test_seraji_flipped_adaptation_fails():
    """The negative control: every adaptation gain with the wrong sign loses the path."""
    cls = REGISTRY["seraji"]
    flipped = {
        k: tuple(-x for x in p.default)
        for k, p in cls.params.items()
        if k.endswith(("_int", "_prop"))
    }
    res = run("electric_payload_pickup", "seraji", **flipped)
    good = run("electric_payload_pickup", "seraji")
    m = res.metrics
    worse = [m["joints"][j]["rms_error_rad"] for j in ("waist", "shoulder", "elbow")]
    ok = [good.metrics["joints"][j]["rms_error_rad"] for j in ("waist", "shoulder", "elbow")]
    assert m["lost_tracking"] or m["diverged"] or max(worse) > 10 * max(ok)
    assert max(worse) > 10 * max(ok)


def test_seraji_hand_computed_step():
    """One step of the law against its equations: u = f + k_p e + k_v e' + k_c r + k_b r'
    + k_a r'' with each gain g(0) + mu_2 rho phi_g (the integral parts start at g(0))."""
    p = dict(wp=2.0, wv=0.1, f0=0.05, kp=0.3, kv=0.02, kc0=0.001, kb0=0.002, ka0=0.0005)
    mu2 = dict(f_prop=0.1, kp_prop=0.2, kv_prop=0.3, kc_prop=0.04, kb_prop=0.05, ka_prop=0.006)
    law = REGISTRY["seraji"](1e-3, 3, 1e-3, **p, **mu2)
    law.reset(1)
    dt = 1e-3
    r = np.array([0.2, -0.1, 0.3])
    rd, rdd = np.array([1.0, 2.0, -1.0]), np.array([10.0, -5.0, 3.0])
    ref = np.stack([r + rd * k * dt + 0.5 * rdd * (k * dt) ** 2 for k in range(3)], -1)[None]
    psi, v = np.array([0.19, -0.12, 0.33]), np.array([0.8, 2.5, -1.5])
    law.observe(v[None])
    u = law.step(psi[None], ref, 1)[0, 0]
    e, ed = r - psi, rd - v
    rho = 2.0 * e + 0.1 * ed
    phi = [np.ones(3), e, ed, r, rd, rdd]
    g0 = [0.05, 0.3, 0.02, 0.001, 0.002, 0.0005]
    m2 = [0.1, 0.2, 0.3, 0.04, 0.05, 0.006]
    want = sum((g + m * rho * f) * f for g, m, f in zip(g0, m2, phi, strict=True))
    assert np.abs(want).max() < 1.0  # not clipped
    np.testing.assert_allclose(u, want, rtol=1e-9, atol=1e-12)
    assert set(law.state()) == set(law.state_units)
