"""The judge's statistics: the interval of a statistic at the nominal condition (a block
bootstrap of its sampling instants), the interval of a share of conditions
(Clopper-Pearson), and the three-valued verdict. Pure functions of numbers: tested on
synthetic inputs (tests/test_judge.py).

Sampling instants are autocorrelated: a law's error at t_k and at t_{k+1} 50 ms later are
nearly the same, so 220 instants are far fewer than 220 independent trials, and a binomial
interval of "share within 1 LSB" is too narrow (issue 28: a margin of 0.5 points against a
binomial error of +-1.5 points alone). The interval here resamples whole blocks of
consecutive instants, all joints together.

Why the circular block bootstrap (`arch.bootstrap.CircularBlockBootstrap`) and not the
stationary one: both are consistent for the mean of a weakly dependent series; the
circular one uses blocks of one fixed length, wrapped around the end so that every instant
is drawn equally often (no end effect), and its variance estimate has the smaller mean
squared error at its optimal block length (Lahiri 1999; Politis & White 2004, whose
estimate `arch.bootstrap.optimal_block_length` gives); the stationary bootstrap's random
block lengths add variance and buy only stationarity of the resample, which a share does
not need.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

#: bootstrap resamples, and the confidence level of every interval
REPS = 2000
LEVEL = 0.95
#: a statistic without an interval (a maximum, a 1 kHz figure) is decided at the nominal
#: condition only when it is this far (relative to the threshold) on one side of it
FAR = 0.25

Side = Literal["pass", "fail", "straddle"]
Verdict = Literal["HOLDS", "FAILS", "UNDECIDED"]


def passes(op: str, value: float, threshold: float) -> bool:
    """Whether a value meets the threshold: at_least: value >= threshold; at_most:
    value <= threshold. NaN meets none. Every comparison of the judge goes through here."""
    if op == "at_least":
        return bool(value >= threshold)
    if op == "at_most":
        return bool(value <= threshold)
    raise ValueError(f"op {op!r}: allowed: at_least, at_most")


def side(op: str, lo: float, hi: float, threshold: float) -> Side:
    """Where an interval [lo, hi] lies: entirely on the passing side of the threshold,
    entirely on the failing side, or across it (or NaN: undetermined)."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "straddle"
    if passes(op, lo, threshold) and passes(op, hi, threshold):
        return "pass"
    if not passes(op, lo, threshold) and not passes(op, hi, threshold):
        return "fail"
    return "straddle"


def side_without_interval(op: str, value: float, threshold: float) -> Side:
    """A statistic without an interval: decided only when FAR from the threshold (its
    value at least FAR x |threshold| beyond it, on either side), else straddling."""
    if not math.isfinite(value):
        return "straddle"
    margin = FAR * abs(threshold) if threshold != 0 else FAR
    return side(op, value - margin, value + margin, threshold)


@dataclass(frozen=True)
class Interval:
    """A point estimate and its 95% interval; method says how it was obtained; block is
    the bootstrap's block length (sampling instants), n the instants resampled."""

    value: float
    lo: float
    hi: float
    method: str
    block: int | None = None
    n: int = 0


#: the fewest instants a block length is estimated from (arch's optimal_block_length needs
#: 11 rows): a shorter window has no interval, and its claim is undecided there
MIN_ROWS = 11


def block_length(series: np.ndarray) -> int | None:
    """The circular bootstrap's block length for a (n, m) series (n instants, m joints):
    the largest of the columns' Politis-White estimates (the longest dependence of any
    joint), rounded up, between 1 and n // 3 (at least three blocks per resample); None
    when every column is constant (nothing to resample)."""
    from arch.bootstrap import optimal_block_length

    x = np.asarray(series, dtype=float).reshape(len(series), -1)
    varying = [j for j in range(x.shape[1]) if np.ptp(x[:, j]) > 0]
    if not varying:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        est = optimal_block_length(x[:, varying])["circular"].to_numpy(float)
    est = est[np.isfinite(est)]
    b = math.ceil(est.max()) if est.size else 1
    return int(min(max(b, 1), max(1, len(x) // 3)))


def bootstrap_interval(
    series: np.ndarray,
    statistic: Callable[[np.ndarray], float],
    *,
    seed: int | np.random.Generator = 0,
    reps: int = REPS,
    block_series: np.ndarray | None = None,
) -> Interval:
    """statistic(series) with a 95% percentile interval from `reps` circular block
    bootstrap resamples of the rows of series ((n, m): instants x joints, resampled
    together), the block length from `block_length` of block_series (default series: the
    per-instant terms the statistic averages, e.g. e^2 for an RMS). The percentile interval
    (not the basic one) stays within the statistic's range (a share within [0, 1]); it is
    widened to hold the point estimate where it misses it (a worst-joint minimum is biased
    low in resamples: the widening is the conservative side). A block_series whose every
    column is constant has nothing to resample: the interval is the point."""
    from arch.bootstrap import CircularBlockBootstrap

    x = np.asarray(series, dtype=float)
    x = x.reshape(len(x), -1)
    value = float(statistic(x))
    n = len(x)
    if n < MIN_ROWS or not math.isfinite(value):
        why = f"none (fewer than {MIN_ROWS} sampling instants in the window)"
        return Interval(value, math.nan, math.nan, why, None, n)
    b = block_length(x if block_series is None else block_series)
    if b is None:
        return Interval(value, value, value, "constant series (the point)", None, n)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    bs = CircularBlockBootstrap(b, x, seed=rng)
    vals = bs.apply(lambda d: np.atleast_1d(statistic(d)), reps).ravel()
    alpha = 1 - LEVEL
    lo, hi = (float(v) for v in np.quantile(vals, [alpha / 2, 1 - alpha / 2]))
    method = f"circular block bootstrap, block {b} instants, {reps} resamples, percentile"
    return Interval(value, min(lo, value), max(hi, value), method, b, n)


def share_interval(
    indicator: np.ndarray,
    op: str,
    *,
    seed: int | np.random.Generator = 0,
    reps: int = REPS,
    pick: Callable[[np.ndarray], int] | None = None,
) -> Interval:
    """The worst joint's share of instants (indicator (n, joints) of 0/1, e.g. |e| <= 1
    LSB; worst: the smallest share for op at_least, the largest for at_most; `pick`: the
    index of the deciding joint given the shares, another rule) with its 95% interval:
    `bootstrap_interval` of the indicator, its block length estimated on the indicator
    itself.

    A joint whose indicator never changes in the window (every instant within 1 LSB, or
    none) gives a resample nothing to vary: where that joint decides, the interval is
    widened to hold the Clopper-Pearson interval of its share over n / b effective trials,
    b = ceil(n^(1/3)) (the rate at which the optimal block length grows: a stated rule,
    there being nothing to estimate it from)."""
    ind = np.asarray(indicator, dtype=float)
    ind = ind.reshape(len(ind), -1)

    def deciding(shares: np.ndarray) -> int:
        if pick is not None:
            return pick(shares)
        return int(np.argmin(shares) if op == "at_least" else np.argmax(shares))

    def worst(d: np.ndarray) -> float:
        shares = d.mean(axis=0)
        return float(shares[deciding(shares)])

    iv = bootstrap_interval(ind, worst, seed=seed, reps=reps)
    n = len(ind)
    if n < MIN_ROWS or not math.isfinite(iv.value):
        return iv
    shares = ind.mean(axis=0)
    j = deciding(shares)
    if np.ptp(ind[:, j]) > 0:
        return iv
    b = math.ceil(n ** (1 / 3))
    neff = max(1, n // b)
    lo, hi = clopper_pearson(int(round(shares[j] * neff)), neff)
    method = ("" if iv.block is None else iv.method + "; ") + (
        f"the deciding joint's indicator is constant: Clopper-Pearson over n/b = {neff} "
        f"effective trials (b = ceil(n^(1/3)) = {b})"
    )
    return Interval(iv.value, min(iv.lo, lo), max(iv.hi, hi), method, iv.block or b, n)


def ratio_interval(
    x: np.ndarray,
    y: np.ndarray,
    fx: Callable[[np.ndarray], list[float]],
    fy: Callable[[np.ndarray], list[float]],
    combine: Callable[[list[float], list[float]], float],
    *,
    seed: int | np.random.Generator = 0,
    reps: int = REPS,
) -> Interval:
    """combine(fx(x), fy(y)) with a 95% percentile interval from `reps` pairs of
    resamples, each series resampled on its own by a circular block bootstrap (blocks as
    long as the dependence of its squares): the ratio of a statistic over two windows of a
    run (or two sampling grids), whose instants are not the same ones. Widened to hold the
    point estimate, as `bootstrap_interval`."""
    from arch.bootstrap import CircularBlockBootstrap

    x = np.asarray(x, dtype=float).reshape(len(x), -1)
    y = np.asarray(y, dtype=float).reshape(len(y), -1)
    value = float(combine(fx(x), fy(y)))
    n = min(len(x), len(y))
    if n < MIN_ROWS or not math.isfinite(value):
        why = f"none (fewer than {MIN_ROWS} sampling instants in a window)"
        return Interval(value, math.nan, math.nan, why, None, n)
    bx, by = block_length(x**2), block_length(y**2)
    if bx is None and by is None:
        return Interval(value, value, value, "constant series (the point)", None, n)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    def resamples(d: np.ndarray, b: int | None):
        if b is None:
            return (d for _ in range(reps))
        bs = CircularBlockBootstrap(b, d, seed=rng)
        return (pos[0] for pos, _ in bs.bootstrap(reps))

    vals = np.array(
        [combine(fx(a), fy(c)) for a, c in zip(resamples(x, bx), resamples(y, by), strict=True)]
    )
    alpha = 1 - LEVEL
    lo, hi = (float(v) for v in np.quantile(vals, [alpha / 2, 1 - alpha / 2]))
    method = (
        f"two circular block bootstraps, blocks {bx} and {by} instants, {reps} resamples, "
        "percentile"
    )
    return Interval(value, min(lo, value), max(hi, value), method, max(bx or 1, by or 1), n)


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """The exact (Clopper-Pearson) 95% interval of a share of k successes in n trials
    (`scipy.stats.binomtest(...).proportion_ci(method="exact")`)."""
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=LEVEL, method="exact")
    return float(ci.low), float(ci.high)


def family_side(lo: float, hi: float, family_share: float) -> Side:
    """The family's share interval against the declared least share: pass when it lies
    at or above it, fail when it lies below it, else straddle."""
    if lo >= family_share:
        return "pass"
    if hi < family_share:
        return "fail"
    return "straddle"


def decide(nominal: Side, family: Side) -> Verdict:
    """HOLDS when the nominal interval lies on the passing side AND the family's share
    interval at or above the declared share; FAILS when the nominal interval lies on the
    failing side OR the family's share interval below the declared share; UNDECIDED
    otherwise. Never rounded into a pass."""
    if nominal == "fail" or family == "fail":
        return "FAILS"
    if nominal == "pass" and family == "pass":
        return "HOLDS"
    return "UNDECIDED"


def with_control(verdict: Verdict, control: Verdict | None) -> tuple[Verdict, str]:
    """The verdict after the negative control (None: none declared). A control that does
    not come out FAILS makes a HOLDS claim UNDECIDED ("control not rejected": the judge
    could not tell this claim from one that should fail); a claim that FAILS or is
    UNDECIDED keeps its verdict (the judge has not passed it), the reason said. So a
    comparison whose reversal is its control (`swap`) can FAIL because the reverse holds."""
    if control is None or control == "FAILS":
        return verdict, ""
    if verdict == "HOLDS":
        return "UNDECIDED", "control not rejected"
    alone = "fails" if verdict == "FAILS" else "is undecided"
    return verdict, f"control not rejected; the claim {alone} on its own"


def most_conditions_show(n: int) -> float:
    """The largest lower bound n conditions can give: that of n passes in n,
    (alpha/2)^(1/n)."""
    return ((1 - LEVEL) / 2) ** (1.0 / n)


def conditions_needed(family_share: float) -> int:
    """The fewest conditions whose all-pass interval lies at or above family_share."""
    return math.ceil(math.log((1 - LEVEL) / 2) / math.log(family_share))
