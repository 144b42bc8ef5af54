"""The judge: a declared claim run at its nominal condition and over its held-out family
(one batch with per-simulation parameters; sizing keys give one batch per model, as
`engine.runner.run_scenario` does), the statistic's interval at the nominal condition, the
family's share with its interval, the negative control, and the three-valued verdict.

What a verdict means (the declared reading of the paper's "errors ... very rarely exceeded
one bit error", section 4): HOLDS when the 95% interval of the statistic at the nominal
condition lies on the passing side of the threshold AND the 95% Clopper-Pearson interval of
the share of held-out conditions where the statistic passes lies at or above
`family_share` (default 0.9: "very rarely fails" read as "fails in at most 1 condition in
10"); FAILS when the nominal interval lies on the failing side OR the family's interval
lies below `family_share`; UNDECIDED otherwise, and UNDECIDED when a declared negative
control is not found to FAIL ("control not rejected").

A run that diverged or lost tracking fails its condition whatever its statistic; a
statistic the engine leaves NaN (no samples in its window) does not pass.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.studies.claims import stats
from rimp_arm.studies.claims.declare import RESULT_LAYOUT, Claim, Statistic

#: --quick judges at most this many held-out conditions (the scenario and its events are
#: unchanged: fewer conditions, so wider intervals and more UNDECIDED)
QUICK_CONDITIONS = 4

#: held-out conditions per batch: the sweeps' chunk (on the throughput plateau of a
#: MuJoCo Batch, `studies.sweep.DEFAULT_CHUNK`); each simulation equals its single run
CHUNK = 64

Echo = Callable[[str], None]


# --------------------------------------------------------------------------- statistics


def worst(op: str, values: list[float]) -> tuple[float, int]:
    """(the value of the joint least favourable to the claim, its index): the smallest
    for at_least, the largest for at_most; NaN if any joint has none."""
    v = np.asarray(values, dtype=float)
    if v.size == 0 or not np.isfinite(v).all():
        return math.nan, -1
    j = int(np.argmin(v) if op == "at_least" else np.argmax(v))
    return float(v[j]), j


def engine_values(stat: Statistic, m: Mapping[str, Any]) -> list[float]:
    """The statistic per joint as the engine's metrics dict of one simulation holds it
    (`RunResult.per_sim[i]`): joints.<joint>.<metric>[_after_settle], or
    events.<i>.<before|after>.<metric>; NaN where the engine has none."""
    if stat.window in ("run", "after_settle"):
        name = stat.metric + ("_after_settle" if stat.window == "after_settle" else "")
        return [float(d.get(name, math.nan)) for d in m["joints"].values()]
    w = m["events"][stat.event][stat.window.removesuffix("_event")]
    if not w.get("n"):
        return [math.nan] * len(m["joints"])
    return [float(x) for x in w[stat.metric]]


def window_mask(stat: Statistic, t: np.ndarray, scn: Mapping[str, Any]) -> np.ndarray:
    """The sampling instants t_k (s) the statistic is judged over, as the engine selects
    them (`engine.results.Metrics.metrics` and `_event_windows`)."""
    from rimp_arm.config.scenario import MIN_SAMPLES

    if stat.window == "run":
        return np.ones(len(t), dtype=bool)
    if stat.window == "after_settle":
        after = t > scn["metrics"]["settle"]
        return after if after.sum() >= MIN_SAMPLES else np.zeros_like(after)
    t_e, window = scn["events"][stat.event]["t"], scn["metrics"]["window"]
    if stat.window == "before_event":
        return (t > t_e - window) & (t <= t_e)
    return (t > t_e) & (t <= t_e + window)


def series(stat: Statistic, res: Any, i: int, m: Mapping[str, Any], scn: Any) -> np.ndarray | None:
    """The per-instant series the statistic is made of, (n, joints), over its window:
    r - psi in LSB (`RunResult.err_lsb`), or y - psi in LSB for rms_model_error_lsb; None
    for a figure of the 1 kHz steps, which a run does not keep per step."""
    mask = window_mask(stat, res.t, scn)
    if stat.metric in ("within_1lsb", "max_abs_error_lsb", "rms_error_lsb", "rms_error_rad"):
        return res.err_lsb[i][mask]
    if stat.metric == "rms_model_error_lsb" and "y" in res.internals:
        return ((res.internals["y"][i] - res.psi[i]) / m["lsb_rad"])[mask]
    return None


def per_joint(stat: Statistic, x: np.ndarray, lsb_rad: float = 1.0) -> list[float]:
    """The statistic per joint of a series x (n, joints), computed with the engine's own
    expressions (so the point estimate is the engine's figure to the last bit)."""
    if x.shape[0] == 0:
        return [math.nan] * x.shape[1]
    if stat.window.endswith("_event"):  # `engine.results._window_stats`
        e = x[None]
        a = np.abs(e)
        if stat.metric == "within_1lsb":
            return [float(v) for v in (a <= 1.0).mean(axis=(0, 1))]
        if stat.metric == "max_abs_error_lsb":
            return [float(v) for v in a.max(axis=(0, 1))]
        return [float(v) for v in np.sqrt((e**2).mean(axis=(0, 1)))]
    out = []
    for j in range(x.shape[1]):  # `engine.results.JOINT_METRICS`
        e = x[:, j]
        if stat.metric == "within_1lsb":
            out.append(float((np.abs(e) <= 1.0).mean()))
        elif stat.metric == "max_abs_error_lsb":
            out.append(float(np.abs(e).max()))
        elif stat.metric == "rms_error_rad":
            out.append(float(np.sqrt((e**2).mean()) * lsb_rad))
        else:  # rms_error_lsb, rms_model_error_lsb
            out.append(float(np.sqrt((e**2).mean())))
    return out


def failed(m: Mapping[str, Any]) -> str:
    """Why a simulation does not count as passing whatever its statistic ("" if it ran)."""
    if m.get("diverged"):
        return "diverged"
    if m.get("lost_tracking"):
        return "lost tracking"
    return ""


# --------------------------------------------------------------------------- results


@dataclass
class Judgement:
    """A claim judged under one law and set of overrides (the claim's own, or its
    control's): the nominal condition's statistic with its interval and side, and the
    family's conditions, share and interval."""

    verdict: str
    nominal: dict[str, Any]
    family: dict[str, Any]


@dataclass
class ClaimResult:
    """What `rimp-arm judge` reports of one claim (and keeps, as JSON, for --resume)."""

    name: str
    key: str
    declaration: dict[str, Any]
    quick: bool
    verdict: str
    reason: str
    judgement: Judgement
    control: Judgement | None = None
    notes: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    layout: int = RESULT_LAYOUT

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> ClaimResult:
        d = dict(d)
        d["judgement"] = Judgement(**d["judgement"])
        if d.get("control") is not None:
            d["control"] = Judgement(**d["control"])
        return cls(**d)


# --------------------------------------------------------------------------- the judge


def conditions(claim: Claim, quick: bool) -> int:
    """How many held-out conditions are judged: the declared number, at most
    QUICK_CONDITIONS with --quick."""
    return min(claim.family.conditions, QUICK_CONDITIONS) if quick else claim.family.conditions


def nominal_interval(claim: Claim, res: Any, m: Mapping[str, Any], scn: Any) -> dict[str, Any]:
    """The statistic at the nominal condition (the engine's figure, worst joint), its 95%
    interval and where that lies against the threshold: `stats.share_interval` for a share
    of instants, `stats.bootstrap_interval` for an RMS; a maximum or a figure of the 1 kHz
    steps has none (`stats.side_without_interval`)."""
    stat, thr = claim.statistic, claim.threshold
    value, j = worst(thr.op, engine_values(stat, m))
    joints = list(m["joints"])
    out: dict[str, Any] = {
        "value": value,
        "joint": joints[j] if j >= 0 else None,
        "lo": math.nan,
        "hi": math.nan,
        "method": "",
        "block": None,
        "n": 0,
        "problem": failed(m),
    }
    if out["problem"]:
        out["method"] = f"none: the run {out['problem']}"
        out["side"] = "fail"
        return out
    x = series(stat, res, 0, m, scn)
    if x is None or stat.metric == "max_abs_error_lsb":
        why = "a maximum (no bootstrap)" if x is not None else "a figure of the 1 kHz steps"
        out["method"] = f"none: {why}; decided only {stats.FAR:.0%} of the threshold from it"
        out["n"] = 0 if x is None else len(x)
        out["side"] = stats.side_without_interval(thr.op, value, thr.value)
        return out
    # the bootstrap's own stream of the claim's seed (the draws have the first)
    rng = np.random.default_rng(np.random.SeedSequence(claim.seed).spawn(2)[1])
    if stat.metric == "within_1lsb":  # a share of instants: resample the indicator
        iv = stats.share_interval(np.abs(x) <= 1.0, thr.op, seed=rng)
    else:  # an RMS: resample the errors, blocks as long as the dependence of e^2
        lsb = float(m["lsb_rad"])

        def statistic(d: np.ndarray) -> float:
            return worst(thr.op, per_joint(stat, d, lsb))[0]

        iv = stats.bootstrap_interval(x, statistic, seed=rng, block_series=x**2)
    out.update(lo=iv.lo, hi=iv.hi, method=iv.method, block=iv.block, n=iv.n)
    if iv.value != value and not (math.isnan(iv.value) and math.isnan(value)):
        out["problem"] = f"internal: the series gives {iv.value!r}, the engine {value!r}"
    out["side"] = stats.side(thr.op, iv.lo, iv.hi, thr.value)
    return out


def _timestep(claim: Claim, overrides: Mapping[str, Any]) -> float:
    from rimp_arm.config.scenario import scenario_timestep

    return scenario_timestep(claim.scenario, overrides)


def judge_under(
    claim: Claim, law: str, overrides: Mapping[str, Any], n: int, echo: Echo, label: str
) -> Judgement:
    """Judge the claim with `law` and `overrides`: the nominal condition, then the first n
    held-out conditions in batches of at most CHUNK (one per model where sizing keys are
    drawn, `engine.runner.run_scenario`)."""
    from rimp_arm.engine.loading import load_batch, load_for_run
    from rimp_arm.engine.runner import run_scenario

    t0 = time.perf_counter()
    scn = load_for_run(claim.scenario, {**overrides, "scenario.nsim": 1}, law)
    res = run_scenario(scn)
    m = res.per_sim[0]
    nominal = nominal_interval(claim, res, m, scn)
    echo(
        f"  {label}nominal: {_fmt(nominal['value'])} [{_fmt(nominal['lo'])}, "
        f"{_fmt(nominal['hi'])}] ({time.perf_counter() - t0:.1f} s)"
    )
    draws = claim.family.draw(n, _timestep(claim, overrides))
    t0 = time.perf_counter()
    if draws:
        per_sim = []
        for a in range(0, n, CHUNK):  # batches of at most CHUNK conditions, in order
            part = {k: v[a : a + CHUNK] for k, v in draws.items()}
            per_sim += run_scenario(load_batch(claim.scenario, overrides, law, part)).per_sim
            if n > CHUNK:
                echo(f"  {label}family: {len(per_sim)} of {n} conditions run")
    else:  # nothing drawn: every condition is the nominal one (runs are deterministic)
        per_sim = [m] * n
    thr = claim.threshold
    rows = []
    for i, mi in enumerate(per_sim):
        v, j = worst(thr.op, engine_values(claim.statistic, mi))
        problem = failed(mi) or ("" if math.isfinite(v) else "no samples in the window")
        holds = not problem and stats.passes(thr.op, v, thr.value)
        rows.append(
            {
                "values": {k: vals[i] for k, vals in draws.items()},
                "value": v,
                "joint": list(mi["joints"])[j] if j >= 0 else None,
                "holds": holds,
                "problem": problem,
            }
        )
    # conditions drawn alike are one condition (runs are deterministic): the share is over
    # the distinct ones, so no family (or a narrow integer one) cannot pass for a wide one
    distinct: dict[str, bool] = {}
    for r in rows:
        distinct.setdefault(repr(sorted(r["values"].items())), r["holds"])
    k, n_distinct = sum(distinct.values()), len(distinct)
    lo, hi = stats.clopper_pearson(k, n_distinct)
    fam = {
        "k": k,
        "n": n_distinct,
        "drawn": n,
        "share": k / n,
        "lo": lo,
        "hi": hi,
        "side": stats.family_side(lo, hi, claim.family_share),
        "conditions": rows,
    }
    echo(
        f"  {label}family: {k} of {n_distinct} distinct conditions pass"
        + (f" ({n} drawn)" if n_distinct != n else "")
        + f", share [{lo:.3f}, {hi:.3f}] "
        f"({time.perf_counter() - t0:.1f} s)"
    )
    return Judgement(stats.decide(nominal["side"], fam["side"]), nominal, fam)


def judge_claim(claim: Claim, quick: bool = False, echo: Echo | None = None) -> ClaimResult:
    """Judge one claim (its control too, on the same conditions); returns its result."""
    echo = echo or (lambda s: None)
    t0 = time.perf_counter()
    n = conditions(claim, quick)
    main = judge_under(claim, claim.law, claim.overrides, n, echo, "")
    control = None
    if claim.control is not None:
        from rimp_arm.studies.claims.declare import control_overrides

        c = claim.control
        over = control_overrides(claim.overrides, c.overrides, c.law or claim.law)
        control = judge_under(claim, c.law or claim.law, over, n, echo, "control ")
    verdict, reason = stats.with_control(main.verdict, control.verdict if control else None)  # type: ignore[arg-type]
    notes = list(claim.notes)
    need = stats.conditions_needed(claim.family_share)
    if n < need:
        notes.append(
            f"{n} conditions can show a share of at most {stats.most_conditions_show(n):.3f} "
            f"(all passing): HOLDS needs at least {need} at family_share {claim.family_share:g}"
        )
    for what, jd in (("nominal", main), ("control", control)):
        if jd is not None and jd.nominal["problem"].startswith("internal"):
            notes.append(f"{what}: {jd.nominal['problem']}")
    return ClaimResult(
        name=claim.name,
        key=claim.key(quick),
        declaration=claim.declaration(),
        quick=quick,
        verdict=verdict,
        reason=reason,
        judgement=main,
        control=control,
        notes=notes,
        wall_s=time.perf_counter() - t0,
    )


def _fmt(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.4g}"


# --------------------------------------------------------------------------- kept results


def result_path(folder: Path, claim: Claim, quick: bool) -> Path:
    """Where a claim's result is kept: claims/<slug>-<hash of its declaration>.json."""
    return folder / f"{claim.slug()}-{claim.key(quick)}.json"


def load_result(path: Path, key: str) -> ClaimResult | None:
    """A kept result, or None if there is none or it is of another declaration/layout."""
    try:
        d = json.loads(path.read_text())
        if d.get("key") != key or d.get("layout") != RESULT_LAYOUT:
            return None
        return ClaimResult.from_json(d)
    except (OSError, ValueError, TypeError, KeyError):
        return None
