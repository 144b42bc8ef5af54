"""Closed loops of the model-reference laws of the paper's section 3 on the joint model (4)
J psi'' = u (J constant unless stated), each law started from a stated gain mismatch.

The loop: the law at 1 ms ("analog", one Euler step per sample) with a tachometer, and
J psi'' = u integrated exactly under the held command. Reference model (7) with the
defaults a = 1/400 s^2, b = 0.1 s (critically damped, 20 rad/s), so
K* = J phi_0 = J [1/a, b/a] (and J a_i/a for the integral gain). J = 1e-3 and the
reference below keep |u| < 0.5, far from the drive's limit 1 (asserted), so saturation
handling plays no part.

Reference r = 0.5 sin t + 0.2 sin 5t + 0.1 sin 15t (rad): two sinusoids already make omega
persistently exciting for the 2 gains (the existing test in test_mrac.py uses the upper
two); the third, slow one is there for the integral law (3 gains: the regressor of K_i,
sigma = int (r - psi), is ~ (b/a_i) r' at low frequency, and nearly nothing at 5 and
15 rad/s) and it also speeds up (19) and (20) (measured).

Every law is run once, its cases side by side as joints (channels) of one law object:
  half     K(0) = 0.5 K*, the chosen adaptation gain: convergence of e and of K
  lo, hi   as half with the adaptation gain x0.8 and x1.25: the choice is not a knife edge
  above    K(0) = 1.5 K*: the gains come down (not for (19), see there)
  matched  K(0) = K*: nothing drives the gains away, e stays at the discretisation level
  frozen   K(0) = 0.5 K*, adaptation gain ~0: what e would be had the gains not moved
  kv_half, kv_double, ki_half   only K_v (K_i) wrong, K_v/K_p != b: not for (12) (SKEWED)
  j_step   mrac_spr only: J doubles at 5 s
Errors are RMS of e = y - psi over the first ("early") and
the last ("late") 2 s; gains are compared as their mean over the last 2 s (K_v of the SPR
laws ripples at the excitation frequencies).

The last test replays the first second against an independent write-up of the printed
equations (same discretisation, P from scipy): it pins details the behavioural tests
cannot see (see there). Numbers in comments were measured on this file as it is (numpy,
1 ms). The Euler model (7) against the exactly integrated plant leaves a bias of ~1 % in
K (matched case). benchmarks/mutate_mrac.py flips every sign of the laws' update rules and
checks that this file fails for each.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pytest

from rimp_arm.controllers import REGISTRY, validate_params

H = 1e-3  # the laws' period and the plant's step (s)
J0 = 1e-3  # model (4), (normalised command) s^2/rad
A_REF, B_REF = 1 / 400, 0.1
R_TERMS = ((0.5, 1.0), (0.2, 5.0), (0.1, 15.0))  # (amplitude rad, frequency rad/s)
WINDOW = 2.0  # s, the early and late windows
U_LIMIT = 0.5  # |u| stays below this in every case: the drive's limit 1 is never reached


def reference(t: float) -> float:
    return sum(amp * np.sin(w * t) for amp, w in R_TERMS)


def k_star(j: float, a: float = A_REF, b: float = B_REF, a_i: float | None = None) -> np.ndarray:
    """K* = J phi_0 of (9) (the integral law: phi_0 = [1, b, a_i] / a)."""
    k = [j / a, j * b / a] + ([j * a_i / a] if a_i is not None else [])
    return np.array(k)


@dataclass
class Run:
    """One closed loop of one law, its cases as channels. Arrays over time have n + 1
    rows: t_i = i H, i = 0..n (the state after i steps)."""

    law: object
    names: dict[str, int]
    t: np.ndarray  # (n + 1,)
    e: np.ndarray  # (n + 1, nch)  y - psi
    ed: np.ndarray  # (n + 1, nch)  y' - psi'
    k: np.ndarray  # (n + 1, nch, nk)
    u: np.ndarray  # (n, nch)
    x: np.ndarray  # (n + 1, nch, nstate)
    kstar: np.ndarray  # (nch, nk): K* of the J at the end

    def ch(self, name: str) -> int:
        return self.names[name]

    def rms(self, name: str, t0: float, t1: float) -> float:
        sel = (self.t >= t0) & (self.t < t1)
        return float(np.sqrt(np.mean(np.square(self.e[sel, self.ch(name)]))))

    def early(self, name: str) -> float:
        return self.rms(name, 0.0, WINDOW)

    def late(self, name: str) -> float:
        return self.rms(name, self.t[-1] - WINDOW, self.t[-1] + H)

    def k_mean(self, name: str, t0: float, t1: float) -> np.ndarray:
        sel = (self.t >= t0) & (self.t < t1)
        return self.k[sel, self.ch(name)].mean(0)

    def k_late(self, name: str) -> np.ndarray:
        return self.k_mean(name, self.t[-1] - WINDOW, self.t[-1] + H)

    def k_rel(self, name: str) -> np.ndarray:
        """Late mean gains over K*."""
        return self.k_late(name) / self.kstar[self.ch(name)]


def simulate(name: str, cases: dict[str, dict], t_end: float) -> Run:
    """The law `name` with one channel per case. A case: f (K(0) = f K*, per gain or one
    factor), J (default J0),
    j_step (t, J after) optional, a_i for the integral law, and law parameters."""
    cls = REGISTRY[name]
    names = {c: i for i, c in enumerate(cases)}
    specs = list(cases.values())
    nch = len(specs)
    integral = "a_i" in cls.params
    j_begin = np.array([s.get("J", J0) for s in specs])
    j_end = np.array([s["j_step"][1] if "j_step" in s else s.get("J", J0) for s in specs])
    kst0 = np.stack([k_star(j, a_i=s.get("a_i") if integral else None)
                     for j, s in zip(j_begin, specs, strict=True)])  # fmt: skip
    kst1 = kst0 * (j_end / j_begin)[:, None]
    params: dict[str, list] = {"kp": [], "kv": []} | ({"ki": []} if integral else {})
    for s, ks in zip(specs, kst0, strict=True):
        f = np.broadcast_to(np.asarray(s["f"], float), ks.shape)
        for i, key in enumerate(params):
            params[key].append(float(f[i] * ks[i]))
    skip = {"f", "J", "j_step"}
    for key in sorted({k for s in specs for k in s} - skip):
        params[key] = [float(s.get(key, cls.params[key].default)) for s in specs]
    if "j_nom" in cls.params:  # anti-windup's nominal J (inactive: no saturation here)
        params["j_nom"] = [float(j) for j in j_begin]
    law = cls(H, nch, 1e-9, **params)
    law.reset(1)
    n = int(round(t_end / H))
    t = np.arange(n + 1) * H
    j_t = np.repeat(j_begin[None], n + 1, 0)
    for i, s in enumerate(specs):
        if "j_step" in s:
            j_t[t >= s["j_step"][0], i] = s["j_step"][1]
    psi, v = np.zeros((1, nch)), np.zeros((1, nch))
    e, ed = np.zeros((n + 1, nch)), np.zeros((n + 1, nch))
    u = np.empty((n, nch))
    x = np.empty((n + 1, nch, law.nstate))
    ref = np.empty((1, nch, 1))
    for i in range(n):
        ref[...] = reference(t[i])
        law.observe(v)
        if i == 0:
            x[0] = law.initial_state(psi, ref)[0]
        ui = law.step(psi, ref, 1)[:, 0]
        jt = j_t[i]
        psi, v = psi + H * v + H * H * ui / (2 * jt), v + H * ui / jt
        u[i] = ui[0]
        x[i + 1] = law.x[0]
        e[i + 1] = law.x[0, :, law.iy] - psi[0]
        ed[i + 1] = law.x[0, :, law.iy + 1] - v[0]
    k = x[..., law.ik : law.ik + law.nk]
    return Run(law, names, t, e, ed, k, u, x, kst1)


# --- the laws, their gains and their cases -----------------------------------------------

#: per law: the adaptation gain parameter, its chosen value, fixed parameters, simulated
#: time, tolerances (late/early RMS of e, relative gain error at the end)
LAWS = {
    # (12)-(13), a gradient rule: q0 = 0.2, q1 = 0.01 converge within ~2 s from either
    # side for q0 in [0.1, 0.4] (q1 = 0.01); q0 = 0.5 bursts (gains to 2.5 K* and back)
    "mrac_dubowsky": dict(key="q0", gain=0.2, fixed={"q1": 0.01}, t_end=5.0,
                          ratio=0.1, rtol=0.03, frozen=1e-9),
    # (16) + (19): no stability proof (the paper: "being investigated"). From 0.5 K* it
    # converges for c in [0.9e6, 2e6] (K within 11 % at 20 s), overshoots and sticks at
    # ~1.08 K* for c = 0.8e6, diverges for c >= 3e6; K_v first spikes to ~3.5 K* (t ~ 2 s).
    # c = 1e6 is also the largest value a scenario accepts (Param.hi)
    "mrac_sensitivity": dict(key="c", gain=1e6, fixed={}, t_end=15.0,
                             ratio=0.1, rtol=0.15, frozen=1e-9),
    # (20): (21) with h = P d and gain c K^T phi_0 / |phi_0|^2 ~ c J. From 0.5 K*, K/K* at
    # 20 s is 0.89 (c = 0.7e6) to 1.00 (1.5e6), bursting at 2e6; the effective gain grows
    # with K, and from 1.5 K* c >= 1.2e6 bursts (K_p to 1.7 K*), hence c = 0.8e6
    "mrac_lyapunov": dict(key="c", gain=0.8e6, fixed={}, t_end=20.0,
                          ratio=0.2, rtol=0.15, frozen=1.0 + 1e-9),
    # (21), SPR with h = [1, 0.1] (h0/h1 = 10 < b/a = 40): gamma = 100; the discrete loop
    # stays convergent to gamma ~150 and bursts at 200 (gains to ~1.7 K*)
    "mrac_spr": dict(key="gamma", gain=100.0, fixed={"h0": 1.0, "h1": 0.1}, t_end=20.0,
                     ratio=0.1, rtol=0.1, frozen=1e-9),
    # (21) on the augmented error system, h = [1, 1, 0.1], a_i = 0.3 1/s (a_i/b = 3: with
    # Gamma = gamma I the K_i direction is excited ~ (b/a_i)^2 times more weakly than the
    # K_v one; at the default a_i = 5 K_i hardly moves in 30 s); gamma 160 bursts
    "mrac_spr_integral": dict(key="gamma", gain=100.0,
                              fixed={"h_i": 1.0, "h0": 1.0, "h1": 0.1, "a_i": 0.3},
                              t_end=30.0, ratio=0.1, rtol=0.2, frozen=1e-9),
}  # fmt: skip
NAMES = list(LAWS)
#: (19) does not bring the gains down from 1.5 K* (measured: K_p 1.50 -> 1.53 in 20 s, for
#: c in [0.7e6, 1.5e6], also with the exact closed-loop sensitivity A_cl in place of A_M in
#: (16)): no "above" assertion for it
FROM_ABOVE = [n for n in NAMES if n != "mrac_sensitivity"]
SPR_LAWS = ["mrac_spr", "mrac_spr_integral"]


#: K(0) / K* per gain with only the ratio K_v / K_p = beta (or K_i alone) wrong. Not for
#: (12): its gradient in (alpha, beta) moves beta ~(a/b)/omega_r ~ 300x slower (relative)
#: than alpha at a = 1/400, b = 0.1, so K_v / K_p hardly changes in 10 s (measured from
#: [1, 0.5] K*: K_v/K_p 0.50 -> 0.51, e not decaying, for q0 in [0.02, 0.1])
SKEWED = {"kv_half": [1.0, 0.5], "kv_double": [1.0, 2.0], "ki_half": [1.0, 1.0, 0.5]}


def _gains(name: str, factor: float) -> dict:
    spec = LAWS[name]
    out = {spec["key"]: spec["gain"] * factor}
    if name == "mrac_dubowsky":  # the gradient's scale is q^2: q0 and q1 together
        out["q1"] = spec["fixed"]["q1"] * factor
    return out


def _cases(name: str) -> dict[str, dict]:
    spec = LAWS[name]
    base = dict(spec["fixed"])
    cases = {
        "half": {"f": 0.5, **base, **_gains(name, 1.0)},
        "lo": {"f": 0.5, **base, **_gains(name, 0.8)},
        "hi": {"f": 0.5, **base, **_gains(name, 1.25)},
        "above": {"f": 1.5, **base, **_gains(name, 1.0)},
        "matched": {"f": 1.0, **base, **_gains(name, 1.0)},
        "frozen": {"f": 0.5, **base, spec["key"]: spec["frozen"]},
    }
    if name == "mrac_dubowsky":
        cases["frozen"]["q1"] = spec["frozen"]
    else:  # a wrong K_v / K_p ratio (and K_i alone): see SKEWED
        nk = 3 if "a_i" in base else 2
        for case, f in SKEWED.items():
            if len(f) <= nk:
                cases[case] = {"f": f + [1.0] * (nk - len(f)), **base, **_gains(name, 1.0)}
    if name == "mrac_spr":
        # J doubles at 5 s (the arm picks up a load): K* doubles
        cases["j_step"] = {"f": 1.0, "j_step": (5.0, 2 * J0), **base, **_gains(name, 1.0)}
    return cases


@pytest.mark.parametrize("name", NAMES)
def test_chosen_parameters_are_valid_scenario_values(name):
    """The main case's parameters pass the scenario validation (c <= 1e6, SPR h, a_i)."""
    case = dict(_cases(name)["half"])
    f = case.pop("f")
    keys = ["kp", "kv"] + (["ki"] if "a_i" in case else [])
    ks = k_star(J0, a_i=case.get("a_i"))
    params = {**case, **{k: float(f * v) for k, v in zip(keys, ks, strict=True)}}
    assert validate_params(REGISTRY[name], params, 1) == []


@functools.cache
def run_of(name: str) -> Run:
    return simulate(name, _cases(name), LAWS[name]["t_end"])


# --- every law ------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_commands_stay_inside_the_drive_limit(name):
    run = run_of(name)
    assert np.all(np.isfinite(run.u))
    assert np.abs(run.u).max() < U_LIMIT, np.abs(run.u).max(0)


@pytest.mark.parametrize("name", NAMES)
def test_error_decays_from_half_the_gains(name):
    """K(0) = 0.5 K*: late RMS(e) <= ratio x early RMS(e). Measured (early -> late, m):
    dubowsky 4.4e-3 -> 2.1e-4; sensitivity 2.9e-2 -> 7.2e-4; lyapunov 7.5e-3 -> 7.2e-4;
    spr 6.1e-3 -> 2.5e-4; spr_integral 7.0e-3 -> 3.8e-4."""
    run = run_of(name)
    early, late = run.early("half"), run.late("half")
    assert late <= LAWS[name]["ratio"] * early, (early, late)


@pytest.mark.parametrize("name", NAMES)
def test_gains_converge_to_k_star(name):
    """The late mean gains within rtol of K* (relative, per gain). Measured K/K*:
    dubowsky [0.99, 0.99]; sensitivity [0.96, 0.96]; lyapunov [0.90, 0.92];
    spr [0.95, 0.96]; spr_integral [0.97, 0.97, 0.89]."""
    run = run_of(name)
    np.testing.assert_allclose(run.k_rel("half"), 1.0, rtol=0, atol=LAWS[name]["rtol"])


@pytest.mark.parametrize("name", NAMES)
def test_neighbouring_adaptation_gains_converge_too(name):
    """The adaptation gain x0.8 and x1.25: e decays by 4x and K ends within 0.2 K*.
    Measured late/early RMS (x0.8, x1.25): dubowsky 0.04, 0.05; sensitivity 0.13, 0.18;
    lyapunov 0.14, 0.07; spr 0.06, 0.04; spr_integral 0.09, 0.04. Worst K/K*: sensitivity
    x0.8 [1.08, 1.06], lyapunov x0.8 [0.87, 0.90], spr_integral x0.8 K_i 0.85."""
    run = run_of(name)
    for case in ("lo", "hi"):
        early, late = run.early(case), run.late(case)
        assert late <= 0.25 * early, (case, early, late)
        np.testing.assert_allclose(run.k_rel(case), 1.0, rtol=0, atol=0.2, err_msg=case)


@pytest.mark.parametrize("name", NAMES)
def test_gains_had_to_move(name):
    """Started 50 % off, the gains travelled >= 60 % of the way (measured: dubowsky 0.98,
    sensitivity 0.91, lyapunov 0.80, spr 0.91, spr_integral 0.77 (K_i)); with the
    adaptation gain at ~0 (frozen) the error stays large: the decay is the adaptation's."""
    run = run_of(name)
    c = run.ch("half")
    k0, ks = run.k[0, c], run.kstar[c]
    assert np.all(np.abs(k0 - ks) >= 0.45 * ks)
    travel = (run.k_late("half") - k0) / (ks - k0)  # 1 = all the way to K*
    assert np.all(travel >= 0.6), travel
    frozen = run.k[:, run.ch("frozen")]
    assert np.abs(frozen / frozen[0] - 1.0).max() <= 1e-3  # the frozen case did not adapt
    # measured: frozen late RMS / adaptive late RMS 25 (sensitivity, lyapunov) to 90
    assert run.late("frozen") >= 10 * run.late("half"), (run.late("frozen"), run.late("half"))
    assert run.late("frozen") >= 0.5 * run.early("frozen")


@pytest.mark.parametrize("name", NAMES)
def test_gains_rise_first_from_below(name):
    """K(0) = 0.5 K*: the plant lags the model (e > 0 while r rises, e and omega of known
    sign) and K_p rises over the first 2 s, never dropping below K_p(0) by more than 0.5 %.
    Measured K_p(2 s)/K_p(0): dubowsky 1.98, sensitivity 1.10, lyapunov 1.22, spr 1.53,
    spr_integral 1.60; min over the first 2 s >= 0.999 K_p(0)."""
    run = run_of(name)
    kp = run.k[:, run.ch("half"), 0]
    assert kp[run.t <= 2.0].min() >= 0.995 * kp[0]
    assert kp[np.searchsorted(run.t, 2.0)] >= 1.05 * kp[0]


@pytest.mark.parametrize("name", FROM_ABOVE)
def test_gains_come_down_from_above(name):
    """K(0) = 1.5 K*: K_p falls over the first 5 s (measured K_p(5 s)/K_p(0): dubowsky 0.66,
    lyapunov 0.94, spr 0.95, spr_integral 0.95) and at the end K_p and K_v are nearer K*
    than K(0) was by >= 10 % of the distance (measured late |K - K*| / |K(0) - K*|:
    dubowsky [0.02, 0.02], lyapunov [0.47, 0.37], spr [0.56, 0.50], spr_integral
    [0.43, 0.40]). K_i of the integral law hardly moves from above (0.94 of the distance:
    its regressor is small, see the module docstring): only not farther than at the start."""
    run = run_of(name)
    c = run.ch("above")
    k0, ks = run.k[0, c], run.kstar[c]
    kp = run.k[:, c, 0]
    assert kp[np.searchsorted(run.t, 5.0)] <= 0.97 * kp[0]
    dist = np.abs(run.k_late("above") - ks) / np.abs(k0 - ks)
    assert np.all(dist[:2] <= 0.9), dist
    assert np.all(dist[2:] <= 1.0), dist


@pytest.mark.parametrize("name", NAMES)
def test_matched_gains_stay_matched(name):
    """K(0) = K*: the gains stay near K* throughout (measured max |K/K* - 1|: sensitivity
    6.5 % (K_v), the others <= 1.2 %; bounds 10 % and 3 %) and e stays at the
    discretisation level (<= 0.1 x the frozen mismatch's RMS; measured 0.01-0.05)."""
    run = run_of(name)
    c = run.ch("matched")
    rel = run.k[:, c] / run.kstar[c]
    tol = 0.1 if name == "mrac_sensitivity" else 0.03
    assert np.abs(rel - 1.0).max() <= tol, np.abs(rel - 1.0).max(0)
    assert run.rms("matched", 0.0, run.t[-1]) <= 0.1 * run.rms("frozen", 0.0, run.t[-1])


@pytest.mark.parametrize("name", [n for n in NAMES if n != "mrac_dubowsky"])
def test_a_wrong_gain_ratio_is_corrected(name):
    """K_p = K_p* but K_v = K_v*/2 or 2 K_v* (and for the integral law K_i = K_i*/2): the
    wrong gain moves the right way within the first second and every gain ends within 5 %
    of K*. Measured late K/K*: within 3 % (sensitivity [1.03, 1.00] from 2 K_v*;
    spr_integral K_i 0.94 from K_i*/2, bound 10 %)."""
    run = run_of(name)
    for case in SKEWED:
        if case not in run.names:
            continue
        c = run.ch(case)
        f = run.k[0, c] / run.kstar[c]
        wrong = int(np.argmax(np.abs(f - 1.0)))
        k0, ks = run.k[0, c, wrong], run.kstar[c, wrong]
        k1 = run.k_mean(case, 0.5, 1.5)[wrong]
        assert abs(k1 - ks) < abs(k0 - ks), (case, k0 / ks, k1 / ks)
        tol = np.where(np.arange(len(f)) == 2, 0.1, 0.05)
        np.testing.assert_array_less(np.abs(run.k_rel(case) - 1.0), tol, err_msg=case)


# --- the SPR laws: the Lyapunov function of the proof --------------------------------------


def _kyp_p(name: str, run: Run) -> np.ndarray:
    """P = P^T > 0 with P d = h and A_M^T P + P A_M = -Q, Q diagonal >= 0 (closed form: the
    last column of P is h, the rest chosen to make Q diagonal); checked here."""
    spec = LAWS[name]["fixed"]
    alpha, beta = 1.0 / A_REF, B_REF / A_REF
    if name == "mrac_spr":
        h0, h1 = spec["h0"], spec["h1"]
        p = np.array([[beta * h0 + alpha * h1, h0], [h0, h1]])
        a_m = np.array([[0.0, 1.0], [-alpha, -beta]])
    else:
        hi, h0, h1, a0 = spec["h_i"], spec["h0"], spec["h1"], spec["a_i"] / A_REF
        p12 = beta * hi + a0 * h1
        p = np.array([[alpha * hi + a0 * h0, p12, hi],
                      [p12, beta * h0 + alpha * h1 - hi, h0],
                      [hi, h0, h1]])  # fmt: skip
        a_m = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-a0, -alpha, -beta]])
    q = -(a_m.T @ p + p @ a_m)
    np.testing.assert_allclose(q, np.diag(np.diag(q)), atol=1e-9)
    assert np.all(np.diag(q) > 0) and np.all(np.linalg.eigvalsh(p) > 0)
    return p


def _lyapunov_v(name: str, run: Run, case: str) -> np.ndarray:
    """V = xi^T P xi + (K - K*)^T (K - K*) / (J gamma) (2x the V of the paper's proof), xi
    from the loop's e, e' (and int e, forward Euler as the law integrates it)."""
    c = run.ch(case)
    p = _kyp_p(name, run)
    xi = [run.e[:, c], run.ed[:, c]]
    if name == "mrac_spr_integral":  # int e of the loop's own e (not the law's state)
        xi.insert(0, np.concatenate([[0.0], H * np.cumsum(run.e[:-1, c])]))
    xi = np.stack(xi, -1)
    gamma = LAWS[name]["gain"]
    dk = run.k[:, c] - run.kstar[c]
    return np.einsum("ti,ij,tj->t", xi, p, xi) + (dk * dk).sum(-1) / (J0 * gamma)


@pytest.mark.parametrize("name", SPR_LAWS)
def test_lyapunov_function_of_the_proof_decreases(name):
    """dV/dt = -xi^T Q xi <= 0 for J constant (the paper's Kalman-Yakubovich argument). In
    the 1 ms loop V never exceeds V(0) (by > 1e-4; measured 6e-6), rises above its running
    minimum by at most 15 % of
    V(0) (measured 8 % spr, 6 % spr_integral: discretisation), and ends below 3 % of V(0)
    (measured 0.8 % both; from above 29 %, 23 %, bound 60 %)."""
    run = run_of(name)
    for case, end in (("half", 0.03), ("above", 0.6)):
        v = _lyapunov_v(name, run, case)
        assert v.max() <= v[0] * (1 + 1e-4), (case, v.max() / v[0])
        assert (v - np.minimum.accumulate(v)).max() <= 0.15 * v[0], case
        assert v[-1] <= end * v[0], (case, v[-1] / v[0])


def test_spr_follows_a_step_of_j():
    """J doubles at 5 s from matched gains: K* doubles and the gains follow (J constant on
    either side of the step, so (21)'s proof applies to each piece). Measured: K/K*_new
    0.5 -> [0.85, 0.87] at 20 s (travel 0.71, 0.75); RMS e 5-7 s 6.5e-3 -> last 2 s
    1.2e-3."""
    run = run_of("mrac_spr")
    c = run.ch("j_step")
    ks = run.kstar[c]
    before = run.k_mean("j_step", 4.0, 5.0)
    np.testing.assert_allclose(before, ks / 2, rtol=0.03)
    travel = (run.k_late("j_step") - before) / (ks - before)
    assert np.all(travel >= 0.5), travel
    assert run.late("j_step") <= 0.3 * run.rms("j_step", 5.0, 7.0)


# --- the printed equations, independently --------------------------------------------------

ORACLE_T = 1.0  # s


def printed_equations(name: str, cases: dict[str, dict], t_end: float) -> tuple:
    """The same closed loop with each law written out from the paper's equations (12)-(13),
    (16) + (19), (20), (21) and the integral law's error system, P from scipy's Lyapunov
    solver, forward Euler at H as the ContinuousController base does: no code of
    controllers/mrac.py. Returns K (n + 1, nch, nk) and e (n + 1, nch)."""
    import scipy.linalg

    specs = list(cases.values())
    nch = len(specs)
    integral = name == "mrac_spr_integral"

    def par(key: str) -> np.ndarray:
        return np.array([float(sp[key]) for sp in specs])

    a, b = np.full(nch, A_REF), np.full(nch, B_REF)
    a_i = par("a_i") if integral else None
    phi0 = np.stack([1 / a, b / a] + ([a_i / a] if integral else []), -1)
    j_begin = np.array([sp.get("J", J0) for sp in specs])
    f = np.stack([np.broadcast_to(np.asarray(sp["f"], float), phi0.shape[1:]) for sp in specs])
    k = f * j_begin[:, None] * phi0  # K(0) = f K*
    a_m = np.stack(
        [np.array([[0.0, 1.0], [-1 / ai, -bi / ai]]) for ai, bi in zip(a, b, strict=True)]
    )
    p = np.stack([scipy.linalg.solve_continuous_lyapunov(m.T, -np.eye(2)) for m in a_m])
    n = int(round(t_end / H))
    t = np.arange(n + 1) * H
    psi, v, y, yd = (np.zeros(nch) for _ in range(4))
    sy, sig, int_e = (np.zeros(nch) for _ in range(3))  # the integral law's integrators
    us, usd, w, wd = (np.zeros(nch) for _ in range(4))  # (13)
    sens = np.zeros((nch, 2, 2))  # A of (16)
    k_out, e_out = np.empty((n + 1, nch, k.shape[1])), np.zeros((n + 1, nch))
    k_out[0] = k
    for i in range(n):
        r = reference(t[i])
        jt = np.array([sp["j_step"][1] if "j_step" in sp and t[i] >= sp["j_step"][0]
                       else sp.get("J", J0) for sp in specs])  # fmt: skip
        e, ed = y - psi, yd - v
        if integral:
            ydd = (r - y - b * yd + a_i * sy) / a
            omega = np.stack([psi - r, v, -sig], -1)
            xi = np.stack([int_e, e, ed], -1)
        else:
            ydd = (r - y - b * yd) / a  # (7)
            omega = np.stack([psi - r, v], -1)
            xi = np.stack([e, ed], -1)
        u = np.clip(-(k * omega).sum(-1), -1.0, 1.0)  # (6)
        if name == "mrac_dubowsky":  # (12), (13)
            q0, q1 = par("q0"), par("q1")
            se, su, sw = q0 * e + q1 * ed, q0 * us + q1 * usd, q0 * w + q1 * wd
            dk = np.stack([-(k[:, 0] / a) * se * su, (k[:, 0] * sw - (k[:, 1] / a) * su) * se], -1)
            us, usd = us + H * usd, usd + H * (-ydd - b * usd - us) / a
            w, wd = w + H * wd, wd + H * (-yd - b * wd - w) / a
        elif name == "mrac_sensitivity":  # (16), (19)
            scale = par("c") * (k * phi0).sum(-1) / (phi0 * phi0).sum(-1)
            dk = -scale[:, None] * np.einsum("nji,njk,nk->ni", sens, p, xi)
            d_omega = np.zeros((nch, 2, 2))
            d_omega[:, 1, :] = omega
            sens = sens + H * (a_m @ sens + d_omega)
        elif name == "mrac_lyapunov":  # (20)
            scale = par("c") * (k * phi0).sum(-1) / (phi0 * phi0).sum(-1)
            dk = -(scale * np.einsum("nj,nj->n", p[:, 1, :], xi))[:, None] * omega
        else:  # (21): h = [h0, h1], or [h_i, h0, h1] on the augmented error system
            h = np.stack(([par("h_i")] if integral else []) + [par("h0"), par("h1")], -1)
            dk = -par("gamma")[:, None] * omega * (h * xi).sum(-1)[:, None]
        if integral:
            sy, sig, int_e = sy + H * (r - y), sig + H * (r - psi), int_e + H * e
        y, yd, k = y + H * yd, yd + H * ydd, k + H * dk
        psi, v = psi + H * v + H * H * u / (2 * jt), v + H * u / jt
        k_out[i + 1], e_out[i + 1] = k, y - psi
    return k_out, e_out


@pytest.mark.parametrize("name", NAMES)
def test_closed_loop_follows_the_printed_equations(name):
    """Over the first second, every case's K(t) and e(t) equal the independent write-up of
    the law's equations (measured: agreement to ~1e-15 relative). This pins what the
    behavioural tests above cannot see, e.g. the sign of q1 in (10) (the averaged
    gradient has |q0 + j q1 omega|^2 either way) or p1 of P (2 % of it at these a, b)."""
    run = run_of(name)
    n = int(round(ORACLE_T / H))
    k, e = printed_equations(name, _cases(name), ORACLE_T)
    scale = run.kstar[None]
    np.testing.assert_allclose(run.k[: n + 1] / scale, k / scale, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.e[: n + 1], e, rtol=0, atol=1e-10)
