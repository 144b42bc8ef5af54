"""How much the physics step moves the statistics the reproduction judges (issue 30, item 6).

Runs the claims' nominal conditions at physics steps of 1, 0.5 and 0.25 ms and prints, per
(condition, law, statistic), the value at each step, the differences 1 ms - 0.25 ms and
0.5 ms - 0.25 ms, and the wall time of the run (of its batch: simulations that differ only in
per-simulation keys share one).

    .venv/bin/python benchmarks/bench_step_accuracy.py           # 4.5-5 min on 2 cores
    .venv/bin/python benchmarks/bench_step_accuracy.py --quick   # 42 s: 8 s section-4 runs,
                                                                 # 3 section-3 laws on 4 s

What runs (each at the three steps):

- section 4 (`rimp_arm.studies.section4`): every law of LAWS in every condition of CONDITIONS,
  the runs `evaluate_claims` judges (the two sign forms of a law in one batch, a
  per-simulation `controller.literal_sign`), and `pressure_drop` again with the payload empty
  (1 g) and at the rated 40 kg (the payload axis of the boundary map); the claims' verdicts
  are judged again at each step;
- section 3 (`rimp_arm.studies.reproduce3`), the runs on its nominal path
  (`electric_painting_line`): every law of LAWS3 from K(0) = MISMATCH K* (claim (c)), the
  model-reference laws again with the prefilter (claim (c')), and the runs of (d1)/(d2);
  (c) judged on that path alone, (c') and (d) as the report judges them. `--quick` keeps
  fixed (6), (21) and computed torque on a 4 s path and judges none of section 3.

Statistics: the share of sampling instants within 1 LSB after settle per joint and on the
worst joint (the figure every section-4 claim judges), the worst joint's max |e| after
settle (the claims' evidence); in section 3 the RMS of e = y - psi after the first second
per joint (claim (c)), the worst ratio of it to fixed (6) (claim (c)), and the tool-path RMS
(claims (c'), (d)).

Changing the step. The step is the model's `<option timestep>` (1 ms) and no scenario key
sets it, so `physics_step(h)` wraps the plants' model compile (`Plant.load_model` and every
override of it, e.g. `HydraulicArm.load_model`: the copy `setup` gets has
`opt.timestep = h`) and the step that scenario validation checks event times, the sampling
period and the duration against (`rimp_arm.config.scenario.physics_timestep`, and
`rimp_arm.model.physics_timestep` for anyone who reads it there); every time in these
scenarios is a multiple of 0.25 ms. A sink in every run records the step its Simulator ran
at and the physics steps it took, and the benchmark stops unless they are h and
duration / h: it cannot silently run 1 ms three times. The laws' nominal gains
(`Plant.nominal`, the measured 1/g of model (5)) are measured once, at 1 ms, whatever the
step: a law's parameters are the same at every step, only the plant is integrated finer.
The command profile a law returns is sampled once per physics step, so (22)'s ramps are
also resolved finer; a law at the physics rate (section 3, period 1 ms) still samples at
1 ms and holds its command over 2 or 4 steps.

The servo-valve plugin (models/plugins/servo_valve/README.md, "Numerical scheme") advances
spool and pressures in `advance` with `substeps` (8) linearly implicit sub-steps of
h_s = h / substeps: a smaller step shrinks the sub-step with it (125 us at 1 ms, 62.5 us at
0.5 ms, 31.25 us at 0.25 ms), so the pressures are integrated more finely too, and the
symplectic-Euler coupling of the oil column to the joint velocity (stable for omega h < 2)
gets a smaller omega h. The differences below are those of MuJoCo's step and the plugin's
sub-steps together.

The interval. For a share within 1 LSB the `+-95%` column is the half-width of an
approximate 95% interval of the 1 ms value: a moving-block bootstrap (blocks of 20 sampling
instants, 1 s at 50 ms, so that the errors' autocorrelation is kept; 1000 resamples, seed 0)
of the per-instant within/outside indicator over the judged window (after settle), the
worst-joint row resampling the three joints' indicators together. "beyond" says whether
|1 ms - 0.25 ms| exceeds that half-width: the step then moves the figure by more than the
run's own sampling variability.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import rimp_arm.config.scenario as scenario_mod
import rimp_arm.model as model_mod
from rimp_arm.config.scenario import DELETE
from rimp_arm.controllers import REGISTRY
from rimp_arm.controllers.mrac import ModelReferenceLaw
from rimp_arm.engine.loading import load_batch, load_for_run
from rimp_arm.engine.runner import RunResult, SinkBase, run_scenario
from rimp_arm.model import JOINTS
from rimp_arm.plants import PLANTS
from rimp_arm.studies import reproduce3 as r3
from rimp_arm.studies.section4 import CONDITIONS, LAWS, evaluate_claims, quick_overrides

STEPS = (1e-3, 5e-4, 2.5e-4)  # s
BLOCK, RESAMPLES, SEED = 20, 1000, 0
EMPTY_KG, RATED_KG = 1e-3, 40.0
#: section 3's nominal path and the electric arm's first second left out of e (as the report)
PATH3, SETTLE3 = "electric_painting_line", 1.0
QUICK3_LAWS = ("(6) fixed gains", "(21) SPR", "computed torque")


# --- the step -----------------------------------------------------------------------------


@contextlib.contextmanager
def physics_step(h: float) -> Iterator[None]:
    """Every model a run compiles (`Plant.load_model` and its overrides) steps at h, and
    scenario validation checks times against h; everything restored on exit."""
    owners = {
        klass
        for plant in PLANTS.values()
        for klass in getattr(plant, "__mro__", type(plant).__mro__)
        if "load_model" in vars(klass)
    }
    saved = {klass: vars(klass)["load_model"] for klass in owners}
    saved_validate = scenario_mod.physics_timestep
    saved_model = model_mod.physics_timestep

    def wrap(original):
        def load_model(self, *args, **kwargs):
            model = original(self, *args, **kwargs)  # a copy: ours to change
            model.opt.timestep = h
            return model

        return load_model

    try:
        for klass, original in saved.items():
            klass.load_model = wrap(original)
        scenario_mod.physics_timestep = lambda variant=None: h
        model_mod.physics_timestep = lambda variant=None: h
        yield
    finally:
        for klass, original in saved.items():
            klass.load_model = original
        scenario_mod.physics_timestep = saved_validate
        model_mod.physics_timestep = saved_model


class StepProbe(SinkBase):
    """The step the run's Simulator ran at and the physics steps it took."""

    def start(self, run) -> None:
        self.timestep = run.sim.timestep
        self.steps = 0

    def physics(self, step0, records, control) -> None:
        self.steps += control.shape[1]


# --- the runs -----------------------------------------------------------------------------


@dataclass
class Job:
    """One batch: scenario, law, common overrides and the simulations' own ones, each
    simulation named (condition, law)."""

    group: str  # "4" or "3"
    scenario: str
    controller: str
    sims: list[tuple[tuple[str, str], dict[str, Any]]]
    overrides: dict[str, Any] = field(default_factory=dict)

    def batch(self) -> tuple[dict[str, Any], dict[str, list]]:
        """(overrides, per_sim): the keys every simulation has alike, and the others."""
        keys = sorted({k for _, o in self.sims for k in o})
        params = REGISTRY[self.controller].params

        def value(o: Mapping[str, Any], k: str) -> Any:
            if k in o:
                return o[k]
            return params[k.split(".", 1)[1]].default  # a law parameter left at its default

        common = dict(self.overrides)
        per_sim = {}
        for k in keys:
            vals = [value(o, k) for _, o in self.sims]
            if all(repr(v) == repr(vals[0]) for v in vals):
                common[k] = vals[0]
            else:
                per_sim[k] = vals
        return common, per_sim


def run_job(job: Job, h: float | None) -> tuple[list[RunResult], float]:
    """The job's simulations at step h (checked; None: unpatched, the model's own step)
    and the batch's wall time (s)."""
    probe = StepProbe()
    common, per_sim = job.batch()
    with physics_step(h) if h is not None else contextlib.nullcontext():
        t0 = time.perf_counter()
        if per_sim:
            scns = load_batch(job.scenario, common, job.controller, per_sim)
        else:
            scns = [load_for_run(job.scenario, common, job.controller)]
        r = run_scenario(scns, sinks=[probe])
        wall = time.perf_counter() - t0
    if h is None:
        return [r.sim(i) for i in range(len(scns))], wall
    expected = round(scns[0]["scenario"]["duration"] / h)
    if probe.timestep != h or probe.steps != expected:
        raise SystemExit(
            f"{job.scenario} / {job.controller}: ran at {probe.timestep} s for {probe.steps} "
            f"steps; expected {h} s and {expected} steps: the step was not changed"
        )
    return [r.sim(i) for i in range(len(scns))], wall


def section4_jobs(quick: bool) -> list[Job]:
    """Every law x condition of section 4 (a law's sign forms in one batch) and
    pressure_drop empty and at the rated payload."""
    by_law: dict[str, list[tuple[str, dict]]] = {}
    for label, ctrl, params in LAWS:
        by_law.setdefault(ctrl, []).append((label, params))
    extra = quick_overrides(quick)
    jobs = []
    conditions = [(c, s, {}) for c, s in CONDITIONS.items()]
    conditions += [
        ("pressure -20%, 0 kg", "pressure_drop", {"plant.payload_mass": EMPTY_KG}),
        (f"pressure -20%, {RATED_KG:g} kg", "pressure_drop", {"plant.payload_mass": RATED_KG}),
    ]
    for cond, scenario, plant in conditions:
        for ctrl, labels in by_law.items():
            sims = [
                ((cond, label), {f"controller.{k}": v for k, v in p.items()}) for label, p in labels
            ]
            jobs.append(Job("4", scenario, ctrl, sims, {**extra, **plant}))
    return jobs


def _law3_overrides(law: str, params: Mapping[str, Any], mismatch: float) -> dict[str, Any]:
    """As `reproduce3.run3`: K(0) = mismatch x K*, then params, as --set keys."""
    return {f"controller.{k}": v for k, v in {**r3.start_gains(law, mismatch), **params}.items()}


def section3_jobs(quick: bool) -> list[Job]:
    """Section 3's runs on its nominal path: claim (c)'s laws, (c')'s prefilter runs, and
    (d)'s runs (its (ii) on painting_line is section 4's nominal run)."""
    laws = [x for x in r3.LAWS3 if not quick or x[0] in QUICK3_LAWS]
    extra = {"scenario.duration": 4.0} if quick else {}
    plain: dict[str, list] = {}
    pre: dict[str, list] = {}
    for label, law, params in laws:
        m = 1.0 if label == "(6) fixed at K*" else r3.MISMATCH
        plain.setdefault(law, []).append((("nominal path", label), _law3_overrides(law, params, m)))
        if not quick and issubclass(REGISTRY[law], ModelReferenceLaw):
            over = _law3_overrides(law, {**params, "prefilter": True}, m)
            pre.setdefault(law, []).append((("nominal path, prefilter", label), over))
    # a bank's laws must share one preview: plain and prefilter runs are separate batches
    jobs = [Job("3", PATH3, law, sims, extra) for law, sims in [*plain.items(), *pre.items()]]
    if not quick:
        # (d1): (21) taken to the hydraulic arm at 1 ms, its own defaults; (d2): (ii) taken
        # to the electric arm at 50 ms (reproduce3.run3 with `period`)
        for key, scenario, law, period in (
            ("hyd4", "painting_line", "mrac_spr", 0.001),
            ("ele4", PATH3, "sampled_proportional", 0.05),
        ):
            file_keys = load_for_run(scenario, {}, None).data["controller"]
            over = {f"controller.{k}": DELETE for k in file_keys if k not in ("name", "period")}
            over["controller.period"] = period
            over.update(_law3_overrides(law, {}, 1.0))
            jobs.append(Job("3", scenario, law, [(("(d)", key), over)]))
    return jobs


# --- the statistics -----------------------------------------------------------------------


def block_bootstrap(ind: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Means of RESAMPLES moving-block resamples (blocks of BLOCK rows) of ind (n, ...)."""
    n = ind.shape[0]
    length = min(BLOCK, n)
    nblock = math.ceil(n / length)
    starts = rng.integers(0, n - length + 1, size=(RESAMPLES, nblock))
    idx = (starts[:, :, None] + np.arange(length)).reshape(RESAMPLES, -1)[:, :n]
    return ind[idx].mean(axis=1)


def half_width(samples: np.ndarray) -> float:
    lo, hi = np.percentile(samples, [2.5, 97.5])
    return float((hi - lo) / 2)


@dataclass
class Stat:
    """One judged figure of one run: its value, and for a share its 1 ms interval input."""

    value: float
    unit: str  # "%" (a share, shown x100), "LSB", "mm", "x"
    indicator: np.ndarray | None = None  # (n,) or (n, 3) within 1 LSB after settle
    worst: bool = False  # the share is the worst joint's


def stats4(r: RunResult) -> dict[str, Stat]:
    m = r.metrics
    after = r.t > m["settle_s"]
    ind = np.abs(r.err_lsb[0][after]) <= 1.0  # (n, 3)
    out = {}
    for j, name in enumerate(JOINTS):
        v = m["joints"][name]["within_1lsb_after_settle"]
        if ind.size and v == v:
            assert abs(ind[:, j].mean() - v) < 1e-12, (name, ind[:, j].mean(), v)
        out[f"within 1 LSB {name}"] = Stat(v, "%", ind[:, j])
    worst = min(m["joints"][j]["within_1lsb_after_settle"] for j in JOINTS)
    out["within 1 LSB worst joint"] = Stat(worst, "%", ind, worst=True)
    mx = max(m["joints"][j]["max_abs_error_lsb_after_settle"] for j in JOINTS)
    out["max |e| after settle, worst"] = Stat(mx, "LSB")
    return out


def rms_e(r: RunResult) -> np.ndarray:
    e = r3.model_error(r)
    return np.sqrt(np.mean(e[r.t > SETTLE3] ** 2, axis=0))


def stats3(r: RunResult, fixed: RunResult | None) -> dict[str, Stat]:
    out = {}
    if r3.model_error(r) is not None:
        e = rms_e(r)
        for j, name in enumerate(JOINTS):
            out[f"RMS e>1s {name}"] = Stat(float(e[j]), "LSB")
        if fixed is not None and r is not fixed:
            ratio = e / rms_e(fixed) if not r3._bad(r) else np.full(3, np.inf)
            out["worst RMS e / fixed (6)"] = Stat(float(np.max(ratio)), "x")
    out["tool path RMS"] = Stat(r.metrics["tool_path_rms_mm"], "mm")
    return out


# --- the table ----------------------------------------------------------------------------


def _fmt(v: float, unit: str) -> str:
    if v != v:
        return "nan"
    if unit == "%":
        return f"{100 * v:.1f}"
    return f"{v:.2f}" if unit != "x" else f"{v:.3f}"


def _diff(a: float, b: float, unit: str) -> str:
    d = a - b
    if d != d:
        return "nan"
    return f"{100 * d:+.1f}" if unit == "%" else f"{d:+.2f}" if unit != "x" else f"{d:+.3f}"


def _unit(unit: str) -> str:
    return {"%": "%", "LSB": "LSB", "mm": "mm", "x": "-"}[unit]


def print_table(rows: list[dict[str, Any]]) -> list[str]:
    """Print the rows; return the names of the shares the step moves beyond their interval."""
    cols = ("condition", "law", "statistic", "unit", "1 ms", "0.5 ms", "0.25 ms", "1-0.25")
    cols += ("0.5-0.25", "+-95% 1ms", "beyond", "wall s 1/.5/.25")
    widths = [23, 21, 28, 4, 7, 7, 7, 7, 8, 9, 6, 16]
    line = "  ".join(f"{c:<{w}s}" for c, w in zip(cols, widths, strict=True))
    print(line)
    print("-" * len(line))
    moved = []
    for row in rows:
        print("  ".join(f"{c:<{w}s}" for c, w in zip(row["cells"], widths, strict=True)))
        if row["beyond"]:
            moved.append(row["name"])
    return moved


def table_rows(
    stats: Mapping[float, Mapping[tuple[str, str], Mapping[str, Stat]]],
    walls: Mapping[tuple[str, str], Sequence[float]],
) -> list[dict[str, Any]]:
    rows = []
    fine = STEPS[-1]
    for key, by_stat in stats[STEPS[0]].items():
        first = True
        for name, s1 in by_stat.items():
            v = [stats[h][key][name].value for h in STEPS]
            hw, beyond, hw_s, beyond_s = None, False, "-", "-"
            if s1.indicator is not None and s1.indicator.size:
                rng = np.random.default_rng(SEED)
                boot = block_bootstrap(s1.indicator.astype(float), rng)
                if s1.worst:
                    boot = boot.min(axis=1)
                hw = half_width(boot)
                beyond = abs(v[0] - v[-1]) > hw + 1e-12
                hw_s, beyond_s = f"{100 * hw:.1f}", "yes" if beyond else "no"
            wall = "/".join(f"{w:.1f}" for w in walls[key]) if first else ""
            cells = (
                key[0],
                key[1],
                name,
                _unit(s1.unit),
                *(_fmt(x, s1.unit) for x in v),
                _diff(v[0], v[-1], s1.unit),
                _diff(v[1], v[-1], s1.unit),
                hw_s,
                beyond_s,
                wall,
            )
            rows.append(
                {
                    "cells": cells,
                    "beyond": beyond,
                    "name": f"{key[0]} / {key[1]} / {name}: {_fmt(v[0], '%')} -> "
                    f"{_fmt(v[-1], '%')} % at {fine * 1e3:g} ms (+-{_fmt(hw or 0.0, '%')})",
                }
            )
            first = False
    return rows


# --- the claims ---------------------------------------------------------------------------


def claims4(runs: Mapping[tuple[str, str], RunResult]) -> list[dict]:
    metrics = {c: {label: runs[c, label].metrics for label, _, _ in LAWS} for c in CONDITIONS}
    return evaluate_claims(metrics)


def claims3(runs: Mapping[tuple[str, str], RunResult], sec4: RunResult) -> list[dict]:
    line = {label: runs["nominal path", label] for label, _, _ in r3.LAWS3}
    c, _ = r3._claim_c({"painting line": line})
    c = {**c, "claim": "(c), on the nominal path only: " + c["claim"]}
    done: dict[Any, RunResult] = {
        ("prefilter", k[1]): v for k, v in runs.items() if k[0] == "nominal path, prefilter"
    }
    done["d", "hyd4"], done["d", "ele4"], done["d", "sec4"] = (
        runs["(d)", "hyd4"],
        runs["(d)", "ele4"],
        sec4,
    )
    c2, _, decomp = r3._claim_c2(done, {"painting line": line})
    return [c, c2, *r3._claims_d(done, decomp)]


def print_claims(title: str, verdicts: Mapping[float, list[dict]]) -> None:
    print(f"\n{title}: verdicts at " + " / ".join(f"{h * 1e3:g} ms" for h in STEPS))
    for i, claim in enumerate(verdicts[STEPS[0]]):
        holds = " / ".join("holds" if verdicts[h][i]["holds"] else "FAILS" for h in STEPS)
        print(f"- {holds}: {claim['claim'][:110]}")
        for h in (STEPS[0], STEPS[-1]):
            print(f"    {h * 1e3:g} ms: {verdicts[h][i]['evidence'][:300]}")


# --- main ---------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="8 s section-4 runs, 3 section-3 laws")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    jobs = section4_jobs(args.quick) + section3_jobs(args.quick)
    nsim = sum(len(j.sims) for j in jobs)
    print(
        f"{len(jobs)} batches, {nsim} simulations per step, steps "
        + ", ".join(f"{h * 1e3:g} ms" for h in STEPS)
        + (" (--quick)" if args.quick else ""),
        file=sys.stderr,
    )
    runs: dict[float, dict[tuple[str, str], RunResult]] = {}
    walls: dict[tuple[str, str], list[float]] = {}
    wall_step: dict[float, float] = {}
    checked = 0
    for h in STEPS:
        runs[h] = {}
        t0 = time.perf_counter()
        for job in jobs:
            results, wall = run_job(job, h)
            checked += 1
            for (key, _), r in zip(job.sims, results, strict=True):
                runs[h][key] = r
                walls.setdefault(key, []).append(wall)
        wall_step[h] = time.perf_counter() - t0
        print(f"  {h * 1e3:g} ms: {wall_step[h]:.1f} s", file=sys.stderr)

    # controls: unpatched, the first job gives the patched 1 ms run's errors bit for bit
    # (the patch changes nothing but the step); and how many simulations the step changed
    plain, _ = run_job(jobs[0], None)
    same = all(
        np.array_equal(p.err_lsb, runs[STEPS[0]][key].err_lsb)
        for (key, _), p in zip(jobs[0].sims, plain, strict=True)
    )
    if not same:
        raise SystemExit(f"{jobs[0].scenario}: the patched 1 ms run differs from the plain one")
    changed = {
        h: sum(not np.array_equal(runs[h][k].err_lsb, runs[STEPS[0]][k].err_lsb) for k in runs[h])
        for h in STEPS[1:]
    }

    groups = {key: job.group for job in jobs for key, _ in job.sims}
    stats: dict[float, dict[tuple[str, str], dict[str, Stat]]] = {}
    for h in STEPS:
        stats[h] = {}
        fixed = runs[h].get(("nominal path", "(6) fixed gains"))
        for key, r in runs[h].items():
            own = fixed if key[0] == "nominal path" else None
            stats[h][key] = stats4(r) if groups[key] == "4" else stats3(r, own)

    print(
        "Step accuracy: the judged statistics at physics steps "
        + ", ".join(f"{h * 1e3:g} ms" for h in STEPS)
        + (" (--quick: 8 s section-4 runs, 4 s section-3 path)" if args.quick else "")
    )
    print(
        f"checked: each of the {len(jobs)} batches at each step ({checked} runs) ran its "
        "Simulator at that step (Simulator.timestep "
        + ", ".join(f"{h:g}" for h in STEPS)
        + " s, read by a sink) for duration/step physics steps; the patched 1 ms run of "
        f"{jobs[0].scenario} / {jobs[0].controller} equals the unpatched one bit for bit; "
        "sampling-instant errors differ from 1 ms in "
        + ", ".join(
            f"{changed[h]} of {len(runs[h])} simulations at {h * 1e3:g} ms" for h in changed
        )
    )
    print(
        "differences in points for shares (%); +-95% 1ms: half-width of a moving-block "
        f"bootstrap interval (blocks of {BLOCK} instants, {RESAMPLES} resamples, seed {SEED}); "
        "beyond: |1 ms - 0.25 ms| > it; wall: the run's batch\n"
    )
    moved = print_table(table_rows(stats, walls))

    print_claims("Section 4 claims", {h: claims4(runs[h]) for h in STEPS})
    if not args.quick:
        sec4 = {h: runs[h]["nominal", "(ii) (24)+(23)"] for h in STEPS}
        print_claims(
            "Section 3 claims (nominal path)", {h: claims3(runs[h], sec4[h]) for h in STEPS}
        )

    print(
        "\nwall time per step: "
        + ", ".join(f"{h * 1e3:g} ms {wall_step[h]:.1f} s" for h in STEPS)
        + f"; total {time.perf_counter() - t_start:.1f} s"
    )
    print(f"\nshares the step moves beyond their 1 ms interval ({len(moved)}):")
    for name in moved:
        print(f"- {name}")
    if not moved:
        print("- none")
    return 0


if __name__ == "__main__":
    sys.exit(main())
