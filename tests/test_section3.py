"""Section 3's measurements and verdicts (rimp_arm/studies/section3_signals.py,
reproduce3.py) against independent references, and every verdict with a negative control
(a constructed run on which it must fail)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rimp_arm.controllers import REGISTRY
from rimp_arm.controllers.mrac import A_DEFAULT_S2, B_DEFAULT_S, J_NOMINAL
from rimp_arm.engine.results import RunResult
from rimp_arm.model import HOME_QPOS, JOINTS, load_model, set_arm_pose
from rimp_arm.studies import reproduce3 as r3
from rimp_arm.studies import section3_signals as sig


def test_rotor_inertia_at_home_is_the_nominal_j():
    """J_NOMINAL is the model README's J_i / peak torque at `home` with 2.5 kg (4 digits)."""
    j = sig.rotor_inertia(np.array([HOME_QPOS]), np.array([2.5]))
    np.testing.assert_allclose(j[0], J_NOMINAL, rtol=2e-3)
    empty = sig.rotor_inertia(np.array([HOME_QPOS]), np.array([0.0]))
    assert np.all(empty[0] < j[0])  # negative control: the payload is counted


def test_k_star_is_j_phi0():
    ks = sig.k_star(np.array([[1.0, 2.0, 3.0]]), A_DEFAULT_S2, B_DEFAULT_S)
    np.testing.assert_allclose(ks[0, :, 0], np.array([1, 2, 3]) / A_DEFAULT_S2)
    np.testing.assert_allclose(ks[0, :, 1], np.array([1, 2, 3]) * B_DEFAULT_S / A_DEFAULT_S2)


def test_tool_path_matches_the_simulated_arm():
    model = load_model("electric")
    data = mujoco.MjData(model)
    q = np.array([[0.2, 0.4, -1.1], list(HOME_QPOS)])
    for row, fk in zip(q, sig.tool_path(q), strict=True):
        set_arm_pose(model, data, row)
        np.testing.assert_allclose(fk, data.site("tool").xpos, atol=1e-12)


def test_excitation_of_a_rotating_regressor_and_of_a_rank_one_one():
    """omega = [sin t, cos t] over whole periods: int omega omega^T = (T/2) I, so the level
    is T/2 (weight 1); omega = [sin t, sin t] excites one direction only: level 0."""
    dt, t = 1e-3, np.arange(0, 4 * np.pi, 1e-3)
    rot = np.stack([np.sin(t), np.cos(t)], -1)[:, None, :].repeat(3, 1)
    flat = np.stack([np.sin(t), np.sin(t)], -1)[:, None, :].repeat(3, 1)
    level = sig.excitation(rot, np.ones((3, 2)), dt, window_s=2 * np.pi)
    np.testing.assert_allclose(level, np.pi, rtol=1e-3)
    assert np.all(sig.excitation(flat, np.ones((3, 2)), dt, window_s=2 * np.pi) < 1e-9)


def test_velocity_of_a_quantised_ramp():
    dt = 1e-3
    t = np.arange(0, 1, dt)
    psi = np.round(5.0 * t / 6e-3) * 6e-3  # 5 rad/s through 6 mrad counts
    v = sig.velocity(psi, dt)
    assert abs(np.median(v) - 5.0) < 0.05


@pytest.mark.parametrize("prefilter, lag_max", [(True, 1e-3), (False, None)])
def test_prefilter_makes_the_reference_model_follow_r(prefilter, lag_max):
    """y of model (7) for r = sin 3t: with r_m = r + b r' + a r'' it equals r after the
    start; without, it lags by about b r' (|y - r| ~ 0.3 here)."""
    h = 1e-3
    law = REGISTRY["pd_fixed"](h, 1, 1e-6, kp=1.0, kv=0.1, prefilter=prefilter)
    law.reset(1)
    assert law.preview == (2 if prefilter else 0)
    law.observe(np.zeros((1, 1)))
    err = []
    for i in range(4000):
        t = i * h
        ref = np.sin(3 * (t + h * np.arange(3)))[None, None, :]
        law.step(np.zeros((1, 1)), ref, 1)
        err.append(law.state()["y"][0, 0] - np.sin(3 * (t + h)))
    late = np.abs(np.array(err[2000:]))
    if lag_max is not None:
        assert late.max() < lag_max
    else:
        assert late.max() > 0.2  # the negative control: (7) alone lags


# --- the verdicts, each on constructed runs it must pass and fail -------------------------


def _run(e_lsb, t_end: float = 8.0, kp=None, tool=1.0, lsb=1e-3) -> RunResult:
    """A run whose model-following error is e_lsb(t) (LSB): (K,) on every joint, or (K, 3)."""
    t = np.arange(1, int(t_end * 1000) + 1) * 1e-3
    e = np.asarray(e_lsb(t), float)
    e = e[:, None].repeat(3, 1) if e.ndim == 1 else e
    psi = np.zeros((1, t.size, 3))
    joints = {j: {"rms_error_lsb": 1.0, "saturation_fraction": 0.0} for j in JOINTS}
    metrics = {"lsb_rad": lsb, "diverged": False, "lost_tracking": False,
               "tool_path_rms_mm": tool, "joints": joints}  # fmt: skip
    internals = {"y": (e * lsb)[None]}
    if kp is not None:
        internals |= {"kp": np.full((1, t.size, 3), kp), "kv": np.full((1, t.size, 3), kp)}
    return RunResult(metrics, t, psi, psi, psi, internals)


def test_a2_holds_only_when_the_non_spr_case_is_twice_as_bad():
    def done(bad_late):
        d = {("a2", n): _run(lambda t: np.ones_like(t)) for n in r3.H_PAIRS}
        d["a2", "non-SPR [1, 0.002]"] = _run(lambda t: np.where(t > 3.5, bad_late, 1.0))
        return d

    assert r3._claim_a2(done(2.5))["holds"]
    assert not r3._claim_a2(done(1.5))["holds"]


def test_c_fails_on_one_joint_path_much_worse_than_fixed():
    def runs(worst):
        by = {lab: _run(lambda t: np.full_like(t, 0.5)) for lab in r3.ADAPTIVE}
        by["(6) fixed gains"] = _run(lambda t: np.ones_like(t))
        other = dict(by)
        other[r3.ADAPTIVE[0]] = _run(lambda t: np.full_like(t, worst))
        return {"p1": by, "p2": by, "p3": other}

    assert r3._claim_c(runs(0.5))[0]["holds"]
    # better on 8 of 9 joints x paths, but 1.6x worse on the others: fails
    claim, per_law = r3._claim_c(runs(1.6))
    assert not claim["holds"] and per_law[r3.ADAPTIVE[0]][2] == pytest.approx(1.6)


def test_a1_holds_only_when_the_late_error_halves(monkeypatch):
    ad = r3.Adaptation(*(np.ones((5, 3)),) * 4, np.ones(3))
    monkeypatch.setattr(r3, "adaptation", lambda *a, **k: ad)

    def done(late):
        run = _run(lambda t: np.where(t > 3.5, late, 1.0))
        return {("a2", "SPR [1, 0.1]"): run, ("a1", "shipped"): run}

    assert r3._claim_a1(done(0.4), 0.5)["holds"]
    assert not r3._claim_a1(done(0.6), 0.5)["holds"]


def test_start_gains_are_the_stated_mismatch():
    g = r3.start_gains("mrac_spr_integral", 0.5)
    cls = REGISTRY["mrac_spr_integral"]
    for k in ("kp", "kv", "ki"):
        np.testing.assert_allclose(g[k], 0.5 * np.array(cls.params[k].default))
    assert r3.start_gains("computed_torque", 0.5) == {}


def test_the_frictionless_arm_differs_only_in_friction():
    free, shipped = load_model("electric_frictionless"), load_model("electric")
    assert np.all(free.dof_frictionloss == 0) and np.all(free.actuator_damping == 0)
    assert np.all(shipped.dof_frictionloss[:3] > 0) and np.all(shipped.actuator_damping > 0)
    np.testing.assert_array_equal(free.body_mass, shipped.body_mass)
    np.testing.assert_array_equal(free.actuator_gear, shipped.actuator_gear)
    q = np.array([HOME_QPOS])
    np.testing.assert_allclose(
        sig.rotor_inertia(q, np.array([2.5]), "electric_frictionless"),
        sig.rotor_inertia(q, np.array([2.5])),
        rtol=1e-12,
    )


def test_c2_holds_only_within_25_percent_of_computed_torque(monkeypatch):
    monkeypatch.setattr(r3, "tool_decomposition", lambda r, *a: dict.fromkeys(r3.SPLIT, 1.0))

    def verdict(best_mm):
        line = {lab: _run(lambda t: np.zeros_like(t), tool=50.0) for lab, _, _ in r3.LAWS3}
        line["computed torque"] = _run(lambda t: np.zeros_like(t), tool=1.0)
        done = {("prefilter", lab): _run(lambda t: np.zeros_like(t), tool=50.0)
                for lab in r3.ADAPTIVE}  # fmt: skip
        done["prefilter", r3.ADAPTIVE[-1]] = _run(lambda t: np.zeros_like(t), tool=best_mm)
        return r3._claim_c2(done, {"painting line": line})[0]["holds"]

    assert verdict(1.2) and not verdict(1.3)
    assert verdict(1.25)  # "within 25 %": exactly 25 % over is within


def test_b_holds_only_when_dubowsky_is_worse_on_two_joints(monkeypatch):
    def done(dub_after):
        d = {}
        for key, grid in (("c", r3.C_GRID), ("q0", r3.Q0_GRID)):
            for v in grid:
                level = dub_after if key == "q0" else 10.0
                d["b", key, v, "nominal"] = _run(lambda t: np.ones_like(t), t_end=7.0)
                d["b", key, v, "pick-up"] = _run(
                    lambda t, lv=level: np.where((t > 2) & (t <= 3), lv, 1.0), t_end=7.0
                )
        return d

    assert r3._claim_b(done(20.0))[0]["holds"]
    assert not r3._claim_b(done(5.0))[0]["holds"]


def test_d_holds_only_when_the_other_plants_law_does_worse():
    """(d1) and (d2) with their negative controls (a mutation run found both judges'
    comparisons could be reversed unnoticed): each holds when the foreign law's tool path
    is the worse one, and fails when it is the better one."""

    def verdicts(hyd4, sec4, ele4, best):
        done = {
            ("d", "hyd4"): _run(lambda t: np.zeros_like(t), tool=hyd4),
            ("d", "sec4"): _run(lambda t: np.zeros_like(t), tool=sec4),
            ("d", "ele4"): _run(lambda t: np.zeros_like(t), tool=ele4),
        }
        decomp = {lab: {"tool_prefilter": best + i} for i, lab in enumerate(r3.ADAPTIVE)}
        return [c["holds"] for c in r3._claims_d(done, decomp)]

    assert verdicts(300.0, 1.5, 100.0, 13.0) == [True, True]
    assert verdicts(1.0, 1.5, 10.0, 13.0) == [False, False]
    # a lost run is the worse one whatever its figure
    lost = _run(lambda t: np.zeros_like(t), tool=0.1)
    lost.metrics["lost_tracking"] = True
    done = {("d", "hyd4"): lost, ("d", "sec4"): _run(lambda t: np.zeros_like(t), tool=1.5),
            ("d", "ele4"): _run(lambda t: np.zeros_like(t), tool=100.0)}  # fmt: skip
    decomp = {lab: {"tool_prefilter": 13.0} for lab in r3.ADAPTIVE}
    assert r3._claims_d(done, decomp)[0]["holds"]


def test_a2_holds_at_exactly_twice_the_spr_error():
    """(a2) "at least 2x the SPR one": a non-SPR late RMS e of exactly 2x holds."""
    d = {("a2", n): _run(lambda t: np.ones_like(t), lsb=1.0) for n in r3.H_PAIRS}
    d["a2", "non-SPR [1, 0.002]"] = _run(lambda t: np.where(t > 3.5, 2.0, 1.0), lsb=1.0)
    spr, bad = (r3._early_late(d["a2", n])[1] for n in ("SPR [1, 0.1]", "non-SPR [1, 0.002]"))
    assert bad == 2.0 * spr  # the constructed case is at equality
    assert r3._claim_a2(d)["holds"]


def test_d_an_equal_tool_path_is_not_worse():
    """(d1), (d2) "does worse": the foreign law's tool path equal to the other's is not
    worse, and neither is a lost run beside another lost run (inf against inf)."""

    def verdicts(hyd4, sec4, ele4, best):
        done = {("d", k): _run(lambda t: np.zeros_like(t), tool=v)
                for k, v in (("hyd4", hyd4), ("sec4", sec4), ("ele4", ele4))}  # fmt: skip
        decomp = {lab: {"tool_prefilter": best} for lab in r3.ADAPTIVE}
        return [c["holds"] for c in r3._claims_d(done, decomp)]

    assert verdicts(1.5, 1.5, 13.0, 13.0) == [False, False]
    assert verdicts(1.5 + 1e-9, 1.5, 13.0 + 1e-9, 13.0) == [True, True]
    lost = _run(lambda t: np.zeros_like(t), tool=1.0)
    lost.metrics["lost_tracking"] = True
    done = {("d", k): lost for k in ("hyd4", "sec4", "ele4")}
    decomp = {lab: {"tool_prefilter": r3._tool(lost)} for lab in r3.ADAPTIVE}
    assert [c["holds"] for c in r3._claims_d(done, decomp)] == [False, False]


#: (b)'s constructed grid. Nominal runs: RMS e after the first second per gain, so that the
#: tuned pair is c = 300, q0 = 0.01 (neither grid's first value). Pick-up runs: RMS e per
#: joint over the second after the grip (1 LSB elsewhere): at the tuned pair (12)-(13) is
#: worse on exactly 2 of 3 joints; at any other gain of either law it is worse on none.
_B_NOMINAL = {("c", 100.0): 2.0, ("c", 300.0): 1.0, ("c", 1000.0): 3.0,
              ("q0", 0.001): 3.0, ("q0", 0.003): 2.0, ("q0", 0.01): 1.0}  # fmt: skip
_B_AFTER = {("c", 100.0): [100.0] * 3, ("c", 300.0): [5.0] * 3, ("c", 1000.0): [100.0] * 3,
            ("q0", 0.001): [0.1] * 3, ("q0", 0.003): [5.0, 5.0, 0.1],
            ("q0", 0.01): [6.0, 6.0, 4.0]}  # fmt: skip


def _b_done(after=None, transient: float = 1e3):
    """`done` as `_unbatch` makes it of the batched jobs, with other claims' runs beside
    (b)'s: gain v's nominal run has RMS e _B_NOMINAL[v] after the first second, and over
    (0, 1] 0, or `transient` for the tuned pair; its pick-up run (the grip at t = 2 s) has
    {**_B_AFTER, **after}[v] per joint over (2, 3], 1 LSB elsewhere."""
    after = {**_B_AFTER, **(after or {})}
    one = _run(lambda t: np.ones_like(t), t_end=7.0)
    raw = {"a2": [one] * len(r3.H_PAIRS), ("a1", "shipped"): one, ("d", "hyd4"): one,
           ("c", "pick-up 4 kg", r3.ADAPTIVE[0]): one}  # fmt: skip
    for key, grid in (("c", r3.C_GRID), ("q0", r3.Q0_GRID)):
        sims = []
        for v in grid:
            lv, tr = _B_NOMINAL[key, v], (transient if v in (300.0, 0.01) else 0.0)
            grip = np.array(after[key, v])
            sims += [
                _run(lambda t, lv=lv, tr=tr: np.where(t <= 1.0, tr, lv), t_end=7.0),
                _run(lambda t, a=grip: np.where(((t > 2) & (t <= 3))[:, None], a, 1.0), t_end=7.0),
            ]
        raw["b", key] = sims
    return r3._unbatch(raw)


def test_b_judges_each_law_at_its_gain_tuned_on_the_nominal_path():
    """(b) compares the laws at the gains with the least nominal RMS e after the first
    second (a transient over (0, 1], the sample at t = 1 s included, does not count), here
    c = 300 and q0 = 0.01; there (12)-(13) is worse on exactly 2 of 3 joints: "at least 2 of
    3" holds. Any other gain of either law, and one joint fewer, make it fail."""
    claim, _ = r3._claim_b(_b_done())
    assert claim["holds"]
    assert "c = 300, q0 = 0.01 (" in claim["evidence"]
    assert "(12)-(13) worse on 2 of 3 joints" in claim["evidence"]
    assert not r3._claim_b(_b_done({("q0", 0.01): [6.0, 4.0, 4.0]}))[0]["holds"]


def _spoil(done, key, part):
    """The run of gain `key` on `part` ("nominal" or "pick-up") diverged: NaN errors from
    the grip on, as the engine leaves a frozen simulation's samples."""
    (k,) = [k for k in done if k[0] == "b" and k[1:3] == key and k[3] == part]
    r = done[k]
    r.metrics["diverged"] = True
    r.internals["y"][0][r.t > 2.0] = np.nan
    return done


def test_b_counts_a_diverged_run_as_infinitely_bad():
    """A (12)-(13) run that diverged after the grip is worse on every joint (holds), not a
    NaN that compares as not worse; a gain whose nominal run diverged is never the tuned
    one (c = 100, the grid's first, would be kept by `min` on a NaN)."""
    done = _spoil(_b_done({("q0", 0.01): [4.0, 4.0, 4.0]}), ("q0", 0.01), "pick-up")
    claim, _ = r3._claim_b(done)
    assert claim["holds"] and "(12)-(13) worse on 3 of 3 joints" in claim["evidence"]
    claim, _ = r3._claim_b(_spoil(_b_done(), ("c", 100.0), "nominal"))
    assert "c = 300, q0 = 0.01 (" in claim["evidence"]


def test_b_counts_only_joints_where_dubowsky_is_strictly_worse():
    """(b) "a larger RMS e on at least 2 of 3 joints": an equal RMS e is not larger."""
    assert not r3._claim_b(_b_done({("q0", 0.01): [6.0, 5.0, 5.0]}))[0]["holds"]
    assert r3._claim_b(_b_done({("q0", 0.01): [6.0, 6.0, 5.0]}))[0]["holds"]


def test_b_grid_counts_the_joints_where_dubowsky_is_worse():
    """(b)'s table over c x q0: cell (c, q0) is the number of joints on which (12)-(13) at
    q0 has a strictly larger RMS e after the grip than (16)+(19) at c (5 against 5 is not
    worse), and the evidence counts the pairings with at least 2 (2 of 3 counts), by hand."""
    claim, grid = r3._claim_b(_b_done())
    assert grid == [
        "| (16)+(19) c \\ (12)-(13) q0 | 0.001 | 0.003 | 0.01 |",
        "|---|---|---|---|",
        "| 100 | 0/3 | 0/3 | 0/3 |",
        "| 300 | 0/3 | 0/3 | 2/3 |",
        "| 1000 | 0/3 | 0/3 | 0/3 |",
    ]
    assert claim["evidence"].endswith("at least 2 joints in 1 of 9 pairings")


def _c_runs(first, fixed=lambda t: np.ones_like(t)):
    """(c)'s runs, a path per entry of `first`: on path p ADAPTIVE[0]'s model-following
    error first[p] (per joint, or a function of t), every other adaptive law's 0.5 LSB,
    fixed (6)'s fixed(t); LSB = 1 rad, so that the RMS figures are exact."""

    def run(e):
        return _run(e if callable(e) else lambda t: np.tile(np.asarray(e, float), (t.size, 1)),
                    lsb=1.0)  # fmt: skip

    runs = {}
    for p, e in enumerate(first):
        by = {lab: run([0.5] * 3) for lab in r3.ADAPTIVE}
        by[r3.ADAPTIVE[0]], by["(6) fixed gains"] = run(e), run(fixed)
        runs[f"path {p}"] = by
    return runs


def test_c_most_joints_x_paths_means_more_than_half():
    """(c) "better on most joints x paths": better on 4 of 6 holds; on 3 of 6 fails, the
    other 3 worse (within 1.5x) or exactly as good as fixed (6) (a law that never adapts
    from the same K(0) is fixed (6): a ratio of 1 is not better)."""
    law = r3.ADAPTIVE[0]
    claim, per_law = r3._claim_c(_c_runs([[0.5] * 3, [0.5, 1.2, 1.2]]))
    assert claim["holds"] and per_law[law][:2] == (4, 6)
    claim, per_law = r3._claim_c(_c_runs([[0.5] * 3, [1.2] * 3]))
    assert not claim["holds"] and per_law[law][:2] == (3, 6)
    claim, per_law = r3._claim_c(_c_runs([[0.5] * 3, [1.0] * 3]))
    assert not claim["holds"] and per_law[law] == (3, 6, 1.0)


def test_c_exactly_the_limit_worse_holds():
    """(c) "nowhere more than 1.5x worse": exactly 1.5x is not more; 1.515x fails."""
    claim, per_law = r3._claim_c(_c_runs([[0.5] * 3, [0.5] * 3, [0.5, 0.5, 1.5]]))
    assert per_law[r3.ADAPTIVE[0]] == (8, 9, 1.5) and claim["holds"]
    assert not r3._claim_c(_c_runs([[0.5] * 3, [0.5] * 3, [0.5, 0.5, 1.515]]))[0]["holds"]


def test_c_leaves_the_first_second_out():
    """(c) compares RMS e after the first second: a start-up transient over (0, 1] (the
    first second as section 3's windows (a, b] take it, the sample at t = 1 s in it) does not
    count, however large, in fixed (6)'s run or in an adaptive law's."""
    law = r3.ADAPTIVE[0]
    # fixed (6) with the transient, the law 1.2x worse after 1 s on every joint: fails
    fixed = lambda t: np.where(t <= 1.0, 1e6, 1.0)  # noqa: E731
    claim, per_law = r3._claim_c(_c_runs([[1.2] * 3] * 2, fixed=fixed))
    assert not claim["holds"] and per_law[law] == (0, 6, pytest.approx(1.2))
    # the law with the transient, 2x better after 1 s: holds
    claim, per_law = r3._claim_c(_c_runs([lambda t: np.where(t <= 1.0, 1e6, 0.5)] * 2))
    assert claim["holds"] and per_law[law] == (6, 6, 0.5)


def test_every_adaptive_law_starts_from_the_same_mismatch_with_the_nominal_j():
    """K(0) = mismatch x K* for K_p, K_v and (with integral action) K_i alike, and the
    augmented error's J is the plant's nominal, not K_p(0) a (half of it from 0.5 K*)."""
    from rimp_arm.controllers.mrac import J_NOMINAL

    for law in (
        r3.ADAPTIVE_LAWS if hasattr(r3, "ADAPTIVE_LAWS") else ("mrac_spr", "mrac_spr_integral")
    ):
        g = r3.start_gains(law, 0.5)
        cls = r3.REGISTRY[law]
        for k in ("kp", "kv") + (("ki",) if cls.integral else ()):
            assert g[k] == [0.5 * v for v in cls.params[k].default], (law, k)
        assert g["j_nom"] == list(J_NOMINAL)
    assert r3.start_gains("fixed_p", 0.5) == {}


def test_c2_at_equal_tuning_effort_compares_the_tuned_figures():
    """(c') again with every law at its tuned gains: holds when the best adaptive law is
    within 25 % of tuned computed torque (exactly 25 % over counts), fails beyond, and a
    lost adaptive run is infinitely bad, never the best."""
    tool = {lab: 10.0 for lab in r3.ADAPTIVE} | {"computed torque": 4.0, "Seraji 1989": 2.0}
    assert not r3.judge_c2_tuned(tool)["holds"]
    tool[r3.ADAPTIVE[1]] = 5.0
    claim = r3.judge_c2_tuned(tool)
    assert claim["holds"] and f"best adaptive {r3.ADAPTIVE[1]} 5.00 mm" in claim["evidence"]
    assert "Seraji 1989 2.00 mm" in claim["evidence"]
    tool[r3.ADAPTIVE[1]] = 5.01
    assert not r3.judge_c2_tuned(tool)["holds"]
    tool[r3.ADAPTIVE[0]] = float("inf")
    assert r3.ADAPTIVE[0] not in r3.judge_c2_tuned(tool)["evidence"].split("best adaptive")[1][:30]


def test_every_law_of_c2_declares_what_the_tuner_searches():
    """Equal tuning effort needs a search space for every law (c') compares, the baselines
    included (computed torque, Slotine-Li, Seraji, PD + gravity)."""
    from rimp_arm.studies.tune import declared_space

    for label, law, _ in r3.LAWS3:
        if label in r3.ADAPTIVE or label in r3.C2_BASELINES:
            assert declared_space(law), label


def test_the_rules_as_printed_change_only_the_laws_with_an_update_rule():
    """The as-printed pass re-runs exactly the jobs whose law has an anti-windup rule, with
    anti_windup = off (and nothing else changed); the fixed laws and the baselines are the
    same runs. Its table marks a claim whose verdict differs (and only that one)."""
    jobs = r3._jobs(True, 0.5)
    printed = r3.printed_jobs(jobs)
    assert printed and set(printed) < set(jobs)
    for key, job in jobs.items():
        has_rule = "anti_windup" in r3.REGISTRY[job[2]].params
        assert (key in printed) == has_rule, key
        if has_rule:
            p = printed[key]
            assert p[3] == {**job[3], "anti_windup": "off"}
            assert p[:3] == job[:3] and p[4:] == job[4:]
    claims = [{"claim": "(a1) x", "holds": False}, {"claim": "(a2) y", "holds": True}]
    printed_claims = [{"claim": "(a1) x", "holds": False}, {"claim": "(a2) y", "holds": False}]
    table = r3.printed_table(claims, printed_claims)
    assert table[2:] == [
        "| (a1) | does not hold | does not hold | no |",
        "| (a2) | does not hold | holds | **moved** |",
    ]
