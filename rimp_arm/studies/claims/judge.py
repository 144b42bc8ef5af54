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
lies below `family_share`; UNDECIDED otherwise, and UNDECIDED for a claim that would
HOLD when a declared negative control is not found to FAIL ("control not rejected").

A relative claim ([claim.relative_to]) judges the ratio of its run's statistic to the
reference run's, joint by joint, at the same condition; its control may be the comparison
reversed (`swap`), judged on the same runs.

A run that diverged or lost tracking fails its condition whatever its statistic; a
statistic the engine leaves NaN (no samples in its window) does not pass.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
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
    for at_least, the largest for at_most; NaN if any joint has none (a ratio's x / 0 is
    +inf, a figure)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0 or np.isnan(v).any():
        return math.nan, -1
    j = int(np.argmin(v) if op == "at_least" else np.argmax(v))
    return float(v[j]), j


def pick(op: str, rule: str, values: list[float], names: list[str]) -> tuple[float, int]:
    """(the value that decides, its joint's index) under the statistic's `joints` rule:
    "worst" (`worst`); "most": the joint at rank n // 2 from the most favourable (the
    claim holds on more than half the joints iff it holds there); "any": the most
    favourable joint (the claim holds on at least one joint: the converse of "worst"); a
    joint without a figure ranked least favourable; a joint's name: that joint (NaN if it
    has no figure)."""
    if rule == "worst":
        return worst(op, values)
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return math.nan, -1
    if rule in ("most", "any"):
        bad = -np.inf if op == "at_least" else np.inf
        ranked = np.where(np.isnan(v), bad, v)
        order = np.argsort(-ranked if op == "at_least" else ranked, kind="stable")
        j = int(order[v.size // 2 if rule == "most" else 0])
    else:
        j = names.index(rule)
    return (float(v[j]), j) if not math.isnan(v[j]) else (math.nan, -1)


def ratio(num: list[float], den: list[float]) -> list[float]:
    """Joint by joint num / den, the figure of a relative claim; x / 0 is inf for x > 0
    (infinitely worse than a perfect reference) and NaN for 0 / 0 (no figure)."""
    a, b = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(b != 0, a / np.where(b != 0, b, 1.0), np.where(a > 0, np.inf, np.nan))
    return [float(x) for x in r]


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
    them (`engine.results.Metrics.metrics` and `_event_windows`); a window (t0, t1):
    t0 < t_k <= t1."""
    from rimp_arm.config.scenario import MIN_SAMPLES

    if isinstance(stat.window, tuple):
        return (t > stat.window[0]) & (t <= stat.window[1])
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
    if str(stat.window).endswith("_event"):  # `engine.results._window_stats`
        e = x[None]
        a = np.abs(e)
        if stat.metric == "within_1lsb":
            return [float(v) for v in (a <= 1.0).mean(axis=(0, 1))]
        if stat.metric == "max_abs_error_lsb":
            return [float(v) for v in a.max(axis=(0, 1))]
        rms = np.sqrt((e**2).mean(axis=(0, 1)))
        return [float(v) for v in (rms * lsb_rad if stat.metric == "rms_error_rad" else rms)]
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


@dataclass
class Sample:
    """One simulation's figure of a statistic: the value per joint ([x] for a figure of
    the run), the joints' names, and why it does not count ("" if it ran)."""

    values: list[float]
    joints: list[str]
    problem: str = ""


@dataclass
class Side:
    """A law's runs for a claim, as the judge keeps them: the nominal condition's sample
    and per-instant series (the interval's input; None for a figure of the 1 kHz steps),
    and each held-out condition's sample, drawn values and scenario."""

    nominal: Sample
    series: np.ndarray | None
    lsb_rad: float
    family: list[Sample]
    values: list[dict[str, Any]]
    scenarios: list[str]
    #: the sampling instants (s) of the nominal series: a comparison is paired only on
    #: the same instants
    times: np.ndarray | None = None


def sample(stat: Statistic, res: Any, i: int, m: Mapping[str, Any], scn: Any) -> Sample:
    """The statistic of simulation i of a run (scn: that simulation's scenario, whose
    event times it may draw): the engine's figure where the engine computes it, else the
    judge's from the series (`per_joint`, the engine's expressions)."""
    from rimp_arm.studies.claims.declare import RUN_METRICS

    joints = list(m["joints"])
    if stat.metric in RUN_METRICS:
        return Sample([float(m[stat.metric])], ["(run)"], failed(m))
    if not stat.from_series:
        return Sample(engine_values(stat, m), joints, failed(m))
    x = series(stat, res, i, m, scn)
    vals = [math.nan] * len(joints) if x is None else per_joint(stat, x, float(m["lsb_rad"]))
    return Sample(vals, joints, failed(m))


#: sides kept for the claims judged next in this process (a reference shared by several
#: claims, e.g. the fixed law (6) every adaptive law of (c) is compared with, runs once)
_KEPT: dict[str, dict[Statistic, Side]] = {}
_KEEP = 8


def run_side(
    claim: Claim,
    law: str,
    extra: Mapping[str, Any],
    stats_: Sequence[Statistic],
    n: int,
    echo: Echo,
    label: str,
) -> dict[Statistic, Side]:
    """Run `law` for the claim (`Claim.runs_of(law, extra)`): the nominal condition, then
    the first n held-out conditions, each path of the family in batches of at most CHUNK
    (one per model where sizing keys are drawn, `engine.runner.run_scenario`); the
    statistics' samples of every run."""
    from rimp_arm.engine.loading import load_batch, load_for_run
    from rimp_arm.engine.runner import run_scenario
    from rimp_arm.studies.claims.declare import RUN_METRICS, split

    over = claim.runs_of(law, extra)
    key = json.dumps(
        [claim.scenario, repr(claim.family), claim.nominal, law, over, n],
        sort_keys=True,
        default=repr,
    )
    kept = _KEPT.get(key, {})
    if all(st in kept for st in stats_):
        echo(f"  {label}runs: as for an earlier claim (the same law, keys and conditions)")
        return kept
    t0 = time.perf_counter()
    scn = load_for_run(claim.scenario, {**over, **claim.nominal, "scenario.nsim": 1}, law)
    res = run_scenario(scn)
    m = res.per_sim[0]
    nominal = {st: sample(st, res, 0, m, scn) for st in stats_}
    run_figure = {st: st.metric in RUN_METRICS for st in stats_}
    nominal_series = {st: None if run_figure[st] else series(st, res, 0, m, scn) for st in stats_}
    nominal_times = {
        st: None if run_figure[st] else res.t[window_mask(st, res.t, scn)] for st in stats_
    }
    echo(f"  {label}nominal: run ({time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    fam: dict[int, dict[Statistic, Sample]] = {}
    values: dict[int, dict[str, Any]] = {}
    where: dict[int, str] = {}
    for name, (idx, draws) in split(claim.family, claim.scenario, n, over).items():
        for pos, i in enumerate(idx):
            where[i] = name
            values[i] = {k: v[pos] for k, v in draws.items()}
        if not idx:
            continue
        if not draws:  # nothing drawn: every condition of this path alike (deterministic)
            if name == claim.scenario:
                one = nominal
            else:
                sc = load_for_run(name, {**over, "scenario.nsim": 1}, law)
                r = run_scenario(sc)
                one = {st: sample(st, r, 0, r.per_sim[0], sc) for st in stats_}
            fam.update({i: one for i in idx})
            continue
        for a in range(0, len(idx), CHUNK):  # batches of at most CHUNK conditions, in order
            part = {k: v[a : a + CHUNK] for k, v in draws.items()}
            sc = load_batch(name, over, law, part)
            r = run_scenario(sc)
            for b, mi in enumerate(r.per_sim):
                i = idx[a + b]
                fam[i] = {st: sample(st, r, b, mi, sc[b]) for st in stats_}
            if n > CHUNK:
                echo(f"  {label}family: {len(fam)} of {n} conditions run")
    echo(f"  {label}family: {n} conditions run ({time.perf_counter() - t0:.1f} s)")
    sides = {
        st: Side(
            nominal[st], nominal_series[st], float(m["lsb_rad"]),
            [fam[i][st] for i in range(n)], [values[i] for i in range(n)],
            [where[i] for i in range(n)], nominal_times[st],
        )
        for st in stats_
    }  # fmt: skip
    while len(_KEPT) >= _KEEP:
        _KEPT.pop(next(iter(_KEPT)))
    _KEPT[key] = {**kept, **sides}
    return sides


def figure(claim: Claim, num: Sample, den: Sample | None) -> tuple[float, str | None, str, str]:
    """(the value that decides, its joint, why the condition does not count, a note): the
    statistic, or its ratio to the reference's, under the `joints` rule. In a comparison
    of errors where one of the two runs diverged or lost tracking, that run is infinitely
    worse: the ratio is +inf (the claim's run failed) or 0 (the reference's), judged
    against the threshold like any ratio, the note saying so; both failed: no figure."""
    from rimp_arm.studies.claims.declare import ERROR_METRICS

    if (
        den is not None
        and bool(num.problem) != bool(den.problem)
        and claim.statistic.metric in ERROR_METRICS
    ):
        mine = bool(num.problem)
        note = f"the {'claim' if mine else 'reference'}'s run {num.problem or den.problem}"
        return (math.inf if mine else 0.0), None, "", note
    problem = num.problem or (den.problem if den is not None else "")
    vals = num.values if den is None else ratio(num.values, den.values)
    v, j = pick(claim.threshold.op, claim.statistic.joints, vals, num.joints)
    joint = num.joints[j] if j >= 0 and num.joints != ["(run)"] else None
    return v, joint, problem, ""


def nominal_interval(claim: Claim, num: Side, den: Side | None, seed: int) -> dict[str, Any]:
    """The statistic at the nominal condition (worst joint, or as `joints` says; a ratio
    for a relative claim), its 95% interval and where that lies against the threshold:
    `stats.share_interval` for a share of instants, `stats.bootstrap_interval` for an RMS
    (of a ratio: both runs' instants resampled together where they are the same instants,
    `stats.ratio_interval` where they are two windows); a maximum or a figure of the 1 kHz
    steps has none (`stats.side_without_interval`)."""
    stat, thr = claim.statistic, claim.threshold
    value, joint, problem, note = figure(claim, num.nominal, den.nominal if den else None)
    out: dict[str, Any] = {
        "value": value, "joint": joint, "lo": math.nan, "hi": math.nan, "method": "",
        "block": None, "n": 0, "problem": problem,
    }  # fmt: skip
    if note:
        out["method"] = f"none: {note} (infinitely worse)"
        out["side"] = "pass" if stats.passes(thr.op, value, thr.value) else "fail"
        return out
    if problem:
        out["method"] = f"none: the run {problem}"
        out["side"] = "fail"
        return out
    x, y = num.series, den.series if den is not None else None
    if x is None or (den is not None and y is None) or stat.metric == "max_abs_error_lsb":
        why = "a maximum (no bootstrap)" if x is not None else "a figure of the 1 kHz steps"
        out["method"] = f"none: {why}; decided only {stats.FAR:.0%} of the threshold from it"
        out["n"] = 0 if x is None else len(x)
        out["side"] = stats.side_without_interval(thr.op, value, thr.value)
        return out
    # the bootstrap's own stream of the claim's seed (the draws have the first)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
    names = num.nominal.joints

    def decide(vals: list[float]) -> float:
        return pick(thr.op, stat.joints, vals, names)[0]

    if stat.metric == "within_1lsb":  # a share of instants: resample the indicator
        iv = stats.share_interval(
            np.abs(x) <= 1.0, thr.op, seed=rng,
            pick=lambda shares: pick(thr.op, stat.joints, list(shares), names)[1],
        )  # fmt: skip
    elif den is None:  # an RMS: resample the errors, blocks as long as the dependence of e^2
        iv = stats.bootstrap_interval(
            x, lambda d: decide(per_joint(stat, d, num.lsb_rad)), seed=rng, block_series=x**2
        )
    elif (
        claim.relative_to.window is None  # type: ignore[union-attr]
        and num.times is not None
        and den.times is not None
        and np.array_equal(num.times, den.times)
    ):
        k = x.shape[1]  # the same instants of two runs: resampled together (paired)
        both = np.hstack([x, y])
        iv = stats.bootstrap_interval(
            both,
            lambda d: decide(
                ratio(
                    per_joint(stat, d[:, :k], num.lsb_rad), per_joint(stat, d[:, k:], den.lsb_rad)
                )
            ),
            seed=rng,
            block_series=both**2,
        )
        iv = stats.Interval(iv.value, iv.lo, iv.hi, "paired " + iv.method, iv.block, iv.n)
    else:  # two windows (or two sampling grids): each resampled on its own
        iv = stats.ratio_interval(
            x, y,
            lambda d: per_joint(stat, d, num.lsb_rad),
            lambda d: per_joint(claim.relative_to.statistic(stat), d, den.lsb_rad),  # type: ignore[union-attr]
            lambda a, b: decide(ratio(a, b)),
            seed=rng,
        )  # fmt: skip
    out.update(lo=iv.lo, hi=iv.hi, method=iv.method, block=iv.block, n=iv.n)
    if iv.value != value and not (math.isnan(iv.value) and math.isnan(value)):
        out["problem"] = f"internal: the series gives {iv.value!r}, the engine {value!r}"
    out["side"] = stats.side(thr.op, iv.lo, iv.hi, thr.value)
    return out


def judgement(claim: Claim, num: Side, den: Side | None, label: str, echo: Echo) -> Judgement:
    """The claim judged on the runs of `num` (against those of `den` for a relative
    claim): the nominal interval, the family's conditions, share and interval."""
    nominal = nominal_interval(claim, num, den, claim.seed)
    echo(
        f"  {label}nominal: {_fmt(nominal['value'])} [{_fmt(nominal['lo'])}, {_fmt(nominal['hi'])}]"
    )
    thr = claim.threshold
    rows = []
    for i, a in enumerate(num.family):
        v, joint, problem, note = figure(claim, a, den.family[i] if den is not None else None)
        problem = problem or ("" if not math.isnan(v) else "no figure (no samples in the window)")
        rows.append(
            {
                "values": num.values[i],
                "value": v,
                "joint": joint,
                "holds": not problem and stats.passes(thr.op, v, thr.value),
                "problem": problem,
            }
            | ({"note": note} if note else {})
            | ({"scenario": num.scenarios[i]} if claim.family.scenarios else {})
        )
    # conditions drawn alike are one condition (runs are deterministic): the share is over
    # the distinct ones, so no family (or a narrow integer one) cannot pass for a wide one
    distinct: dict[str, bool] = {}
    for r in rows:
        distinct.setdefault(repr([r.get("scenario"), sorted(r["values"].items())]), r["holds"])
    k, n_distinct = sum(distinct.values()), len(distinct)
    lo, hi = stats.clopper_pearson(k, n_distinct)
    n = len(rows)
    fam = {
        "k": k, "n": n_distinct, "drawn": n, "share": k / n, "lo": lo, "hi": hi,
        "side": stats.family_side(lo, hi, claim.family_share), "conditions": rows,
    }  # fmt: skip
    echo(
        f"  {label}family: {k} of {n_distinct} distinct conditions pass"
        + (f" ({n} drawn)" if n_distinct != n else "")
        + f", share [{lo:.3f}, {hi:.3f}]"
    )
    return Judgement(stats.decide(nominal["side"], fam["side"]), nominal, fam)


def judge_claim(claim: Claim, quick: bool = False, echo: Echo | None = None) -> ClaimResult:
    """Judge one claim (its control too, on the same conditions); returns its result."""
    echo = echo or (lambda s: None)
    t0 = time.perf_counter()
    n = conditions(claim, quick)
    stat, ref = claim.statistic, claim.relative_to
    own = [stat] + ([ref.statistic(stat)] if ref is not None and ref.same_run() else [])
    mine = run_side(claim, claim.law, {}, own, n, echo, "")
    den = None
    if ref is not None:
        rstat = ref.statistic(stat)
        den = (
            mine[rstat]
            if ref.same_run()
            else run_side(
                claim, ref.law or claim.law, ref.overrides, [rstat], n, echo, "reference "
            )[rstat]
        )
    main = judgement(claim, mine[stat], den, "", echo)
    control = None
    c = claim.control
    if c is not None and c.swap:  # the reversed comparison, on the same runs
        control = judgement(claim, den, mine[stat], "control (swapped) ", echo)  # type: ignore[arg-type]
    elif c is not None:
        # a reference that is another window of the claim's run is the control's run too
        same = ref is not None and ref.same_run()
        want = own if same else [stat]
        side = run_side(claim, c.law or claim.law, c.overrides, want, n, echo, "control ")
        cden = side[ref.statistic(stat)] if same else den  # type: ignore[union-attr]
        control = judgement(claim, side[stat], cden, "control ", echo)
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
