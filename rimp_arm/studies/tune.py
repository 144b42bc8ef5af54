"""`rimp-arm tune`: tune a law's parameters with Optuna (TPE, or CMA-ES through `cmaes`) on
training scenarios under a stated budget, and report the tuned law on held-out scenarios
beside its defaults: the paper's "suitably chosen gamma", given to every law alike.

Trials are evaluated in batches: ask `batch` trials, run them as one MuJoCo Batch per
training scenario with per-simulation parameters (each simulation bit-identical to its
single run), tell. The study is an Optuna RDB study in `<out>/study.db` (SQLite; open it
with `optuna-dashboard sqlite:///<out>/study.db`); the tuned parameters are written as a
scenario `[controller]` table (`<out>/tuned.toml`), the comparison as `<out>/summary.md`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.controllers import REGISTRY
from rimp_arm.engine.loading import load_batch
from rimp_arm.engine.runner import RunResult, load_for_run, run_scenario
from rimp_arm.errors import ScenarioError
from rimp_arm.files import write_atomic, write_json_atomic


def _write_text(path: Path, text: str) -> None:
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))


#: name -> (direction, what it is); a failed simulation (diverged, lost tracking) scores
#: PENALTY[direction]
OBJECTIVES = {
    "within_1lsb": (
        "maximize",
        "the worst joint's share of sampling instants within 1 LSB after [metrics].settle "
        "(section 4's figure of merit)",
    ),
    "rms_e": (
        "minimize",
        "the mean over joints of RMS e = y - psi (LSB) after [metrics].settle: the "
        "model-following error of a model-reference law (section 3)",
    ),
    "tool_mm": ("minimize", "the tool-path RMS (mm)"),
}
PENALTY = {"maximize": 0.0, "minimize": 1e6}
SAMPLERS = ("tpe", "cmaes")


@dataclass(frozen=True)
class Space:
    """One tuned parameter in [lo, hi], log-scaled or not: the same value for every joint,
    or with `scale` a factor on the law's per-joint default (the plant's measured value
    where the law follows it, `Param.nominal`), so the joints keep their ratios."""

    key: str
    lo: float
    hi: float
    log: bool
    scale: bool = False

    def describe(self) -> str:
        what = f"{self.key} x its default" if self.scale else self.key
        return f"{what} in [{self.lo:g}, {self.hi:g}]{' (log)' if self.log else ''}"


def _error(msg: str) -> ScenarioError:
    return ScenarioError(msg)


def declared_space(law: str) -> list[Space]:
    """The ranges the law declares (`Param.tune`)."""
    cls = REGISTRY[law]
    space = [Space(k, *p.tune_scale, scale=True) for k, p in cls.params.items() if p.tune_scale]
    return space + [Space(k, *p.tune) for k, p in cls.params.items() if p.tune is not None]


def parse_space(law: str, items: Sequence[str]) -> list[Space]:
    """--param key=lo:hi[:log] items over the law's declared space (replacing or adding)."""
    cls = REGISTRY[law]
    space = {s.key: s for s in declared_space(law)}
    for item in items:
        key, _, rng = item.partition("=")
        parts = rng.split(":")
        spec = cls.params.get(key)
        if spec is None or spec.kind != "float":
            floats = ", ".join(k for k, p in cls.params.items() if p.kind == "float")
            raise _error(
                f"--param {item}: {key!r} is not a number parameter of {law}; allowed: {floats}"
            )
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except (IndexError, ValueError):
            lo = hi = math.nan
        log = len(parts) == 3 and parts[2] == "log"
        if not (lo < hi) or len(parts) not in (2, 3) or (len(parts) == 3 and not log):
            raise _error(f"--param {item}: allowed: key=lo:hi or key=lo:hi:log with lo < hi")
        if log and lo <= 0:
            raise _error(f"--param {item}: a log range needs lo > 0")
        if spec.positive and lo <= 0:
            raise _error(f"--param {item}: {key} must be > 0; allowed: lo > 0")
        space[key] = Space(key, lo, hi, log)
    if not space:
        raise _error(f"{law}: declares no tunable parameter; give --param key=lo:hi[:log]")
    return list(space.values())


def default_point(law: str, space: Sequence[Space]) -> dict[str, float]:
    """The law's default in the space: one value for every joint (the median of a
    per-joint default), clipped to the range."""
    cls = REGISTRY[law]
    return {
        s.key: 1.0 if s.scale else float(np.clip(np.median(cls.params[s.key].default), s.lo, s.hi))
        for s in space
    }


def defaults(scenario: str, law: str, overrides: Mapping[str, Any]) -> dict[str, list[float]]:
    """The law's per-joint float parameters as a run of scenario resolves them (the plant's
    measured values for those that follow it): what a `scale` Space multiplies."""
    from rimp_arm.engine.bank import make_controller

    ctrl = make_controller(load_for_run(scenario, dict(overrides), law), 1.0)
    return {k: [float(x) for x in v] for k, v in ctrl.values.items() if isinstance(v, np.ndarray)}


def absolute(
    point: Mapping[str, float], space: Sequence[Space], base: Mapping[str, Sequence[float]]
) -> dict[str, Any]:
    """A point of the search space as the law's parameters: a scaled one per joint."""
    scaled = {s.key for s in space if s.scale}
    return {
        k: [v * float(x) for x in base[k]] if k in scaled else float(v) for k, v in point.items()
    }


def score(r: RunResult, objective: str) -> float:
    """The objective of one simulation's run (`OBJECTIVES`)."""
    m = r.metrics
    direction = OBJECTIVES[objective][0]
    if m["diverged"] or m["lost_tracking"]:
        return PENALTY[direction]
    if objective == "within_1lsb":
        v = min(j["within_1lsb_after_settle"] for j in m["joints"].values())
    elif objective == "tool_mm":
        v = m["tool_path_rms_mm"]
    else:
        if "y" not in r.internals:
            raise _error(
                f"objective rms_e: {m['controller']} has no reference model; allowed: "
                "a model-reference law (pd_fixed, mrac_*), or within_1lsb, tool_mm"
            )
        e = (r.internals["y"][0] - r.psi[0]) / m["lsb_rad"]
        v = float(np.mean(np.sqrt(np.mean(e[r.t > m["settle_s"]] ** 2, axis=0))))
    return PENALTY[direction] if v is None or not math.isfinite(v) else float(v)


def evaluate(
    scenario: str,
    law: str,
    overrides: Mapping[str, Any],
    trials: Sequence[Mapping[str, float]],
    objective: str,
    space: Sequence[Space] = (),
) -> list[float]:
    """The objective of each parameter set in trials (points of `space`) on scenario, as
    one Batch."""
    if not trials:
        return []
    keys = sorted(trials[0])
    if any(s.scale for s in space):
        base = defaults(scenario, law, overrides)
        trials = [absolute(t, space, base) for t in trials]
    per_sim = {f"controller.{k}": [t[k] for t in trials] for k in keys}
    if not keys:  # the defaults alone
        return [score(run_scenario(load_for_run(scenario, dict(overrides), law)), objective)]
    r = run_scenario(load_batch(scenario, overrides, law, per_sim))
    return [score(r.sim(i), objective) for i in range(len(trials))]


@dataclass
class TuneResult:
    best: dict[str, float]
    best_value: float
    table: dict[str, dict[str, float]]  # scenario -> {"default": v, "tuned": v}
    ntrials: int
    duration_s: float


def _sampler(name: str, seed: int):
    import optuna

    if name == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    return optuna.samplers.TPESampler(seed=seed)


def tune(
    law: str,
    train: Sequence[str],
    heldout: Sequence[str],
    objective: str,
    space: Sequence[Space],
    out: Path,
    trials: int = 64,
    batch: int = 16,
    sampler: str = "tpe",
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    workers: int = 0,
    echo: Callable[[str], None] = print,
    scheduler: str | None = None,
) -> TuneResult:
    """Tune law's `space` for `objective` (mean over the training scenarios) with `trials`
    trials, `batch` at a time; then score defaults and the best on train and held-out."""
    import optuna

    from rimp_arm.studies.cluster import run_jobs

    overrides = dict(overrides or {})
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out.mkdir(parents=True, exist_ok=True)
    direction = OBJECTIVES[objective][0]
    study = optuna.create_study(
        study_name=f"{law}-{objective}",
        storage=f"sqlite:///{out / 'study.db'}",
        sampler=_sampler(sampler, seed),
        direction=direction,
        load_if_exists=True,
    )
    t0 = time.perf_counter()
    done = len(study.trials)
    if done == 0:  # the first trial is the law's default, so tuned is never worse on train
        study.enqueue_trial(default_point(law, space))
    while done < trials:
        asked = [study.ask() for _ in range(min(batch, trials - done))]
        params = [
            {s.key: t.suggest_float(s.key, s.lo, s.hi, log=s.log) for s in space} for t in asked
        ]
        jobs = {scn: (evaluate, scn, law, overrides, params, objective, space) for scn in train}
        values = run_jobs(jobs, workers, scheduler=scheduler)
        for i, t in enumerate(asked):
            study.tell(t, float(np.mean([values[scn][i] for scn in train])))
        done += len(asked)
        echo(
            f"  {done}/{trials} trials, best {study.best_value:.4g} "
            f"({_fmt(study.best_params, space)})"
        )
    best = dict(study.best_params)
    jobs = {
        (scn, which): (evaluate, scn, law, overrides, [p], objective, space)
        for scn in [*train, *heldout]
        for which, p in (("default", {}), ("tuned", best))
    }
    scored = run_jobs(jobs, workers, scheduler=scheduler)
    table = {
        scn: {w: scored[scn, w][0] for w in ("default", "tuned")} for scn in [*train, *heldout]
    }
    return TuneResult(best, study.best_value, table, len(study.trials), time.perf_counter() - t0)


def _fmt(p: Mapping[str, float], space: Sequence[Space] = ()) -> str:
    scaled = {s.key for s in space if s.scale}
    return ", ".join(f"{k} = {v:.4g}{' x default' if k in scaled else ''}" for k, v in p.items())


def write_outputs(out: Path, law: str, res: TuneResult, args: Mapping[str, Any]) -> None:
    """tuned.toml ([controller] with the tuned values) and summary.md."""
    overrides, space = args.get("overrides") or {}, args["space"]
    period = load_for_run(args["train"][0], dict(overrides), law)["controller"]["period"]
    scaled = [s.key for s in space if s.scale]
    values = absolute(res.best, space, defaults(args["train"][0], law, overrides))
    toml = [
        f"# rimp-arm tune {law}: objective {args['objective']}, {res.ntrials} trials "
        f"({args['sampler']}, seed {args['seed']}), train {', '.join(args['train'])}",
        *(f"# {k} = {res.best[k]:.4g} x its default on {args['train'][0]}'s plant" for k in scaled),
        "[controller]",
        f'name = "{law}"',
        f"period = {period!r}",
        *(f"{k} = {v!r}" for k, v in values.items()),
        "",
    ]
    _write_text(out / "tuned.toml", "\n".join(toml))
    direction, what = OBJECTIVES[args["objective"]]
    rows = [
        f"| {scn} | {'train' if scn in args['train'] else 'held out'} | {v['default']:.4g} | "
        f"{v['tuned']:.4g} |"
        for scn, v in res.table.items()
    ]
    lines = [
        f"# rimp-arm tune {law}",
        "",
        f"Objective `{args['objective']}` ({direction}): {what}. Budget {res.ntrials} trials "
        f"of {args['batch']} per batch, sampler {args['sampler']}, seed {args['seed']}; "
        f"search space: "
        + "; ".join(s.describe() for s in space)
        + f". Best (mean over the training scenarios): {res.best_value:.4g} at "
        f"{_fmt(res.best, space)}. Study: `optuna-dashboard sqlite:///{out / 'study.db'}`.",
        "",
        "| scenario | role | default | tuned |",
        "|---|---|---|---|",
        *rows,
        "",
    ]
    _write_text(out / "summary.md", "\n".join(lines))
    blob = {
        "law": law,
        "best": res.best,  # points of the space: a scaled gain as its factor
        "controller": values,  # the law's parameters, per joint where scaled
        "best_value": res.best_value,
        "table": res.table,
        "trials": res.ntrials,
        "duration_s": res.duration_s,
    }
    write_json_atomic(out / "tune.json", blob)


def _check(args) -> list[Space]:
    """Every argument, before any work."""
    from rimp_arm.config.laws import resolve_law
    from rimp_arm.config.options import check_outputs, parse_sets

    resolve_law(args.law, "rimp-arm tune LAW")
    if args.trials < 1 or args.batch < 1:
        raise _error("--trials, --batch: allowed: integers >= 1")
    if args.workers < 0:
        raise _error(f"--workers {args.workers}: allowed: 0 (here) or a number of processes")
    if args.scheduler:
        from rimp_arm.studies.cluster import check_workers

        check_workers(args.scheduler, args.workers or None)
        if not args.scheduler.startswith(("tcp://", "tls://")):
            raise _error(f"--scheduler {args.scheduler}: allowed: an address tcp://HOST:PORT")
    space = parse_space(args.law, args.param)
    overrides = parse_sets(args.set)
    for scn in [*args.train, *args.heldout]:
        load_for_run(scn, overrides, args.law)
    if (Path(args.out) / "study.db").exists() and not args.resume:
        raise _error(
            f"--out {args.out}: holds an earlier study (study.db); allowed: another "
            "--out, or --resume to add trials to it up to --trials"
        )
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise _error(f"--out {args.out}: is a file; allowed: a folder")
    check_outputs([("--out", str(Path(args.out) / "summary.md"))])
    args.overrides = overrides
    return space


def cmd_tune(args: argparse.Namespace) -> int:
    try:
        space = _check(args)
    except ScenarioError as exc:
        print(f"rimp-arm: error: {exc}", file=sys.stderr)
        return 2
    echo = (lambda *a: None) if args.quiet else (lambda s: print(s, file=sys.stderr))
    out = Path(args.out)
    res = tune(
        args.law,
        args.train,
        args.heldout,
        args.objective,
        space,
        out,
        args.trials,
        args.batch,
        args.sampler,
        args.seed,
        args.overrides,
        args.workers,
        echo,
        args.scheduler,
    )
    write_outputs(out, args.law, res, {**vars(args), "space": space})
    print((out / "summary.md").read_text())
    print(f"tuned [controller]: {out / 'tuned.toml'}")
    return 0


def add_parsers(sub) -> None:
    from rimp_arm.config.options import add_set, command

    t = command(
        sub,
        "tune",
        "tune a law's parameters with Optuna on training scenarios; report on held-out ones",
        "rimp-arm tune mrac_spr --train electric_waist_swing --heldout electric_painting_line "
        "--objective rms_e --trials 32",
    )
    t.add_argument("law", help="the controller to tune (rimp-arm list)")
    t.add_argument("--train", nargs="+", required=True, help="training scenarios")
    t.add_argument("--heldout", nargs="*", default=[], help="held-out scenarios (evaluation)")
    t.add_argument(
        "--objective",
        choices=tuple(OBJECTIVES),
        default="within_1lsb",
        help="; ".join(f"{k}: {v[0]} {v[1]}" for k, v in OBJECTIVES.items()),
    )
    t.add_argument("--trials", type=int, default=64, help="the budget: trials in all")
    t.add_argument("--batch", type=int, default=16, help="trials asked and run as one Batch")
    t.add_argument("--sampler", choices=SAMPLERS, default="tpe", help="Optuna's TPE or CMA-ES")
    t.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    t.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=LO:HI[:log]",
        help="search range of a number parameter (default: the law's declared ones)",
    )
    t.add_argument(
        "--workers",
        type=int,
        default=0,
        help="Dask LocalCluster processes for the training scenarios (0: here)",
    )
    t.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a Dask scheduler, tcp://HOST:PORT, whose workers run the trials' batches",
    )
    t.add_argument("--out", default="out/tune", help="folder for study.db, tuned.toml, summary.md")
    t.add_argument("--resume", action="store_true", help="add trials to an earlier study")
    t.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    add_set(t, "override a scenario key of every scenario (repeatable)")
    t.set_defaults(func=cmd_tune)
