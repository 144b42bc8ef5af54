"""`rimp-arm reproduce --tuned`, section 4: every law of section 4 tuned under one budget on
the nominal painting stroke, then run in every condition with its tuned gains, and the
claims judged again: the paper's laws "with suitably chosen gamma", and the fixed-gain
laws given the same tuning, so that a verdict is not decided by a default.

Each law searches what it declares (`Param.tune_scale`: its gain K_p, or K of the classical
P, as a factor on the plant's own per-joint value; `Param.tune`: gamma of (23), alpha of
(26)) for the worst joint's share of sampling instants within 1 LSB after settle, the
section's figure of merit. The literal-sign forms run with the gains tuned for their
direction-aware form: the sign check compares the two at equal gains."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from rimp_arm.studies import section4
from rimp_arm.studies import tune as T
from rimp_arm.studies.cluster import JobStore, run_jobs
from rimp_arm.studies.reproduce3 import TUNE_BUDGET, TUNE_BUDGET_QUICK, claim_lines
from rimp_arm.studies.section4 import CONDITIONS, LAWS, _w, evaluate_claims

#: the training scenario: "tuned for nominal conditions" (the design notes' claim)
TRAIN = ("painting_line",)
OBJECTIVE = "within_1lsb"
#: the group names of the kept jobs (`cluster.JobStore`)
GROUP_TUNING, GROUP_RUNS = "section 4 tuning", "section 4 tuned runs"


def tuned_laws() -> list[tuple[str, str]]:
    """(label, controller) of the laws tuned: each law of section 4 in the paper's form."""
    return [(label, ctrl) for label, ctrl, params in LAWS if not params]


def _tune_law(out: Path, ctrl: str, quick: bool, workers: int | None, echo):
    """One law tuned under the report's budget (its study in out/tune4/<law>)."""
    import shutil

    where = out / "tune4" / ctrl
    shutil.rmtree(where, ignore_errors=True)  # this report's own study, made anew
    return T.tune(
        ctrl,
        TRAIN,
        (),  # the held-out figures are the runs in every condition below
        OBJECTIVE,
        T.declared_space(ctrl),
        where,
        **(TUNE_BUDGET_QUICK if quick else TUNE_BUDGET),
        overrides=section4.quick_overrides(quick),
        workers=workers or 0,
        echo=echo,
    )


def _tuned_metrics(
    scenario: str, ctrl: str, point: Mapping[str, float], extra: Mapping[str, Any], quick: bool
) -> dict[str, Any]:
    """The metrics of one run of ctrl at a tuned point (factors on this scenario's plant
    values where the space scales), with `extra` parameters (the literal sign)."""
    space = T.declared_space(ctrl)
    base = T.defaults(scenario, ctrl, section4.quick_overrides(quick))
    return section4._run(scenario, ctrl, {**T.absolute(point, space, base), **extra}, quick).metrics


def run_tuned(
    out: Path,
    quick: bool,
    workers: int | None,
    echo: Callable[[str], None] = print,
    store: JobStore | None = None,
    progress: bool | None = False,
) -> dict[str, Any]:
    """Tune each law, run all of section 4's laws in every condition with the tuned gains
    and judge the claims on them: {best, trials, metrics, claims}. Each tuning and each run
    goes into `store` when given; one kept there is not done again."""
    laws = tuned_laws()
    what = {label: (_tune_law, ctrl, quick) for label, ctrl in laws}  # its identity
    kept = store.load(GROUP_TUNING, what) if store is not None else {}
    best: dict[str, dict[str, float]] = {}
    trials: dict[str, int] = {}
    for label, ctrl in laws:
        res = kept.get(label)
        if res is None:
            res = _tune_law(out, ctrl, quick, workers, echo)
            if store is not None:
                store.put(GROUP_TUNING, label, what[label], res)
        best[ctrl], trials[label] = res.best, res.ntrials
        echo(f"  tuned {label}: {_point(ctrl, res.best)}")
    jobs = {
        (cond, label): (
            _tuned_metrics,
            scenario,
            ctrl,
            best[ctrl],
            dict(params),
            quick,
        )
        for cond, scenario in CONDITIONS.items()
        for label, ctrl, params in LAWS
    }
    done = run_jobs(jobs, workers, store, GROUP_RUNS, progress)
    metrics = {c: {label: done[(c, label)] for label, _, _ in LAWS} for c in CONDITIONS}
    return {
        "best": {label: best[ctrl] for label, ctrl in laws},
        "trials": trials,
        "metrics": metrics,
        "claims": evaluate_claims(metrics),
    }


def _point(ctrl: str, point: Mapping[str, float]) -> str:
    return T._fmt(point, T.declared_space(ctrl))


def verdict_table(tuned: Mapping[str, Any], default: Mapping[str, Any]) -> list[str]:
    """Each claim's verdict with the default and with the tuned gains, a table row each."""
    verdict = {True: "holds", False: "does not hold"}
    return [
        "| claim | default gains | tuned gains |",
        "|---|---|---|",
        *(
            f"| {d['claim'].split(';')[0]} | {verdict[d['holds']]} | {verdict[t['holds']]} |"
            for d, t in zip(default["claims"], tuned["claims"], strict=True)
        ),
    ]


def tuned_lines(tuned: Mapping[str, Any], default: Mapping[str, Any], quick: bool) -> list[str]:
    """The report's side-by-side part: the budget, default -> tuned per law and condition,
    and each claim's verdict with the default and the tuned gains."""
    budget = TUNE_BUDGET_QUICK if quick else TUNE_BUDGET
    laws = tuned_laws()
    spaces = "; ".join(
        f"{label}: " + ", ".join(s.describe() for s in T.declared_space(ctrl))
        for label, ctrl in laws
    )
    rows = []
    for label, ctrl in laws:
        cells = [
            f"{100 * _w(default['metrics'], c, label):.1f} -> "
            f"{100 * _w(tuned['metrics'], c, label):.1f}"
            for c in CONDITIONS
        ]
        rows.append(
            f"| {label} | {_point(ctrl, tuned['best'][label])} | " + " | ".join(cells) + " |"
        )
    return [
        "## Default and tuned gains (`--tuned`)",
        "",
        f"Every law of this section tuned under the same budget ({budget['trials']} trials, "
        f"{budget['batch']} per batch, Optuna TPE, seed 0; the first trial is the default) on "
        f"the nominal `{TRAIN[0]}` for the worst joint's share of sampling instants within "
        "1 LSB after settle, over what each law declares: "
        f"{spaces}. A gain factor multiplies the plant's own per-joint value, so the joints "
        "keep their ratios. Then every law runs in every condition with its tuned gains (the "
        "literal-sign forms with those of their direction-aware form); the other conditions "
        "are held out. Studies: `tune4/<law>/study.db`.",
        "",
        "Within 1 LSB after settle, worst joint (%), default -> tuned:",
        "",
        f"| law | tuned | {' | '.join(CONDITIONS)} |",
        "|---|---|" + "---|" * len(CONDITIONS),
        *rows,
        "",
        *verdict_table(tuned, default),
        "",
        "The claims judged with the tuned gains:",
        "",
        *claim_lines(tuned["claims"]),
        "",
    ]
