"""`rimp-arm train`: a decentralised per-joint policy (`rimp_arm.controllers.learned`)
learned through the vector environment, saved as a learned law (`learned:PATH.json`).

A training file (`scenarios/training/*.toml`) declares the training conditions, the
held-out ones printed beside training, and each policy class's budget:

    [train]                      # the conditions the policy is scored on
    scenario = ["combined_fault"]    # bundled names or paths (relative: to this file), cycled
    conditions = 6
    seed = 1
    [train.family]               # --set keys drawn uniformly in [lo, hi], per condition
    "plant.payload_mass" = [10.0, 40.0]
    [held_out]                   # the same keys; never used to choose anything
    ...
    [linear]                     # the budget of a class: generations x popsize candidates
    generations = 30
    popsize = 12
    sigma = 0.1

The search is an evolution strategy of the `cmaes` library (already the project's Optuna
sampler's): full-covariance CMA-ES for "linear" (18 parameters), the separable CMA-ES
(SepCMA, a diagonal covariance, linear cost in the dimension) for "mlp" (171). Both start
at the paper's law (24) with the arm's nominal K_p, which both classes contain. Each
generation runs every candidate, and the current mean, in every training condition: one
VecEnv per condition, one sub-environment per candidate, one batch rollout per interval.
A candidate's score is the environment's scaled reward per step (`rimp_arm.env._scale`),
averaged over the conditions; an episode that ends early forfeits its remaining steps.

The run keeps `checkpoint.pkl` (the strategy's state, its random stream included, and the
history) after every generation, so `--resume` continues exactly where it stopped: the
weights after 2 + 2 generations equal those after 4.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import pickle
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.errors import ScenarioError
from rimp_arm.files import write_atomic

#: a training file's budget keys per class, and their defaults
BUDGET_KEYS = {"generations": 30, "popsize": 12, "sigma": 0.5}
CHECKPOINT_FORMAT = "rimp-arm train checkpoint 1"
HISTORY_COLUMNS = (
    "generation",
    "episodes",
    "sim_s",
    "wall_s",
    "best",
    "median",
    "worst",
    "mean_train",
    "mean_held_out",
)


def training_dir() -> Path:
    """The bundled training files (`scenarios/training`)."""
    from rimp_arm.config.scenario import bundled

    return Path(next(iter(bundled().values()))).parent / "training"


# --------------------------------------------------------------------------- the file


@dataclass(frozen=True)
class Conditions:
    """Drawn conditions: condition i runs scenarios[i % k] with draws[key][i]."""

    scenarios: tuple[str, ...]
    family: Any  # declare.Family
    label: str
    #: --set keys of every condition, under the drawn ones
    overrides: dict[str, Any] = field(default_factory=dict)
    #: the scenarios as the file names them (a path relative to the file), for records
    names: tuple[str, ...] = ()

    def each(self) -> list[tuple[str, dict[str, Any]]]:
        """(scenario, --set keys) per condition: the claims engine's split of a family over
        its cycled scenarios (event times rounded to each one's physics step, under the
        conditions' overrides)."""
        from dataclasses import replace

        from rimp_arm.studies.claims.declare import split

        family = replace(self.family, scenarios=self.scenarios)
        out: list[Any] = [None] * family.conditions
        parts = split(family, self.scenarios[0], family.conditions, self.overrides)
        for scn, (idx, draws) in parts.items():
            for pos, i in enumerate(idx):
                out[i] = (scn, {**self.overrides, **{k: v[pos] for k, v in draws.items()}})
        return out

    def describe(self) -> dict[str, Any]:
        """The conditions as a record: the scenarios as the file names them (no path of
        this machine), the drawn values."""
        names = self.names or self.scenarios
        drawn = [{"scenario": names[i % len(names)], **d} for i, (_, d) in enumerate(self.each())]
        return {
            "scenarios": list(names),
            "overrides": dict(self.overrides),
            "conditions": self.family.conditions,
            "seed": self.family.seed,
            "family": {f.key: [f.lo, f.hi] for f in self.family.factors},
            "drawn": drawn,
        }


@dataclass(frozen=True)
class TrainingFile:
    path: Path
    train: Conditions
    held_out: Conditions
    budgets: dict[str, dict[str, Any]] = field(default_factory=dict)
    text: str = ""


def resolve_training(name: str) -> Path:
    """A bundled training file by name (`rimp1000`) or a path."""
    p = Path(name)
    if p.suffix == ".toml":
        if not p.is_file():
            raise ScenarioError(f"{name}: no such training file")
        return p
    bundled = training_dir() / f"{name}.toml"
    if bundled.is_file():
        return bundled
    allowed = ", ".join(sorted(q.stem for q in training_dir().glob("*.toml")))
    raise ScenarioError(f"{name}: no bundled training file; allowed: {allowed}, or PATH.toml")


def _conditions(raw: Any, path: Path, table: str) -> Conditions:
    from rimp_arm.config.scenario import bundled
    from rimp_arm.studies.claims.declare import Factor, Family

    def bad(key: str, allowed: str) -> ScenarioError:
        return ScenarioError(f"{path}: [{table}].{key}: allowed: {allowed}")

    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: [{table}]: missing; allowed: a table (see `train --help`)")
    known = {"scenario", "conditions", "seed", "family", "overrides"}
    for key in raw:
        if key not in known:
            raise bad(key, "one of " + ", ".join(sorted(known)))
    names = raw.get("scenario")
    if isinstance(names, str):
        names = [names]
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise bad("scenario", "a scenario name or path, or a list of them")
    scenarios = []
    for n in names:
        if n in bundled():
            scenarios.append(n)
        elif (path.parent / n).is_file():
            scenarios.append(str((path.parent / n).resolve()))
        else:
            raise bad("scenario", f"bundled names ({', '.join(bundled())}) or paths; got {n!r}")
    n = raw.get("conditions", 4)
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 256:
        raise bad("conditions", "an integer in 1..256")
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise bad("seed", "an integer >= 0")
    fam = raw.get("family", {})
    if not isinstance(fam, dict):
        raise bad("family", 'a table of "--set key" = [lo, hi]')
    factors = []
    for key, bounds in fam.items():
        ok = (
            isinstance(bounds, list)
            and len(bounds) == 2
            and all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)
            and all(math.isfinite(b) for b in bounds)
            and bounds[0] <= bounds[1]
        )
        if not ok:
            raise bad(f"family.{key!r}", "[lo, hi], two finite numbers with lo <= hi")
        factors.append(Factor(key, float(bounds[0]), float(bounds[1])))
    over = raw.get("overrides", {})
    if not isinstance(over, dict):
        raise bad("overrides", '{ "section.key" = value, ... } (as --set)')
    family = Family(tuple(factors), n, seed)
    return Conditions(tuple(scenarios), family, table, dict(over), tuple(names))


def read_training(name: str) -> TrainingFile:
    path = resolve_training(name)
    text = path.read_text(encoding="utf-8")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    from rimp_arm.controllers.learned import KINDS

    for key in raw:
        if key not in ("train", "held_out", *KINDS):
            raise ScenarioError(
                f"{path}: [{key}]: unknown table; allowed: [train], [held_out], "
                + ", ".join(f"[{k}]" for k in KINDS)
            )
    budgets = {}
    for kind in KINDS:
        b = dict(BUDGET_KEYS)
        given = raw.get(kind, {})
        if not isinstance(given, dict):
            raise ScenarioError(
                f"{path}: [{kind}]: allowed: a table of {', '.join(BUDGET_KEYS)}; got {given!r:.40}"
            )
        for key, value in given.items():
            if key not in BUDGET_KEYS:
                raise ScenarioError(
                    f"{path}: [{kind}].{key}: unknown; allowed: {', '.join(BUDGET_KEYS)}"
                )
            b[key] = value
        budgets[kind] = _check_budget(b, f"{path}: [{kind}]")
    return TrainingFile(
        path.resolve(),
        _conditions(raw.get("train"), path, "train"),
        _conditions(raw.get("held_out"), path, "held_out"),
        budgets,
        text,
    )


def _check_budget(b: dict[str, Any], where: str) -> dict[str, Any]:
    g, p, s = b["generations"], b["popsize"], b["sigma"]
    if isinstance(g, bool) or not isinstance(g, int) or not 1 <= g <= 100000:
        raise ScenarioError(f"{where}: generations: allowed: an integer in 1..100000; got {g!r}")
    if isinstance(p, bool) or not isinstance(p, int) or not 2 <= p <= 1024:
        raise ScenarioError(f"{where}: popsize: allowed: an integer in 2..1024; got {p!r}")
    ok = isinstance(s, int | float) and not isinstance(s, bool) and math.isfinite(s) and 0 < s <= 10
    if not ok:
        raise ScenarioError(f"{where}: sigma: allowed: a number in (0, 10]; got {s!r}")
    return {"generations": g, "popsize": p, "sigma": float(s)}


# --------------------------------------------------------------------------- rollouts


class Evaluator:
    """Scores weights (m, njoint, n) in a set of conditions: one VecEnv of m
    sub-environments per condition; the score of each is its mean reward per step."""

    def __init__(
        self, conds: Conditions, m: int, kind: str, where: str, like: Evaluator | None = None
    ) -> None:
        """like: the training's evaluator, whose arm and period these conditions must have
        and whose K_ref, lsb and period the weights are scored with (as the saved law runs)."""
        from rimp_arm.controllers.learned import PREVIEW
        from rimp_arm.env import VecEnv
        from rimp_arm.env._scale import bound_counts

        self.kind, self.m = kind, m
        self.envs = []
        for i, (scn, values) in enumerate(conds.each()):
            try:
                env = VecEnv(scn, m, scaled=False, preview=PREVIEW, nthread=None, overrides=values)
            except ScenarioError as exc:
                raise ScenarioError(f"{where}: condition {i} ({scn}, {values}): {exc}") from None
            self.envs.append(env)
        first = self.envs[0].config.scn
        models = {e.config.scn["scenario"]["model"] for e in self.envs}
        periods = {e.config.scn["controller"]["period"] for e in self.envs}
        if len(models) > 1 or len(periods) > 1:
            raise ScenarioError(
                f"{where}: the conditions mix arms {sorted(models)} or periods "
                f"{sorted(periods)}; allowed: one arm and one [controller].period"
            )
        self.model = first["scenario"]["model"]
        self.period = float(first["controller"]["period"])
        self.bits = int(first["plant"]["encoder_bits"])
        if like is not None and (like.model, like.period) != (self.model, self.period):
            raise ScenarioError(
                f"{where}: the conditions run the {self.model} arm at {self.period!r} s, the "
                f"training ones the {like.model} arm at {like.period!r} s; allowed: the "
                "training's arm and [controller].period (the learned law refuses others)"
            )
        # K_ref: the arm's measured 1/g of model (5), the gain fixed_p follows; an arm
        # without one (the electric) gets what fixed_p runs with there, its fallback
        from rimp_arm.controllers.sampled_proportional import NOMINAL_KP

        kp = self.envs[0].nominal.get("kp", NOMINAL_KP)
        self.kp_ref = np.asarray(kp, dtype=float)
        self.lsb = 2 * math.pi / 2**self.bits
        if like is not None:  # scored as the saved law runs: the training's K_ref and lsb
            self.kp_ref, self.lsb = like.kp_ref, like.lsb
        self.bounds = [
            bound_counts(e.config.scn["plant"]["encoder_bits"], e.core.scale) for e in self.envs
        ]
        self.steps = [int(e.core.nint) for e in self.envs]  # the intervals an episode has
        self.sim_s = sum(e.core.duration for e in self.envs)

    def score(self, theta: np.ndarray) -> np.ndarray:
        """(m,) mean over the conditions of each weight set's reward per step."""
        out = np.zeros(self.m)
        for env, bound, steps in zip(self.envs, self.bounds, self.steps, strict=True):
            out += self._episode(env, bound, steps, theta)
        return out / len(self.envs)

    def _episode(self, env, bound, steps, theta) -> np.ndarray:
        from rimp_arm.controllers.learned import command
        from rimp_arm.env._scale import scaled_reward

        obs, _ = env.reset(seed=0)
        u = np.zeros((self.m, 3))
        total = np.zeros(self.m)
        alive = np.ones(self.m, dtype=bool)
        for _ in range(steps):
            u = command(
                self.kind,
                theta,
                obs["encoder"],
                obs["reference"],
                u,
                self.kp_ref,
                self.period,
                self.lsb,
            )
            obs, _, term, trunc, info = env.step(u)
            if "err_lsb" in info:
                total += np.where(alive, scaled_reward(info["err_lsb"], bound), 0.0)
            alive &= ~(term | trunc)
            if not alive.any():
                break
        return total / steps

    def close(self) -> None:
        for env in self.envs:
            env.close()


# --------------------------------------------------------------------------- training


def _optimizer(kind: str, mean: np.ndarray, budget: dict[str, Any], seed: int):
    import cmaes

    cls = cmaes.CMA if kind == "linear" else cmaes.SepCMA
    return cls(mean=mean, sigma=budget["sigma"], seed=seed, population_size=budget["popsize"])


def _versions() -> dict[str, str]:
    import cmaes
    import mujoco

    from rimp_arm._version import __version__

    return {
        "rimp-arm": __version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "cmaes": getattr(cmaes, "__version__", "?"),
        "python": sys.version.split()[0],
    }


def search_scale(kind: str) -> np.ndarray:
    """Per weight, the change that one unit of the strategy's step makes (the search runs
    on weights / scale, so that sigma means the same for every weight): a tenth of law
    (24)'s z-weight; 0.005 of a unit current for the offsets (a bias of 0.01 moves a joint
    about a third of an encoder count per interval); 0.3 for the network's weights."""
    from rimp_arm.controllers.learned import PREVIEW, SIZES

    if kind == "linear":
        one = np.array([0.1] * (PREVIEW + 1) + [0.1, 0.005, 0.005])
    else:
        one = np.full(SIZES[kind], 0.3)
    return np.tile(one, 3)


def _start(kind: str, seed: int) -> np.ndarray:
    from rimp_arm.controllers.learned import law24_weights

    return law24_weights(kind, 3, np.random.default_rng(seed)).ravel()


def train(
    spec: TrainingFile,
    kind: str,
    out: Path,
    *,
    generations: int,
    popsize: int,
    sigma: float,
    seed: int,
    resume: bool = False,
    eval_every: int = 5,
    echo=None,
) -> dict[str, Any]:
    """Train; write out/policy.json, out/history.csv, out/curve.png; return the record."""
    import pandas as pd

    budget = {"generations": generations, "popsize": popsize, "sigma": sigma}
    _check_budget(budget, "train")
    ckpt_path = out / "checkpoint.pkl"
    ident = {
        "spec_sha256": hashlib.sha256(spec.text.encode()).hexdigest(),
        "kind": kind,
        "popsize": popsize,
        "sigma": sigma,
        "seed": seed,
    }
    state = None
    if ckpt_path.exists():
        if not resume:
            raise ScenarioError(
                f"{ckpt_path}: a training is kept here; allowed: --resume to continue it, or "
                "another --out"
            )
        state = _read_checkpoint(ckpt_path, ident)
        if generations < state["generation"]:
            raise ScenarioError(
                f"--generations {generations}: the kept training has run "
                f"{state['generation']}; allowed: >= {state['generation']}"
            )
    say = echo or (lambda s: None)
    trainer = Evaluator(spec.train, popsize + 1, kind, f"{spec.path}: [train]")
    held = Evaluator(spec.held_out, 1, kind, f"{spec.path}: [held_out]", like=trainer)
    start = _start(kind, seed)
    shape = (3, start.size // 3)
    scale = search_scale(kind)
    try:
        if state is None:
            opt = _optimizer(kind, start / scale, budget, seed)
            s24_held = float(held.score(start.reshape(1, *shape))[0])
            state = {
                "generation": 0,
                "opt": opt,
                "history": [],
                "wall_s": 0.0,
                "law24_held_out": s24_held,
                "law24_train": None,
            }
        opt = state["opt"]
        say(
            f"train {kind}: {opt.dim} weights, {popsize} candidates x "
            f"{len(trainer.envs)} conditions per generation; law (24) at nominal K_p scores "
            f"held-out {state['law24_held_out']:.4f}"
        )
        while state["generation"] < generations:
            t0 = time.perf_counter()
            xs = [opt.ask() for _ in range(popsize)]
            thetas = (np.stack([*xs, opt.mean]) * scale).reshape(popsize + 1, *shape)
            scores = trainer.score(thetas)
            opt.tell([(x, -float(s)) for x, s in zip(xs, scores[:popsize], strict=True)])
            g = state["generation"] + 1
            if state["law24_train"] is None:  # generation 1's mean is the start: law (24)
                state["law24_train"] = float(scores[popsize])
            heldout = math.nan
            if g % eval_every == 0 or g == generations:
                heldout = float(held.score((opt.mean * scale).reshape(1, *shape))[0])
            state["wall_s"] += time.perf_counter() - t0
            pop = scores[:popsize]
            row = {
                "generation": g,
                "episodes": g * (popsize + 1) * len(trainer.envs),
                "sim_s": g * (popsize + 1) * trainer.sim_s,
                "wall_s": state["wall_s"],
                "best": float(pop.max()),
                "median": float(np.median(pop)),
                "worst": float(pop.min()),
                "mean_train": float(scores[popsize]),
                "mean_held_out": heldout,
            }
            state["history"].append(row)
            state["generation"] = g
            _write_checkpoint(ckpt_path, {**state, "ident": ident})
            line = (
                f"generation {g}/{generations}: candidates best {row['best']:.4f} median "
                f"{row['median']:.4f}; mean (the policy) train {row['mean_train']:.4f}"
            )
            if not math.isnan(heldout):
                line += f", held-out {heldout:.4f}"
            say(line + f" [{row['wall_s']:.0f} s]")
        theta = (opt.mean * scale).reshape(shape)
        final_held = float(held.score(theta[None])[0])
        final_train = float(trainer.score(np.repeat(theta[None], popsize + 1, axis=0))[0])
    finally:
        trainer.close()
        held.close()
    hist = pd.DataFrame(state["history"], columns=list(HISTORY_COLUMNS))
    record = {
        "trained_by": f"rimp-arm train {_named(spec.path)} --policy {kind} --seed {seed}",
        "training_file": spec.path.name,
        "training_file_sha256": ident["spec_sha256"],
        "optimizer": "cmaes.CMA" if kind == "linear" else "cmaes.SepCMA",
        "seed": seed,
        "budget": {
            **budget,
            "episodes": int(hist["episodes"].iloc[-1]) if len(hist) else 0,
            "simulated_s": float(hist["sim_s"].iloc[-1]) if len(hist) else 0.0,
            "wall_s": round(float(state["wall_s"]), 1),
        },
        "train": spec.train.describe(),
        "held_out": spec.held_out.describe(),
        "reward": {
            "what": "scaled env reward per step (rimp_arm.env._scale), mean over conditions",
            "law24_train": state["law24_train"],
            "law24_held_out": state["law24_held_out"],
            "train": final_train,
            "held_out": final_held,
        },
        "versions": _versions(),
    }
    from rimp_arm.config.learned import policy_json

    text = policy_json(
        kind, theta, trainer.kp_ref, trainer.lsb, trainer.period, trainer.model, record
    )
    _write_text(out / "policy.json", text)
    write_atomic(out / "history.csv", lambda tmp: hist.to_csv(tmp, index=False))
    write_atomic(out / "curve.png", lambda tmp: _curve(hist, state, kind, tmp), suffix=".png")
    return record


def _named(path: Path) -> str:
    """How `rimp-arm train` names the file: a bundled one by its name."""
    bundled = training_dir() / f"{path.stem}.toml"
    return path.stem if bundled.is_file() and bundled.resolve() == path else str(path)


def _write_text(path: Path, text: str) -> None:
    def write(tmp: str) -> None:
        Path(tmp).write_text(text, encoding="utf-8")

    write_atomic(path, write)


def _write_checkpoint(path: Path, state: dict[str, Any]) -> None:
    # the strategy's attributes as they are: cmaes's own pickle leaves out its random
    # stream and keeps only a triangle of the covariance (symmetrised on load), and a
    # resumed training must draw exactly the candidates an uninterrupted one would
    opt = state["opt"]
    kept = {**state, "opt": (type(opt).__name__, dict(vars(opt)))}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            pickle.dump({"format": CHECKPOINT_FORMAT, **kept}, f)

    write_atomic(path, write)


def _read_checkpoint(path: Path, ident: dict[str, Any]) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)  # our own file, written atomically by this command
    except Exception as exc:  # a foreign or damaged file: say so, never a traceback
        raise ScenarioError(f"{path}: not a readable checkpoint: {type(exc).__name__}") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ScenarioError(f"{path}: not a checkpoint of `rimp-arm train`")
    import cmaes

    name, attrs = state["opt"]
    opt = object.__new__({"CMA": cmaes.CMA, "SepCMA": cmaes.SepCMA}[name])
    opt.__dict__.update(attrs)
    state["opt"] = opt
    kept = state.get("ident", {})
    for key, value in ident.items():
        if kept.get(key) != value:
            shown = "the training file's text" if key == "spec_sha256" else key
            raise ScenarioError(
                f"--resume: {path} was made with another {shown} ({kept.get(key)!r:.20}, now "
                f"{value!r:.20}); allowed: the same file and options, or another --out"
            )
    return state


def _curve(hist, state: dict[str, Any], kind: str, tmp: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    x = hist["episodes"]
    ax.fill_between(x, hist["worst"], hist["best"], color="C0", alpha=0.15, label="candidates")
    ax.plot(x, hist["median"], color="C0", lw=1, label="candidates' median")
    ax.plot(x, hist["mean_train"], color="C1", lw=2, label="policy (mean), training")
    h = hist.dropna(subset=["mean_held_out"])
    ax.plot(h["episodes"], h["mean_held_out"], "o-", color="C2", label="policy, held-out")
    if state.get("law24_train") is not None:
        ax.axhline(state["law24_train"], color="C1", ls="--", lw=1, label="law (24), training")
    ax.axhline(state["law24_held_out"], color="C2", ls="--", lw=1, label="law (24), held-out")
    ax.set_xlabel("episodes simulated")
    ax.set_ylabel("reward per step (scaled)")
    ax.set_title(f"rimp-arm train: {kind} policy")
    lo = min(float(hist["median"].min()), state["law24_held_out"]) - 0.02
    hi = max(float(hist["best"].max()), float(hist["mean_train"].max())) + 0.01
    ax.set_ylim(max(0.0, lo), min(1.0, hi))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(tmp, format="png")
    plt.close(fig)


# --------------------------------------------------------------------------- command


def cmd_train(args: argparse.Namespace) -> int:
    try:
        import gymnasium  # noqa: F401  (the vector environment's base)
    except ImportError:
        raise ScenarioError(
            "rimp-arm train runs through the vector environment, which needs Gymnasium; "
            "allowed: pip install 'rimp-arm[gym]'"
        ) from None
    spec = read_training(args.file)
    budget = dict(spec.budgets[args.policy])
    for key in BUDGET_KEYS:
        if getattr(args, key) is not None:
            budget[key] = getattr(args, key)
    budget = _check_budget(budget, "the command line")
    if args.seed < 0 or args.seed >= 2**32:
        raise ScenarioError(f"--seed {args.seed}: allowed: an integer in 0..2**32 - 1")
    if isinstance(args.eval_every, int) and args.eval_every < 1:
        raise ScenarioError(f"--eval-every {args.eval_every}: allowed: an integer >= 1")
    out = Path(args.out or f"out/train/{spec.path.stem}_{args.policy}")
    echo = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    rec = train(
        spec,
        args.policy,
        out,
        seed=args.seed,
        resume=args.resume,
        eval_every=args.eval_every,
        echo=echo,
        **budget,
    )
    r, b = rec["reward"], rec["budget"]
    print(f"policy: {out / 'policy.json'}  (run it: --controller learned:{out / 'policy.json'})")
    print(f"learning curve: {out / 'curve.png'}; history: {out / 'history.csv'}")
    print("reward per step     training   held-out")
    print(f"  law (24), start   {r['law24_train']:.4f}     {r['law24_held_out']:.4f}")
    print(f"  learned {args.policy:<9s} {r['train']:.4f}     {r['held_out']:.4f}")
    print(
        f"budget: {b['generations']} generations x {b['popsize']} candidates, "
        f"{b['episodes']} episodes ({b['simulated_s']:.0f} s simulated), {b['wall_s']:.0f} s"
    )
    return 0


def add_parsers(sub) -> None:
    from rimp_arm.config.options import command
    from rimp_arm.controllers.learned import KINDS

    t = command(
        sub,
        "train",
        "train a decentralised per-joint policy through the vector env (a learned law)",
        "rimp-arm train rimp1000 --policy linear --out out/train/rimp1000_linear",
    )
    t.add_argument("file", help="a training file: bundled name (scenarios/training) or PATH.toml")
    t.add_argument("--policy", choices=KINDS, default="linear", help="the policy class")
    t.add_argument("--out", default=None, help="folder (default out/train/<file>_<policy>)")
    t.add_argument("--generations", type=int, default=None, help="budget (default: the file's)")
    t.add_argument("--popsize", type=int, default=None, help="candidates per generation")
    t.add_argument("--sigma", type=float, default=None, help="the strategy's initial step")
    t.add_argument("--seed", type=int, default=0, help="the strategy's and the start's seed")
    t.add_argument(
        "--eval-every", type=int, default=5, help="held-out evaluation every N generations"
    )
    t.add_argument("--resume", action="store_true", help="continue the training kept in --out")
    t.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    t.set_defaults(func=cmd_train)
