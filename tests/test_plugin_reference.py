"""The `rimp.servo_valve` plugin against an independent continuous-time reference.

Rig: one slide joint with a huge armature (1e13 kg, so the plugin's force changes qvel by
< 1e-11 m/s per step) whose motion is prescribed: before each mj_step, qpos = y(t_k) and
qvel = v(t_k + h/2) of y(t) = Y0 + AMP sin(2 pi FREQ t). The plugin actuator (shoulder-like
cylinder, leakage on) gets a seeded, piecewise-constant random valve command.

Reference: the same continuous equations (spool lag, regularised orifices of a critical-centre
valve, chamber compressibility with y-dependent barrel volumes in parallel with hose volumes at
their own modulus, cross-piston leakage, viscous seal friction in the force), written here
from the equations, not from the plugin source, integrated with scipy's Radau (rtol 1e-9,
atol 1 Pa) over the continuous y(t), v(t), piecewise between command changes so that the
zero-order hold is exact. The pressure clamps [tank, relief] are not modelled: the rig is
designed so they are never reached and the test asserts it.

Tolerances (at every physics step, all 1000 of them):
  * p_A, p_B: |plugin - reference| <= 1% of the supply pressure (0.01 * 14 MPa = 140 kPa);
  * force p_A A_A - p_B A_B: |plugin - reference| <= 1% of max_t |reference force|;
  * spool: |plugin - reference| <= 1e-6 (normalised spool travel).

Why the motion is small (AMP = 0.3 mm, |v| <= 1.3 mm/s): whenever the random command opens
the valve against the motion (e.g. x < 0 while v > 0), the expanding chamber is connected to
tank and only the leakage (about 1e-12 m^3/(s Pa) x 14 MPa = 1.4e-5 m^3/s) can fill it; a
piston flow A v larger than that cavitates the chamber onto the tank clamp. A faster motion
(e.g. 0.1 sin(2 pi 0.7 t)) drives both pressures onto the clamps within tens of ms. Y0 = 0.1 m
puts the piston off mid-stroke so that V_A and V_B differ strongly (1.7e-3 vs 5.4e-4 m^3).
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rimp_arm

H = 0.001  # physics timestep (s)
NSTEP = 1000  # 1 s
Y0 = 0.1  # m, mean piston position relative to mid-stroke
AMP = 3e-4  # m
FREQ = 0.7  # Hz
OMEGA = 2 * np.pi * FREQ

# shoulder-like cylinder (80/45 mm, 0.47 m stroke), every key explicit
CFG = {
    "supply_pressure": 14e6,
    "tank_pressure": 0.0,
    "relief_pressure": 16.1e6,
    "rated_flow": 40.0 / 60000.0,
    "rated_pressure_drop": 3.5e6,
    "spool_bandwidth": 120.0,
    "laminar_pressure": 1e5,
    "area_a": 5.0265e-3,
    "area_b": 3.4361e-3,
    "stroke": 0.47,
    "length_min": -0.235,  # slide joint at 0 = mid-stroke
    "dead_volume_a": 5e-5,
    "dead_volume_b": 5e-5,
    "bulk_modulus": 1.2e9,
    "leakage": 1e-12,
    "overlap": 0.03,
    "null_leakage": 1e-12,
    "hose_volume_a": 3e-5,
    "hose_volume_b": 2e-5,
    "hose_bulk_modulus": 0.4e9,
    "seal_damping": 5e6,
    "substeps": 8,
}
# initial act: spool centred, both chambers at half supply
ACT0 = np.array([0.0, 7e6, 7e6])

P_TOL = 0.01 * CFG["supply_pressure"]
F_TOL_REL = 0.01
X_TOL = 1e-6


def y_of(t):
    return Y0 + AMP * np.sin(OMEGA * t)


def v_of(t):
    return AMP * OMEGA * np.cos(OMEGA * t)


def rig_xml(cfg: dict) -> str:
    config = "\n        ".join(
        f'<config key="{k}" value="{v if isinstance(v, str) else repr(v)}"/>'
        for k, v in cfg.items()
    )
    return f"""
<mujoco model="servo_valve_rig">
  <option timestep="{H}" gravity="0 0 0"/>
  <extension>
    <plugin plugin="rimp.servo_valve"/>
  </extension>
  <worldbody>
    <body name="piston">
      <joint name="rod" type="slide" axis="1 0 0" armature="1e13"/>
      <geom type="sphere" size="0.05" mass="1"/>
    </body>
  </worldbody>
  <actuator>
    <plugin name="valve" plugin="rimp.servo_valve" joint="rod" actdim="3"
            ctrlrange="-1 1" ctrllimited="true">
        {config}
    </plugin>
  </actuator>
</mujoco>
"""


def compile_rig(**overrides) -> mujoco.MjModel:
    rimp_arm.load_plugin()
    cfg = dict(CFG)
    for key, value in overrides.items():
        if value is None:
            cfg.pop(key, None)
        else:
            cfg[key] = value
    return mujoco.MjModel.from_xml_string(rig_xml(cfg))


def command_sequence(seed: int = 20240613) -> np.ndarray:
    """ctrl[k] held over step k: random levels in [-1, 1] held 20-50 ms, with a few forced
    levels at and near 0 and at +-1."""
    rng = np.random.default_rng(seed)
    holds = []
    while sum(holds) < NSTEP:
        holds.append(int(rng.integers(20, 51)))
    levels = rng.uniform(-1.0, 1.0, len(holds))
    forced = {2: 1.0, 5: 0.02, 6: -1.0, 9: 0.0, 13: -0.015, 17: 1.0, 21: -0.05, 24: -1.0}
    for i, level in forced.items():
        levels[i] = level
    u = np.repeat(levels, holds)[:NSTEP]
    assert np.all(np.abs(u) <= 1.0)
    return u


def run_plugin(model: mujoco.MjModel, u: np.ndarray):
    """Returns act after each step (NSTEP, 3), the actuator force MuJoCo applied during each
    step (NSTEP,), and max |qvel after step - prescribed qvel|."""
    data = mujoco.MjData(model)
    data.act[:] = ACT0
    act = np.empty((NSTEP, 3))
    force = np.empty(NSTEP)
    dqvel = 0.0
    for k in range(NSTEP):
        t = k * H
        vk = v_of(t + 0.5 * H)
        data.qpos[0] = y_of(t)
        data.qvel[0] = vk
        data.ctrl[0] = u[k]
        mujoco.mj_step(model, data)
        dqvel = max(dqvel, abs(data.qvel[0] - vk))
        act[k] = data.act
        # computed in this step's mj_forward from the act at the start of the step
        force[k] = data.actuator_force[0]
    return act, force, dqvel


class ContinuousValve:
    """Independent implementation of the continuous equations (state x, p_A, p_B)."""

    def __init__(self, cfg: dict, y=y_of, v=v_of):
        self.y, self.v = y, v  # prescribed actuator length (m) and velocity (m/s) of t
        self.ps = cfg["supply_pressure"]
        self.pt = cfg["tank_pressure"]
        self.lam2 = cfg["laminar_pressure"] ** 2
        self.k = cfg["rated_flow"] / np.sqrt(cfg["rated_pressure_drop"])
        self.tau = 1.0 / (2.0 * np.pi * cfg["spool_bandwidth"])
        self.aa, self.ab = cfg["area_a"], cfg["area_b"]
        self.stroke, self.lmin = cfg["stroke"], cfg["length_min"]
        self.v0a, self.v0b = cfg["dead_volume_a"], cfg["dead_volume_b"]
        self.beta, self.ci = cfg["bulk_modulus"], cfg["leakage"]
        self.lap = cfg.get("overlap", 0.0)
        self.cl = 0.5 * cfg.get("null_leakage", 0.0)  # laminar coefficient of one land
        self.vha, self.vhb = cfg.get("hose_volume_a", 0.0), cfg.get("hose_volume_b", 0.0)
        self.beta_h = cfg.get("hose_bulk_modulus", 1.0)
        self.b_seal = cfg.get("seal_damping", 0.0)

    def stiffness(self, t):
        """dp/dV of chambers A and B (Pa/m^3): barrel oil and hose oil, compliances adding."""
        va, vb = self.volumes(t)
        return (
            1.0 / (va / self.beta + self.vha / self.beta_h),
            1.0 / (vb / self.beta + self.vhb / self.beta_h),
        )

    def q(self, dp):
        """Regularised orifice: dp / (dp^2 + p_lam^2)^(1/4)."""
        return dp / np.sqrt(np.sqrt(dp * dp + self.lam2))

    def dq(self, dp):
        """Its derivative, (dp^2/2 + p_lam^2) / (dp^2 + p_lam^2)^(5/4)."""
        s = dp * dp + self.lam2
        return (0.5 * dp * dp + self.lam2) / (s * np.sqrt(np.sqrt(s)))

    def volumes(self, t):
        travel = min(max(self.y(t) - self.lmin, 0.0), self.stroke)
        return self.v0a + self.aa * travel, self.v0b + self.ab * (self.stroke - travel)

    def opening(self, z):
        """Metering opening of a land at spool coordinate z: past the overlap, 1 at z = 1."""
        return max(z - self.lap, 0.0) / (1.0 - self.lap)

    def flows(self, x, pa, pb):
        """Flows into A and B. x > 0 opens P->A and B->T; x < 0 opens A->T and P->B (each
        past the overlap); every land leaks laminar flow cl * dp."""
        k, ps, pt, cl = self.k, self.ps, self.pt, self.cl
        op, on = self.opening(x), self.opening(-x)
        qa = k * (op * self.q(ps - pa) - on * self.q(pa - pt)) + cl * ((ps - pa) - (pa - pt))
        qb = k * (on * self.q(ps - pb) - op * self.q(pb - pt)) + cl * ((ps - pb) - (pb - pt))
        return qa, qb

    def rhs(self, t, s, u):
        x, pa, pb = s
        qa, qb = self.flows(x, pa, pb)
        ga, gb = self.stiffness(t)
        v = self.v(t)
        leak = self.ci * (pa - pb)  # A -> B across the piston
        return np.array(
            [
                (u - x) / self.tau,
                ga * (qa - self.aa * v - leak),
                gb * (qb + self.ab * v + leak),
            ]
        )

    def jac(self, t, s, u):
        x, pa, pb = s
        k, ps, pt, cl = self.k, self.ps, self.pt, self.cl
        ga, gb = self.stiffness(t)
        op, on = self.opening(x), self.opening(-x)
        dop = 1.0 / (1.0 - self.lap) if x > self.lap else 0.0  # d op / dx
        don = -1.0 / (1.0 - self.lap) if -x > self.lap else 0.0  # d on / dx
        dqa_dx = k * (dop * self.q(ps - pa) - don * self.q(pa - pt))
        dqb_dx = k * (don * self.q(ps - pb) - dop * self.q(pb - pt))
        dqa_dpa = -k * (op * self.dq(ps - pa) + on * self.dq(pa - pt)) - 2.0 * cl
        dqb_dpb = -k * (on * self.dq(ps - pb) + op * self.dq(pb - pt)) - 2.0 * cl
        return np.array(
            [
                [-1.0 / self.tau, 0.0, 0.0],
                [ga * dqa_dx, ga * (dqa_dpa - self.ci), ga * self.ci],
                [gb * dqb_dx, gb * self.ci, gb * (dqb_dpb - self.ci)],
            ]
        )

    def force(self, s, v=0.0):
        """Actuator force (N) at states s and actuator velocity v (m/s): seal friction too."""
        return s[..., 1] * self.aa - s[..., 2] * self.ab - self.b_seal * v


def reference_solution(
    u: np.ndarray,
    valve: ContinuousValve | None = None,
    *,
    nstep: int = NSTEP,
    method: str = "Radau",
    rtol: float = 1e-9,
    atol_pa: float = 1.0,
) -> np.ndarray:
    """States at t_0 .. t_nstep, shape (nstep + 1, 3): solve_ivp piecewise over the intervals
    of constant command, sampled at the physics steps."""
    valve = ContinuousValve(CFG) if valve is None else valve
    out = np.empty((nstep + 1, 3))
    out[0] = ACT0
    s = ACT0.copy()
    k = 0
    while k < nstep:
        j = k
        while j < nstep and u[j] == u[k]:
            j += 1
        t_eval = np.arange(k, j + 1) * H
        sol = solve_ivp(
            valve.rhs,
            (t_eval[0], t_eval[-1]),
            s,
            method=method,
            t_eval=t_eval,
            rtol=rtol,
            atol=[1e-12 * atol_pa, atol_pa, atol_pa],
            jac=valve.jac,
            args=(float(u[k]),),
        )
        assert sol.success, sol.message
        out[k + 1 : j + 1] = sol.y[:, 1:].T
        s = sol.y[:, -1].copy()
        k = j
    return out


@pytest.fixture(scope="module")
def commands() -> np.ndarray:
    return command_sequence()


@pytest.fixture(scope="module")
def reference(commands) -> np.ndarray:
    return reference_solution(commands)


def errors(act, force, ref, valve=None):
    """Max errors: spool (abs), p_A and p_B (/ supply), force (/ max |reference force|). The
    force MuJoCo applies over step k is computed at the step's start state and the qvel the
    rig set, v(t_k + h/2)."""
    valve = ContinuousValve(CFG) if valve is None else valve
    f_ref = valve.force(ref[:-1], v_of((np.arange(NSTEP) + 0.5) * H))
    return {
        "spool": np.max(np.abs(act[:, 0] - ref[1:, 0])),
        "p_A": np.max(np.abs(act[:, 1] - ref[1:, 1])) / CFG["supply_pressure"],
        "p_B": np.max(np.abs(act[:, 2] - ref[1:, 2])) / CFG["supply_pressure"],
        "force": np.max(np.abs(force - f_ref)) / np.max(np.abs(f_ref)),
    }


def test_reference_is_sound(commands, reference):
    """The reference never reaches the clamps and excites the whole valve, and its ODE
    solution agrees with a 100x tighter BDF re-solve of the first 250 ms to 10 Pa (its error is
    negligible against the 140 kPa tolerance; over the full second it is < 0.5 Pa)."""
    tight = reference_solution(commands, nstep=250, method="BDF", rtol=1e-11, atol_pa=1e-3)
    assert np.max(np.abs(tight[:, 1:] - reference[:251, 1:])) < 10.0
    assert np.max(np.abs(tight[:, 0] - reference[:251, 0])) < 1e-8
    p = reference[:, 1:]
    assert p.min() > CFG["tank_pressure"] + 1e3, p.min()
    assert p.max() < CFG["relief_pressure"] - 1e5, p.max()
    # the test excites the whole valve: both lands, full opening, and nearly closed
    assert reference[:, 0].max() > 0.95 and reference[:, 0].min() < -0.95
    assert np.any(np.abs(reference[200:, 0]) < 0.05)
    # pressures swing over most of the supply range
    assert p.max() - p.min() > 0.8 * CFG["supply_pressure"]


def test_plugin_matches_reference(commands, reference):
    model = compile_rig()
    act, force, dqvel = run_plugin(model, commands)
    # the rig is kinematic: the plugin's force does not move the joint measurably
    assert dqvel < 1e-9, dqvel
    # the plugin never clamped either (strictly inside [tank, relief])
    assert act[:, 1:].min() > CFG["tank_pressure"] and act[:, 1:].max() < CFG["relief_pressure"]
    err = errors(act, force, reference)
    assert err["spool"] <= X_TOL, err
    assert err["p_A"] <= 0.01, err
    assert err["p_B"] <= 0.01, err
    assert err["force"] <= F_TOL_REL, err


@pytest.mark.parametrize(
    "variant",
    [
        "no_motion",
        "no_leakage",
        "piston_at_mid_stroke",
        "zero_lap",
        "no_null_leakage",
        "no_hose",
        "hose_at_barrel_modulus",
        "no_seal_friction",
    ],
)
@pytest.mark.slow
def test_comparison_detects_missing_terms(commands, variant):
    """Control: a reference without the piston flow, without the cross-piston leakage, with
    the chamber volumes of another piston position, without the spool overlap, without the
    valve's null leakage, without the hose volumes, with the hose oil as stiff as the
    barrel's, or without the seal friction disagrees with the plugin beyond 1%, so the small
    prescribed motion, both leakages, the null region, the hose compliance and the seal
    friction are really exercised by the test above."""
    seal_only = False
    if variant == "no_motion":
        valve = ContinuousValve(CFG, v=lambda t: 0.0)
    elif variant == "no_leakage":
        valve = ContinuousValve({**CFG, "leakage": 0.0})
    elif variant == "zero_lap":
        valve = ContinuousValve({**CFG, "overlap": 0.0})
    elif variant == "no_null_leakage":
        valve = ContinuousValve({**CFG, "null_leakage": 0.0})
    elif variant == "no_hose":
        valve = ContinuousValve({**CFG, "hose_volume_a": 0.0, "hose_volume_b": 0.0})
    elif variant == "hose_at_barrel_modulus":
        valve = ContinuousValve({**CFG, "hose_bulk_modulus": CFG["bulk_modulus"]})
    elif variant == "no_seal_friction":
        valve, seal_only = ContinuousValve({**CFG, "seal_damping": 0.0}), True
    else:
        valve = ContinuousValve(CFG, y=lambda t: y_of(t) - Y0)
    # seal friction changes the force only (the rig's motion is prescribed)
    wrong = reference_solution(commands, ContinuousValve(CFG) if seal_only else valve)
    act, force, _ = run_plugin(compile_rig(), commands)
    err = errors(act, force, wrong, valve)
    assert max(err["p_A"], err["p_B"], err["force"]) > 0.01, err


def test_substeps_convergence(commands, reference):
    """Error shrinks with substeps (first-order method: ~16x from 1 to 16), and with a single
    sub-step it exceeds the 1% tolerance: the comparison above can fail."""
    e1 = errors(*run_plugin(compile_rig(substeps=1), commands)[:2], reference)
    e16 = errors(*run_plugin(compile_rig(substeps=16), commands)[:2], reference)
    for key in ("p_A", "p_B", "force"):
        assert e1[key] > 4.0 * e16[key], (key, e1, e16)
    assert max(e1["p_A"], e1["p_B"]) > 0.01, e1
    assert max(e16["p_A"], e16["p_B"], e16["force"]) <= 0.01, e16


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"area_a": 0.0}, "config 'area_a' must be > 0"),
        ({"area_a": -5e-3}, "config 'area_a' must be > 0"),
        ({"bulk_modulus": 0.0}, "config 'bulk_modulus' must be > 0"),
        ({"hose_bulk_modulus": 0.0}, "config 'hose_bulk_modulus' must be > 0"),
        ({"seal_damping": -1.0}, "config 'seal_damping' must be >= 0"),
        ({"hose_volume_a": -1e-6}, "config 'hose_volume_a' must be >= 0"),
        ({"bulk_modulus": -1.2e9}, "config 'bulk_modulus' must be > 0"),
        ({"relief_pressure": 13e6}, "config 'relief_pressure' must be >= supply_pressure"),
        ({"viscosity": 0.03}, "unrecognized attribute 'plugin:viscosity'"),
        ({"stroke": "abc"}, "config 'stroke' = 'abc' is not a finite number"),
        ({"leakage": "1e-12x"}, "config 'leakage' = '1e-12x' is not a finite number"),
        ({"bulk_modulus": "nan"}, "config 'bulk_modulus' = 'nan' is not a finite number"),
        ({"area_a": None}, "config 'area_a' must be given"),
    ],
    ids=[
        "area_a_zero",
        "area_a_negative",
        "bulk_modulus_zero",
        "hose_bulk_modulus_zero",
        "seal_damping_negative",
        "hose_volume_negative",
        "bulk_modulus_negative",
        "relief_below_supply",
        "unknown_key",
        "non_numeric",
        "trailing_garbage",
        "nan",
        "area_a_missing",
    ],
)
def test_bad_config_fails_compilation(overrides, message):
    with pytest.raises(ValueError, match=message):
        compile_rig(**overrides)


def test_rig_config_compiles():
    """Control for the test above: the unmodified config compiles, makes data, and every key
    reaches the plugin as written (read back from the compiled model)."""
    model = compile_rig()
    mujoco.MjData(model)
    (p,) = rimp_arm.valve_params(model)
    for key, value in CFG.items():
        if hasattr(p, key):
            assert getattr(p, key) == pytest.approx(value, rel=1e-12), key


def test_supply_pressure_lives_in_plugin_state():
    """Writing plugin_state changes the P->A flow as sqrt(p_s - p_A), leaves B->T alone, and
    mj_resetData restores the configured value. (Zero lap and no null leakage here, so the
    P->A flow is the orifice law alone.)"""
    ideal = {"overlap": 0.0, "null_leakage": 0.0}
    model = compile_rig(**ideal)
    data = mujoco.MjData(model)
    adr = model.plugin_stateadr[0]
    assert data.plugin_state[adr] == CFG["supply_pressure"]
    x, pa, pb = 0.5, 2e6, 2e6  # pA = pB: no leakage flow; v = 0: no piston flow
    valve = ContinuousValve({**CFG, **ideal})
    ga, gb = valve.stiffness(0.0)

    def flows(ps):
        data.plugin_state[adr] = ps
        data.act[:] = (x, pa, pb)
        data.ctrl[0] = x  # spool stays put
        data.qpos[0] = y_of(0.0)
        data.qvel[0] = 0.0
        mujoco.mj_forward(model, data)
        qa = data.act_dot[1] / ga
        qb = data.act_dot[2] / gb
        # and through advance(): the pressure change of one step
        mujoco.mj_step(model, data)
        return qa, qb, data.act[1] - pa

    ps0, ps1 = CFG["supply_pressure"], 0.8 * CFG["supply_pressure"]
    qa0, qb0, dpa0 = flows(ps0)
    qa1, qb1, dpa1 = flows(ps1)
    assert data.plugin_state[adr] == ps1  # the plugin does not overwrite it
    # absolute: the orifice law at this x and dp
    assert qa0 == pytest.approx(valve.k * x * valve.q(ps0 - pa), rel=1e-9)
    assert qa1 == pytest.approx(valve.k * x * valve.q(ps1 - pa), rel=1e-9)
    # ratio: the sqrt law (the regularisation changes it by < 1e-4 at dp >= 9 MPa)
    sqrt_ratio = np.sqrt((ps1 - pa) / (ps0 - pa))
    assert qa1 / qa0 == pytest.approx(sqrt_ratio, rel=1e-4)
    assert dpa1 / dpa0 == pytest.approx(sqrt_ratio, rel=0.01)
    # the return land B->T does not see the supply
    assert qb1 == pytest.approx(qb0, rel=1e-12)
    mujoco.mj_resetData(model, data)
    assert data.plugin_state[adr] == ps0


if __name__ == "__main__":  # prints the figures
    u = command_sequence()
    t0 = time.perf_counter()
    ref = reference_solution(u)
    print(f"reference: {time.perf_counter() - t0:.2f} s")
    for sub in (1, 2, 4, 8, 16, 32):
        act, force, dqvel = run_plugin(compile_rig(substeps=sub), u)
        e = errors(act, force, ref)
        print(
            f"substeps {sub:2d}: spool {e['spool']:.2e}  p_A {100 * e['p_A']:.3f}%  "
            f"p_B {100 * e['p_B']:.3f}%  force {100 * e['force']:.3f}%  dqvel {dqvel:.1e}"
        )


def _key_table(text: str) -> dict[str, str]:
    """key -> default cell of the plugin README's config-key table."""
    import re

    rows = text[text.index("| key | unit | default |") :].splitlines()[2:]
    table = {}
    for row in rows:
        if not row.startswith("|"):
            break
        cells = [c.strip() for c in row.strip("|").split("|")]
        for key in re.findall(r"`(\w+)`", cells[0]):
            table[key] = cells[2]
    return table


def _table_mismatches(table: dict[str, str]) -> list[str]:
    import re

    from rimp_arm.model import plugin_keys

    keys = {k.name: k for k in plugin_keys()}
    bad = sorted(set(table) ^ set(keys))
    for name, k in keys.items():
        if name not in table:
            continue
        if k.kind in ("NUM", "INT"):
            m = re.match(r"([\d.]+(?:e[+-]?\d+)?)(?:/([\d.]+))?", table[name])
            value = float(m.group(1)) / (float(m.group(2)) if m.group(2) else 1.0) if m else None
            if value is None or not math.isclose(value, k.default, rel_tol=1e-12):
                bad.append(name)
        elif k.kind == "REQ" and table[name] != "none":
            bad.append(name)
    return bad


def test_config_keys_table_is_the_plugins_own():
    """One source for the config keys: config_keys.def (read by servo_valve.c and by
    rimp_arm.model). The plugin README's key table lists exactly its keys, with its
    defaults; a key decoded in the wrong order would fail test_rig_config_compiles."""
    from rimp_arm.model import MODELS_DIR

    table = _key_table((MODELS_DIR / "plugins" / "servo_valve" / "README.md").read_text())
    assert _table_mismatches(table) == []
    # negative controls: a wrong default, a missing key and an unknown one are reported
    assert _table_mismatches({**table, "bulk_modulus": "0.7e9"}) == ["bulk_modulus"]
    less = {k: v for k, v in table.items() if k != "seal_damping"}
    assert _table_mismatches({**less, "viscosity": "0"}) == ["seal_damping", "viscosity"]
