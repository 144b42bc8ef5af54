"""Sweeps and Monte Carlo: `rimp-arm sweep` / `rimp_arm.sweep(...)`.

The sweep points (a grid's cartesian product x random draws) are grouped by the values of
the keys that cannot differ within one batch (`runner.per_sim_keys`), each group is cut
into chunks, and each chunk runs as ONE `mujoco.batch.Batch` (`runner.run_scenario` on a
list of scenarios) in a Dask worker. Every row equals a single run with the same --set
values (tests/test_sweep.py). Finished chunks are written as one Parquet part file each, so
an interrupt keeps them and `--resume` runs only the rest.

Heavy imports (pandas, dask, matplotlib, the runner) are inside functions: `import rimp_arm`
imports this module (to export `sweep`); it loads no more than rimp_arm.model already has
(mujoco, dm_control).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import sys
import tempfile
import time
import traceback
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rimp_arm.model import JOINTS

if TYPE_CHECKING:
    import pandas as pd

    from rimp_arm.config.scenario import Scenario

#: simulations per Batch: per core, compile included, a 20 s run gives 1.9x the throughput
#: of single runs at 8, 2.1x at 32 and 2.3x at 64 and 128 (benchmarks/bench_sweep.py); 64 is
#: on the plateau and still cuts 1000 runs into 16 chunks to spread over the workers
DEFAULT_CHUNK = 64
#: the wall-clock figures of a row are its chunk's (the batch shares the clock)
WALL_COLUMNS = ("wall_time_s", "real_time_factor", "sim_seconds_per_wall_second")
DISTRIBUTIONS = "uniform(LO,HI) | normal(MU,SD) | choice(A,B,...)"
#: keys drawn from uniform/normal that must lie on the physics grid (rounded to it)
_TIME_KEY = re.compile(r"^(events\.\d+\.t|scenario\.duration|controller\.period)$")
_NOT_SWEPT = {
    "scenario.nsim": "a sweep point is one simulation; sweep the parameters instead",
    "controller.name": "use --controller NAME (repeatable)",
}
_PART_VERSION = 1  # bump when the row layout changes: part files of older layouts are rerun


# --------------------------------------------------------------------------- sweep points


def _error(msg: str) -> Exception:
    from rimp_arm.errors import ScenarioError

    return ScenarioError(msg)


def parse_value(text: str, where: str = "") -> Any:
    """A value as for --set (TOML, else a string); a refusal names `where` (the option,
    key and the whole value it came in, e.g. "--random KEY=choice(a,=)") and the part."""
    from rimp_arm.config.scenario import parse_value as _parse
    from rimp_arm.errors import ScenarioError

    try:
        return _parse(text)
    except ScenarioError as exc:
        if not where:
            raise
        raise _error(
            f"{where}: the value {text!r} is not a TOML value; allowed: a number, true or "
            'false, a list [a, b, c], a "quoted string" or a bare word'
        ) from exc


@dataclass(frozen=True)
class Distribution:
    """A --random distribution: uniform(lo, hi), normal(mu, sd) or choice(values)."""

    kind: str
    args: tuple[Any, ...]
    text: str

    def draw(self, rng: np.random.Generator, n: int) -> list[Any]:
        if self.kind == "uniform":
            return [float(x) for x in rng.uniform(self.args[0], self.args[1], n)]
        if self.kind == "normal":
            return [float(x) for x in rng.normal(self.args[0], self.args[1], n)]
        return [self.args[int(i)] for i in rng.integers(0, len(self.args), n)]


def split_values(text: str) -> list[str]:
    """Split at commas outside brackets and quotes: "[1,2],[3,4]" -> ["[1,2]", "[3,4]"]."""
    out, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def _key_value(option: str, item: str) -> tuple[str, str]:
    if "=" not in item:
        raise _error(f"{option} {item}: use KEY=VALUES (KEY as for --set)")
    key, value = item.split("=", 1)
    key = key.strip()
    if key in _NOT_SWEPT:
        raise _error(f"{option} {key}: cannot be swept; {_NOT_SWEPT[key]}")
    return key, value.strip()


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """--grid KEY=V1,V2,... (values as TOML, like --set) -> {key: values}."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, text = _key_value("--grid", item)
        parts = split_values(text)
        if key in grid:
            raise _error(f"--grid {key}: given twice; give every value in one --grid")
        if not text or any(p == "" for p in parts):
            raise _error(f"--grid {key}: give one or more values: KEY=V1,V2,...")
        grid[key] = [parse_value(p, f"--grid {key}={text}") for p in parts]
    return grid


def parse_distribution(key: str, text: str) -> Distribution:
    """ "uniform(1, 2)" -> Distribution; errors name the key and what is allowed."""
    m = re.fullmatch(r"\s*(\w+)\s*\((.*)\)\s*", text)
    if not m or m.group(1) not in ("uniform", "normal", "choice"):
        raise _error(f"--random {key}={text}: must be {DISTRIBUTIONS}")
    kind = m.group(1)
    args = [parse_value(a, f"--random {key}={text}") for a in split_values(m.group(2))]
    if kind == "choice":
        if not m.group(2).strip():
            raise _error(f"--random {key}={text}: choice needs one or more values")
        return Distribution(kind, tuple(args), text)
    nums = [a for a in args if isinstance(a, int | float) and not isinstance(a, bool)]
    if len(args) != 2 or len(nums) != 2 or not all(math.isfinite(a) for a in nums):
        raise _error(f"--random {key}={text}: {kind} takes two finite numbers")
    a, b = (float(x) for x in nums)
    if kind == "uniform" and not a < b:
        raise _error(f"--random {key}={text}: uniform(LO,HI) needs LO < HI")
    if kind == "normal" and not b > 0:
        raise _error(f"--random {key}={text}: normal(MU,SD) needs SD > 0")
    return Distribution(kind, (a, b), text)


def parse_random(items: Sequence[str]) -> dict[str, Distribution]:
    out: dict[str, Distribution] = {}
    for item in items:
        key, text = _key_value("--random", item)
        if key in out:
            raise _error(f"--random {key}: given twice")
        out[key] = parse_distribution(key, text)
    return out


def _as_distribution(key: str, spec: Any) -> Distribution:
    if isinstance(spec, Distribution):
        return spec
    if isinstance(spec, str):
        return parse_distribution(key, spec)
    if isinstance(spec, tuple | list) and spec and isinstance(spec[0], str):
        if spec[0] == "choice":
            return parse_distribution(key, "choice(" + ",".join(map(json.dumps, spec[1:])) + ")")
        return parse_distribution(key, f"{spec[0]}({','.join(map(repr, spec[1:]))})")
    raise _error(f"random {key}: must be a string {DISTRIBUTIONS} or a tuple like it")


def check_keys(grid: Mapping[str, Any], random: Mapping[str, Any]) -> None:
    """A key is swept one way: on the grid or drawn, not both."""
    for key in random:
        if key in grid:
            raise _error(f"--random {key}: also given as --grid; sweep a key one way")


def check_seed(seed: Any) -> None:
    """The draws' seed: an integer >= 0 (what numpy's PCG64 takes); numpy integers too."""
    import operator

    try:
        ok = not isinstance(seed, bool) and operator.index(seed) >= 0
    except TypeError:
        ok = False
    if not ok:
        raise _error(f"--seed {seed!r}: must be an integer >= 0")


def sweep_points(
    grid: Mapping[str, Sequence[Any]],
    random: Mapping[str, Distribution],
    samples: int,
    seed: int,
    timestep: float,
) -> tuple[list[str], list[dict[str, Any]], list[int]]:
    """(swept keys, one {key: value} per point, the sample index of each point).

    Points are the grid's cartesian product (the first key varies slowest), each with
    `samples` draws of the random keys; the draws come from one numpy PCG64 stream seeded
    with `seed`, key by key in the order given, in the driver: the table does not depend
    on chunking, workers or completion order. Drawn times are rounded to `timestep` (s)."""
    check_keys(grid, random)
    check_seed(seed)
    if random and samples < 1:
        raise _error(f"--samples {samples}: must be an integer >= 1")
    if not random and samples != 1:
        raise _error(
            f"--samples {samples}: draws of --random keys; without --random every run of a "
            "point is the same (runs are deterministic)"
        )
    keys = [*grid, *random]
    combos: list[dict[str, Any]] = [{}]
    for key, values in grid.items():
        combos = [{**c, key: v} for c in combos for v in values]
    n = len(combos) * samples
    rng = np.random.default_rng(seed)
    drawn = {key: dist.draw(rng, n) for key, dist in random.items()}
    for key, dist in random.items():
        if _TIME_KEY.match(key) and dist.kind != "choice":  # onto the physics grid
            drawn[key] = [round(round(v / timestep) * timestep, 9) for v in drawn[key]]
    points, sample = [], []
    for g, combo in enumerate(combos):
        for s in range(samples):
            p = g * samples + s
            points.append({**combo, **{k: drawn[k][p] for k in random}})
            sample.append(s)
    return keys, points, sample


# --------------------------------------------------------------------------- chunks


@dataclass
class Chunk:
    """Simulations of one controller that share every non-per-simulation key: one Batch."""

    id: str
    controller: str
    points: list[int]
    scenarios: list[Scenario] = field(repr=False)
    fixed: dict[str, Any] = field(default_factory=dict)  # the non-per-sim swept values
    per_sim: dict[str, list[Any]] = field(default_factory=dict)

    def describe(self) -> str:
        """The chunk's parameters, for a failure report."""
        vals = {**self.fixed, **self.per_sim}
        return f"controller {self.controller}, points {self.points}, values {vals}"


def _json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, default=repr)


def _split(ids: list[int], size: int) -> list[list[int]]:
    # balanced: 100 at 64 -> 50 + 50, not 64 + 36 (the two batches take equally long)
    n = max(1, math.ceil(len(ids) / size))
    return [list(map(int, a)) for a in np.array_split(np.array(ids), n) if len(a)]


def _law_of(scenario, ctrl, keys, overrides, first) -> str:
    """The law's name (None: the file's own), checked against the swept controller keys."""
    from rimp_arm.config.laws import resolve_law
    from rimp_arm.controllers import REGISTRY
    from rimp_arm.engine.runner import load_for_run

    # the file's own law: a parameter it lacks is load's error ("unknown parameter")
    name = ctrl or load_for_run(scenario, {**overrides, **first}, None)["controller"]["name"]
    if name not in REGISTRY:  # load_for_run's message names the allowed laws
        load_for_run(scenario, overrides, name)
    for key in keys:
        sec, _, param = key.partition(".")
        law = resolve_law(name)
        if sec == "controller" and param != "period" and param not in law.params:
            have = ", ".join(law.params) or "(none)"
            raise _error(
                f"{key}: not a parameter of controller {name} (its parameters: {have}); "
                "sweep it with a --controller that has it"
            )
    return name


def _chunk_id(name, seed, part, keys, points, scns) -> str:
    """What a chunk's part file is named by: everything its rows depend on."""
    import mujoco

    from rimp_arm._version import __version__

    blob = {
        "layout": _PART_VERSION,
        "versions": [__version__, mujoco.__version__],
        "controller": name,
        "seed": seed,
        "points": part,
        "values": [{k: points[i][k] for k in keys} for i in part],
        "scenarios": [[s.path, s.data] for s in scns],
    }
    from rimp_arm.config.laws import is_file_law, law_digest

    if is_file_law(name):  # a law named by its file: its content too (only then: other keys stay)
        blob["law_file"] = law_digest(name)
    return hashlib.sha256(_json(blob).encode()).hexdigest()[:20]


def plan(
    scenario: str,
    controllers: Sequence[str | None],
    keys: Sequence[str],
    points: Sequence[Mapping[str, Any]],
    overrides: Mapping[str, Any],
    chunk_size: int = DEFAULT_CHUNK,
    seed: int = 0,
    note: Callable[[str], None] | None = None,
) -> list[Chunk]:
    """Validate every point (ScenarioError names the point and key) and cut the sweep into
    chunks: per controller, points grouped by the values of the swept keys that may not
    differ in one batch, each group split into balanced chunks of <= chunk_size. None as a
    controller: the scenario's own (as `rimp-arm run` without --controller)."""

    from rimp_arm.config.scenario import ScenarioError
    from rimp_arm.engine.runner import load_batch, load_for_run, per_sim_keys

    if chunk_size < 1:
        raise _error(f"--chunk-size {chunk_size}: must be an integer >= 1")
    for key in keys:
        if key in overrides:
            raise _error(f"--set {key}: also swept; give it either to --set or sweep it")
    chunks = []
    for ctrl in controllers:
        first = {k: points[0][k] for k in keys}
        name = _law_of(scenario, ctrl, keys, overrides, first)
        base = load_for_run(scenario, {**overrides, **first}, ctrl, note)
        batchable = set(per_sim_keys(base))
        vary = [k for k in keys if k in batchable]
        fixed_keys = [k for k in keys if k not in batchable]
        groups: dict[str, list[int]] = {}
        for i, p in enumerate(points):
            groups.setdefault(_json([p[k] for k in fixed_keys]), []).append(i)
        for ids in groups.values():
            fixed = {k: points[ids[0]][k] for k in fixed_keys}
            for part in _split(ids, chunk_size):
                per_sim = {k: [points[i][k] for i in part] for k in vary}
                try:
                    if per_sim:
                        scns = load_batch(scenario, {**overrides, **fixed}, ctrl, per_sim)
                    else:
                        one = load_for_run(
                            scenario, {**overrides, **fixed, "scenario.nsim": 1}, ctrl
                        )
                        scns = [one] * len(part)
                except ScenarioError as exc:
                    raise _error(
                        f"sweep (controller {name}, points {part[0]}..{part[-1]}): {exc}"
                    ) from None
                ident = _chunk_id(name, seed, part, keys, points, scns)
                chunks.append(Chunk(ident, name, part, scns, fixed, per_sim))
    return chunks


# --------------------------------------------------------------------------- the worker


def _value(v: Any) -> Any:
    return float("nan") if v is None else v


def flatten_metrics(m: Mapping[str, Any]) -> dict[str, Any]:
    """A simulation's metrics dict (`RunResult.per_sim[i]`) as flat columns:
    top-level scalars by name (`tool_path_rms_mm`, `diverged`, ...), `joints.<joint>.<metric>`,
    `events.<i>.<t|type|key>` (the event type's own keys, e.g. a supply step's scale),
    `events.<i>.<before|after>.n` /
    `events.<i>.<before|after>.<metric>.<joint>` (i: the event's index in the scenario
    file, as `--set events.<i>.t` names it, whatever the times); None -> NaN.
    `controller` and `nsim` (1) are left out."""
    out: dict[str, Any] = {}
    for k, v in m.items():
        if k in ("joints", "events", "controller", "nsim", "pooled", "per_sim"):
            continue
        if isinstance(v, list):  # e.g. problems: one string, "; "-separated ("" = none)
            v = "; ".join(map(str, v)) if all(isinstance(x, str) for x in v) else _json(v)
        out[k] = _value(v)
    for joint, d in m["joints"].items():
        for k, v in d.items():
            out[f"joints.{joint}.{k}"] = _value(v)
    for i, ev in enumerate(m["events"]):
        for k, v in ev.items():  # t, type and the event type's own keys (as given)
            if k not in ("before", "after"):
                out[f"events.{i}.{k}"] = _value(v)
        for when in ("before", "after"):
            w = ev[when]
            out[f"events.{i}.{when}.n"] = w.get("n", 0)
            for k, v in w.items():
                if k != "n":
                    for joint, x in zip(m["joints"], v, strict=True):
                        out[f"events.{i}.{when}.{k}.{joint}"] = _value(x)
    return out


def run_chunk(scenarios: Sequence[Scenario], nthread: int = 1) -> list[dict[str, Any]]:
    """The worker's task: one Batch of the chunk's simulations (built here: a Batch does
    not pickle; the model's compile loads the plugin) -> one flat metrics dict per
    simulation. nthread 1: Dask runs one task per worker thread, one worker per core."""
    import mujoco

    from rimp_arm._version import __version__
    from rimp_arm.engine.runner import run_scenario

    _quiet_cancellations()  # in the worker that runs it: a Ctrl-C cancels the chunk
    res = run_scenario(list(scenarios), nthread=nthread)
    versions = {"rimp_arm_version": __version__, "mujoco_version": mujoco.__version__}
    return [{**flatten_metrics(m), **versions} for m in res.per_sim]


# --------------------------------------------------------------------------- files


def _atomic(path: Path, write: Callable[[str], None]) -> None:
    """write(tmp) then rename: an interrupt never leaves a half-written file."""
    from rimp_arm.files import write_atomic

    write_atomic(path, write)


def _rows_frame(chunk: Chunk, rows: list[dict[str, Any]], keys, points, samples, seed):
    import pandas as pd

    out = []
    for i, row in zip(chunk.points, rows, strict=True):
        lead = {"controller": chunk.controller, "seed": seed, "point": i, "sample": samples[i]}
        swept = {k: points[i][k] for k in keys}
        # a swept key's column holds the value set (the metrics' events.i.t is the same:
        # events keep their index in the file)
        out.append({**lead, **swept, **{k: v for k, v in row.items() if k not in swept}})
    return pd.DataFrame(out)


class _Progress:
    """tqdm bar on a terminal; otherwise a line every 10% or 30 s (CI logs)."""

    def __init__(self, total: int, done: int, nchunk: int, mode: bool | None) -> None:
        self.total, self.done, self.ran, self.nchunk, self.chunks = total, done, 0, nchunk, 0
        self.t0 = self.last = time.monotonic()
        self.last_frac = done / max(total, 1)
        self.on = mode is not False
        self.bar = None
        if self.on and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=done, unit="sim", desc="sweep", file=sys.stderr, smoothing=0
            )

    def update(self, nsim: int) -> None:
        self.done += nsim
        self.ran += nsim
        self.chunks += 1
        if self.bar is not None:
            self.bar.update(nsim)
            return
        now, frac = time.monotonic(), self.done / max(self.total, 1)
        if self.on and (
            self.chunks == 1 or frac - self.last_frac >= 0.1 or now - self.last >= 30 or frac >= 1
        ):
            self.last, self.last_frac = now, frac
            el = now - self.t0
            eta = el / self.ran * (self.total - self.done)
            print(
                f"rimp-arm sweep: {self.done}/{self.total} simulations "
                f"({self.chunks}/{self.nchunk} chunks), {el:.0f} s, ~{eta:.0f} s left",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------- Dask


# --------------------------------------------------------------------------- the sweep


def sweep(
    scenario: str,
    *,
    controllers: Sequence[str] | str | None = None,
    grid: Mapping[str, Sequence[Any]] | None = None,
    random: Mapping[str, Any] | None = None,
    samples: int = 1,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    out: str | os.PathLike | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    overwrite: bool = False,
    chunk_size: int = DEFAULT_CHUNK,
    retries: int = 1,
    progress: bool | None = None,
    note: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """Run a sweep; returns the table of `DIR/results.parquet` (one row per simulation and
    controller). grid: {"plant.payload_mass": [10, 30, 60]}; random: {"key":
    "uniform(LO,HI)" | "normal(MU,SD)" | "choice(A,B)"} with `samples` draws per grid
    point from `seed`; keys as for --set. out None: no files kept (a temporary directory).
    A chunk failing after `retries` retries is reported in df.attrs["failed"] (and
    DIR/failed.json, summary.md); df.attrs also holds "chunks_run" and "chunks_skipped".
    KeyboardInterrupt: the workers stop, finished chunks are in DIR/results.parquet, then it
    is raised; `resume=True` reruns only the chunks without a part file. An `out` that holds
    an earlier sweep is refused unless `resume` or `overwrite`. The table's Parquet metadata
    (key "rimp_arm.sweep"), summary.md and df.attrs["provenance"] keep what made it: the
    scenario file and its SHA-256, the fixed --set values, the grid, draws, seed, laws and
    versions."""
    import rimp_arm.model  # noqa: F401  (builds the plugin once here, before workers import it)

    _check_types(grid, random, samples, seed, overrides, controllers)
    _check_run(out, scheduler, workers, resume, overwrite)
    ctrls, keys, points, sample_idx = _points(
        scenario, controllers, grid, random, samples, seed, overrides
    )
    chunks = plan(scenario, ctrls, keys, points, dict(overrides or {}), chunk_size, seed, note)
    prov = provenance(scenario, ctrls, grid, random, samples, seed, overrides)
    with _folder(out) as (out, kept):
        parts, todo = _todo(out, chunks, resume)
        total = sum(len(c.points) for c in chunks)
        bar = _Progress(total, total - sum(len(c.points) for c in todo), len(todo), progress)
        failed: list[dict[str, Any]] = []
        run = (todo, parts, keys, points, sample_idx, seed, retries, bar, failed)
        interrupted = bool(todo) and _on_cluster(scheduler, workers, run, bar)
        df = _merge(out, chunks, parts, prov)
        # a Ctrl-C after the last chunk (while the cluster closes) leaves nothing to resume
        complete = all((parts / f"chunk-{c.id}.parquet").exists() for c in chunks)
        if kept:
            _atomic(out / "failed.json", lambda p: Path(p).write_text(_json(failed) + "\n"))
            if not interrupted or complete:
                write_summary(df, out, keys, failed, scenario, seed, prov)
        df.attrs.update(failed=failed, chunks_run=len(todo) - len(failed))
        df.attrs["chunks_skipped"] = len(chunks) - len(todo)
    if interrupted:
        raise SweepInterrupted(complete)
    return df


def _check_types(grid, random, samples, seed, overrides, controllers) -> None:
    """The Python arguments' types, named (TypeError), before any work: what the command
    line's parser guarantees (a list of values per grid key, an integer count)."""
    for name, value in (("grid", grid), ("random", random), ("overrides", overrides)):
        if value is not None and not isinstance(value, Mapping):
            raise TypeError(
                f"{name}: a mapping of keys (as for --set) to "
                f"{'a list of values' if name == 'grid' else 'values'}, got "
                f"{type(value).__name__} {value!r:.80}"
            )
    for name, value in (("samples", samples), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise TypeError(f"{name}: an integer, got {type(value).__name__} {value!r:.80}")
    if controllers is not None and not isinstance(controllers, str | Sequence):
        raise TypeError(
            f"controllers: a law's name or a list of names, got {type(controllers).__name__}"
        )


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C; `complete`: every chunk had finished (the table and the
    summary are written, nothing is left to resume)."""

    def __init__(self, complete: bool) -> None:
        super().__init__("every chunk had finished" if complete else "chunks left to run")
        self.complete = complete


class _QuietCancellations:
    """A logging filter: a worker's "... ended with CancelledError" warning, which every
    chunk running at a Ctrl-C gives (the sweep cancels them on purpose)."""

    @staticmethod
    def filter(record) -> bool:
        return "CancelledError" not in record.getMessage()


def _quiet_cancellations() -> None:
    """Install `_QuietCancellations` on the worker's state-machine logger (once)."""
    import logging

    log = logging.getLogger("distributed.worker.state_machine")
    if not any(isinstance(f, _QuietCancellations) for f in log.filters):
        log.addFilter(_QuietCancellations())


@contextlib.contextmanager
def _folder(out):
    """(the sweep's folder, whether it is kept): `out`, or with out None a temporary
    directory removed afterwards."""
    if out is not None:
        yield Path(out), True
        return
    with tempfile.TemporaryDirectory(prefix="rimp-sweep-") as tmp:
        yield Path(tmp), False


def _check_run(out, scheduler: str | None, workers: int | None, resume: bool, overwrite: bool):
    """Before any work: the worker count, --resume against --overwrite, an --out that can
    be a writable directory and holds no earlier sweep (unless resume or overwrite)."""
    from rimp_arm.config.options import check_out_dir
    from rimp_arm.studies.cluster import check_workers

    check_workers(scheduler, workers)
    if resume and overwrite:
        raise _error("--resume and --overwrite: give one (finish the earlier sweep, or replace it)")
    if out is not None:
        check_out_dir("--out", out)
        if not resume and not overwrite:
            _refuse_earlier(Path(out))


def _todo(out: Path, chunks: list[Chunk], resume: bool) -> tuple[Path, list[Chunk]]:
    """The part files' folder and the chunks without one (all of them unless resume: a
    fresh sweep removes our own part files of an earlier one)."""
    parts = out / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    wanted = {c.id for c in chunks}
    if not resume:
        for f in parts.glob("chunk-*.parquet"):
            f.unlink()
    done = {f.stem[len("chunk-") :] for f in parts.glob("chunk-*.parquet")} & wanted
    return parts, [c for c in chunks if c.id not in done]


def _points(scenario, controllers, grid, random, samples, seed, overrides):
    """The laws and the sweep points, checked: (controllers, keys, points, sample index)."""
    from rimp_arm.config.options import is_value_list
    from rimp_arm.config.scenario import scenario_timestep

    if isinstance(controllers, str):
        controllers = [controllers]
    ctrls: list[str | None] = list(dict.fromkeys(controllers)) if controllers else [None]
    rand = {k: _as_distribution(k, v) for k, v in (random or {}).items()}
    for key in [*(grid or {}), *rand]:
        if key in _NOT_SWEPT:
            raise _error(f"{key}: cannot be swept; {_NOT_SWEPT[key]}")
    for key, values in (grid or {}).items():
        if not is_value_list(values):
            raise _error(f"grid {key}: must be a non-empty list of values; got {values!r}")
        if not len(values):
            raise _error(f"grid {key}: must be a non-empty list of values")
    # drawn times go onto the physics grid of the scenario's model
    step = scenario_timestep(scenario, overrides)
    return (ctrls, *sweep_points(dict(grid or {}), rand, samples, seed, step))


def _on_cluster(scheduler, workers, run, bar) -> bool:
    """Run the chunks of `run` (the arguments of _run_all) on the cluster; True if
    interrupted (the workers are stopped either way)."""
    from rimp_arm.studies.cluster import close, connect

    conn, interrupted = None, False
    try:
        conn = connect(scheduler, workers)
        _run_all(conn[0], *run)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        if conn is not None:
            interrupted |= close(*conn)
    return interrupted


def _run_all(client, todo, parts, keys, points, sample_idx, seed, retries, bar, failed):
    from dask.distributed import as_completed

    token = uuid.uuid4().hex[:8]  # keys unique to this sweep on a shared cluster
    futures = {}
    for c in todo:
        f = client.submit(
            run_chunk, c.scenarios, key=f"rimp-arm-chunk-{c.id}-{token}", retries=retries
        )
        futures[f.key] = (f, c)
    try:
        for f in as_completed([f for f, _ in futures.values()]):
            chunk = futures[f.key][1]
            if f.status == "finished":
                frame = _rows_frame(chunk, f.result(), keys, points, sample_idx, seed)
                _atomic(parts / f"chunk-{chunk.id}.parquet", frame.to_parquet)
                bar.update(len(chunk.points))
            else:
                exc = f.exception() if f.status == "error" else f.status
                failed.append(
                    {
                        "chunk": chunk.id,
                        "controller": chunk.controller,
                        "points": chunk.points,
                        "values": {**chunk.fixed, **chunk.per_sim},
                        "error": repr(exc),
                        "traceback": "".join(traceback.format_tb(f.traceback()))
                        if f.status == "error"
                        else "",
                    }
                )
                print(
                    f"rimp-arm sweep: chunk failed after {retries} retries: {chunk.describe()}: "
                    f"{exc!r}",
                    file=sys.stderr,
                    flush=True,
                )
            f.release()
    except BaseException:
        client.cancel([f for f, _ in futures.values()], force=True)
        raise


def _refuse_earlier(out: Path) -> None:
    if (out / "results.parquet").exists() or any((out / "parts").glob("chunk-*.parquet")):
        raise _error(
            f"--out {out}: holds an earlier sweep (results.parquet); give --resume to finish "
            "it, --overwrite to replace it, or another --out"
        )


def provenance(scenario, controllers, grid, random, samples, seed, overrides) -> dict:
    """What a sweep's table comes from (kept in its Parquet metadata and summary.md)."""
    import mujoco

    from rimp_arm._version import __version__
    from rimp_arm.config.scenario import resolve

    path = resolve(scenario)
    return {
        "scenario": scenario,
        "scenario_file": str(path),
        "scenario_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "set": {k: _value(v) for k, v in (overrides or {}).items()},
        "grid": {k: list(v) for k, v in (grid or {}).items()},
        "random": {k: getattr(v, "text", str(v)) for k, v in (random or {}).items()},
        "samples": samples,
        "seed": seed,
        "controllers": [c or "(the file's)" for c in controllers],
        "rimp_arm_version": __version__,
        "mujoco_version": mujoco.__version__,
    }


def _merge(out: Path, chunks: list[Chunk], parts: Path, prov: dict | None = None):
    """results.parquet from the part files of this sweep's chunks (in a fixed order), its
    provenance in the file's metadata."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    frames = [pd.read_parquet(p) for c in chunks if (p := parts / f"chunk-{c.id}.parquet").exists()]
    if frames:
        df = pd.concat(frames, ignore_index=True)
        order = {c.controller: i for i, c in reversed(list(enumerate(chunks)))}
        df = (
            df.assign(_o=df["controller"].map(order))
            .sort_values(["_o", "point"], kind="stable")
            .drop(columns="_o")
            .reset_index(drop=True)
        )
    else:
        df = pd.DataFrame(columns=["controller", "seed", "point", "sample"])
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"rimp_arm.sweep"] = _json(prov or {}).encode()
    table = table.replace_schema_metadata(meta)
    _atomic(out / "results.parquet", lambda p: pq.write_table(table, p))
    df = pd.read_parquet(out / "results.parquet")
    df.attrs["provenance"] = prov or {}
    return df


# --------------------------------------------------------------------------- summary, plots

ROBUST_WITHIN = 0.95
#: the units the robustness map shows a swept key in: key -> (unit, factor from SI)
UNITS = {
    "plant.supply_pressure": ("MPa", 1e-6),
    "plant.payload_mass": ("kg", 1.0),
    "controller.period": ("ms", 1e3),
    "scenario.duration": ("s", 1.0),
}
_EVENT_TIME = re.compile(r"^events\.\d+\.t$")


def display_unit(key: str) -> tuple[str, float]:
    """(unit, factor) a swept key's values are shown in: MPa for pressures, kg, ms for
    the period, s for times; ("", 1) for a key without a unit (a scale)."""
    if _EVENT_TIME.match(key):
        return "s", 1.0
    return UNITS.get(key, ("", 1.0))


def axis_name(key: str) -> str:
    unit = display_unit(key)[0]
    return f"{key} ({unit})" if unit else key


def pct_label(v: float) -> str:
    """A fraction as a whole percentage rounded down, so that a cell reads 95% or more
    only when it is at least ROBUST_WITHIN (94.6% reads 94%, never an unstarred 95%)."""
    return f"{math.floor(100 * v + 1e-9):d}%"  # 1e-9: 0.57 * 100 is 56.999...


def _numeric(df: pd.DataFrame, key: str) -> bool:
    import pandas as pd

    col = df[key]
    return pd.api.types.is_numeric_dtype(col) and not pd.api.types.is_bool_dtype(col)


def _cells(values: np.ndarray, nbin: int = 8) -> tuple[np.ndarray, list[str]]:
    """Cell index per value: one per distinct value (a grid), else nbin equal bins."""
    uniq = np.unique(values)
    if len(uniq) <= nbin:
        return np.searchsorted(uniq, values), [f"{u:g}" for u in uniq]
    edges = np.linspace(uniq[0], uniq[-1], nbin + 1)
    idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, nbin - 1)
    return idx, [f"{(a + b) / 2:.4g}" for a, b in zip(edges, edges[1:], strict=False)]


def robustness_map(df: pd.DataFrame, kx: str, ky: str) -> dict[str, Any]:
    """Per law, over cells of (kx, ky): the fraction of sampling instants within 1 LSB,
    pooled over the cell's runs, of the worst joint; a cell is robust when >= 95%. The
    cells' labels are in the keys' display units (`display_unit`: MPa, kg, ms)."""
    ix, xl = _cells(df[kx].to_numpy(float) * display_unit(kx)[1])
    iy, yl = _cells(df[ky].to_numpy(float) * display_unit(ky)[1])
    within = np.stack([df[f"joints.{j}.within_1lsb"].to_numpy(float) for j in JOINTS], 1)
    laws = list(dict.fromkeys(df["controller"]))
    maps = {}
    for law in laws:
        sel = (df["controller"] == law).to_numpy()
        grid = np.full((len(yl), len(xl)), np.nan)
        for cy in range(len(yl)):
            for cx in range(len(xl)):
                m = sel & (ix == cx) & (iy == cy)
                if m.any():  # equal-length runs: the mean is the pooled fraction
                    grid[cy, cx] = np.nanmean(within[m], axis=0).min()
        maps[law] = grid
    return {"x": kx, "y": ky, "xlabels": xl, "ylabels": yl, "maps": maps}


def _plots(df: pd.DataFrame, out: Path, keys: list[str]) -> list[str]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    laws = list(dict.fromkeys(df["controller"]))
    metrics = [
        *(f"joints.{j}.within_1lsb" for j in JOINTS),
        *(f"joints.{j}.max_abs_error_lsb" for j in JOINTS),
        "tool_path_rms_mm",
    ]
    files = []
    for key in keys:
        if not _numeric(df, key):
            continue
        fig = Figure(figsize=(11, 9), layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(3, 3).ravel()
        unit, factor = display_unit(key)
        for ax, metric in zip(axes, metrics, strict=False):
            title, scale, limits = _metric_axis(metric)
            for n, law in enumerate(laws):
                d = df[df["controller"] == law]
                x = d[key].to_numpy(float) * factor
                y = d[metric].to_numpy(float) * scale
                ax.scatter(x, y, s=8, alpha=0.5, color=f"C{n}", label=law)
                ux = np.unique(x)
                if len(ux) < len(x):  # repeated values: the mean per value
                    ax.plot(ux, [np.nanmean(y[x == u]) for u in ux], color=f"C{n}")
            ax.set_title(title, fontsize=9)
            ax.set_xlabel(axis_name(key), fontsize=8)
            if limits is not None:  # the same scale on every joint's panel
                ax.set_ylim(*limits)
            if metric.endswith("within_1lsb"):
                ax.axhline(100 * ROBUST_WITHIN, color="0.4", lw=0.8, ls="--")
        for ax in axes[len(metrics) :]:
            ax.axis("off")
        axes[0].legend(fontsize=7)
        name = f"metrics_vs_{_safe(key)}.png"
        _atomic(out / name, lambda tmp, fig=fig: fig.savefig(tmp, format="png", dpi=90))
        files.append(name)
    return files


def _metric_axis(metric: str) -> tuple[str, float, tuple[float, float] | None]:
    """(panel title with its unit, factor on the values, fixed y limits or None)."""
    parts = metric.split(".")
    if metric.endswith("within_1lsb"):
        return f"{parts[1]}: within 1 LSB, whole run (%); dashed: 95 %", 100.0, (0.0, 101.0)
    if metric.endswith("max_abs_error_lsb"):
        return f"{parts[1]}: max |r - psi| at the samples (LSB)", 1.0, None
    if metric == "tool_path_rms_mm":
        return "tool path RMS error (mm)", 1.0, None
    return metric, 1.0, None


def _safe(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", key)


def _map_plot(rm: dict[str, Any], out: Path) -> str:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    laws = list(rm["maps"])
    fig = Figure(figsize=(4.2 * len(laws) + 1, 4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(1, len(laws), squeeze=False).ravel())
    im = None
    for ax, law in zip(axes, laws, strict=True):
        g = rm["maps"][law]
        im = ax.imshow(g, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        for (cy, cx), v in np.ndenumerate(g):
            if np.isfinite(v):
                mark = " *" if v >= ROBUST_WITHIN else ""
                label = pct_label(v)[:-1] + mark
                ax.text(cx, cy, label, ha="center", va="center", fontsize=7)
                if mark:  # the robust region: cells outlined
                    ax.add_patch(
                        Rectangle((cx - 0.5, cy - 0.5), 1, 1, fill=False, lw=2, ec="black")
                    )
        ax.set_xticks(range(len(rm["xlabels"])), rm["xlabels"], rotation=45, fontsize=7)
        ax.set_yticks(range(len(rm["ylabels"])), rm["ylabels"], fontsize=7)
        ax.set_xlabel(axis_name(rm["x"]))
        ax.set_ylabel(axis_name(rm["y"]))
        ax.set_title(f"{law}: * = >= 95% within 1 LSB (whole run)", fontsize=9)
    fig.colorbar(im, ax=list(axes), label="within 1 LSB (whole run), worst joint")
    name = f"robustness_{_safe(rm['x'])}__{_safe(rm['y'])}.png"
    _atomic(out / name, lambda tmp: fig.savefig(tmp, format="png", dpi=90))
    return name


def _per_law_rows(df: pd.DataFrame) -> list[str]:
    rows = []
    for law, d in df.groupby("controller", sort=False):
        for j in JOINTS:
            w = d[f"joints.{j}.within_1lsb"].to_numpy(float)
            mx = d[f"joints.{j}.max_abs_error_lsb"].to_numpy(float)
            rows.append(
                f"| {law} | {len(d)} | {int(d['diverged'].sum())} | {j} "
                f"| {100 * np.nanmean(w):.1f}% | {100 * np.nanpercentile(w, 5):.1f}% "
                f"| {100 * np.nanmin(w):.1f}% | {np.nanmean(mx):.2f} "
                f"| {np.nanpercentile(mx, 95):.2f} | {np.nanmax(mx):.2f} |"
            )
    return rows


def _map_lines(rm: dict[str, Any], out: Path) -> list[str]:
    """summary.md's robustness map: the figure and one table per law."""
    name = _map_plot(rm, out)
    lines = [
        f"## Robustness map: {rm['x']} x {rm['y']}",
        "",
        "Per cell, the pooled fraction of sampling instants within 1 LSB of the worst "
        "joint, in whole percent rounded down; robust (*) where >= 95%.",
        "",
        f"![robustness map]({name})",
        "",
    ]
    for law, g in rm["maps"].items():
        ok = int((g >= ROBUST_WITHIN).sum())
        lines += [
            f"**{law}**: {ok} of {int(np.isfinite(g).sum())} cells robust",
            "",
            f"| {axis_name(rm['y'])} \\ {axis_name(rm['x'])} | " + " | ".join(rm["xlabels"]) + " |",
            "|---" * (len(rm["xlabels"]) + 1) + "|",
        ]
        for cy, label in reversed(list(enumerate(rm["ylabels"]))):
            cells = [
                "" if not np.isfinite(v) else pct_label(v) + (" *" if v >= ROBUST_WITHIN else "")
                for v in g[cy]
            ]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def write_summary(
    df: pd.DataFrame,
    out: Path,
    keys: list[str],
    failed: list,
    scenario: str,
    seed: int,
    prov: dict | None = None,
) -> None:
    """DIR/summary.md: provenance, per-law statistics, the plots, the robustness map,
    failures."""
    lines = [f"# Sweep of {scenario}", ""]
    if prov:
        fixed = ", ".join(f"`{k}={v}`" for k, v in prov["set"].items()) or "none"
        lines += [
            f"From `{prov['scenario_file']}` (SHA-256 {prov['scenario_sha256'][:16]}...); "
            f"fixed --set: {fixed}; laws: {', '.join(prov['controllers'])}; seed {prov['seed']}; "
            f"rimp-arm {prov['rimp_arm_version']}, MuJoCo {prov['mujoco_version']} (all of it "
            "in results.parquet's metadata, key rimp_arm.sweep).",
            "",
        ]
    if len(df) == 0:
        lines += ["No finished simulations.", ""]
    else:
        lines += [
            f"{len(df)} rows; swept: {', '.join(keys) or '(nothing: one point)'}; seed {seed}; "
            f"rimp-arm {df['rimp_arm_version'].iloc[0]}, MuJoCo {df['mujoco_version'].iloc[0]}.",
            "",
            "## Per law",
            "",
            "Within 1 LSB (whole run): fraction of all sampling instants with |e| <= 1 LSB, "
            "the first second included (the reproduce report's claims judge after settle); "
            "mean, 5th percentile, worst run; max |e| in LSB (mean, 95th percentile, worst "
            "run).",
            "",
            "| law | runs | diverged | joint | within mean | within p5 | within worst "
            "| max mean | max p95 | max worst |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        lines += _per_law_rows(df)
        lines.append("")
        plots = _plots(df, out, keys)
        if plots:
            lines += ["## Metrics against each swept parameter", ""]
            lines += [f"![{p}]({p})" for p in plots] + [""]
        numeric = [k for k in keys if _numeric(df, k)]
        if len(numeric) >= 2:
            lines += _map_lines(robustness_map(df, numeric[0], numeric[1]), out)
    if failed:
        lines += ["## Failed chunks", ""]
        for f in failed:
            lines.append(
                f"- {f['controller']}, points {f['points']}, values {f['values']}: {f['error']}"
            )
        lines.append("")
    _atomic(out / "summary.md", lambda p: Path(p).write_text("\n".join(lines)))


# --------------------------------------------------------------------------- CLI


def add_parsers(sub) -> None:
    """Register `rimp-arm sweep` on the CLI's subparsers."""
    from rimp_arm.config.options import add_set, command

    s = command(
        sub,
        "sweep",
        "sweep / Monte Carlo: one Batch per chunk, Dask, Parquet",
        "rimp-arm sweep pressure_drop --grid plant.payload_mass=10,30 "
        "--random 'events.0.scale=uniform(0.7,0.9)' --samples 4 --out out/sweep",
    )
    s.add_argument("scenario")
    s.add_argument(
        "--controller", action="append", default=[], help="a law (repeatable; default the file's)"
    )
    s.add_argument(
        "--grid", action="append", default=[], metavar="KEY=V1,V2,...", help="cartesian product"
    )
    s.add_argument(
        "--random", action="append", default=[], metavar=f"KEY={DISTRIBUTIONS}", help="draws"
    )
    s.add_argument("--samples", type=int, default=None, help="draws per grid point (--random)")
    s.add_argument("--seed", type=int, default=0, help="seed of the draws")
    add_set(s, "a fixed key (repeatable)")
    s.add_argument("--out", default="out/sweep", help="directory (results.parquet, summary.md)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, tcp://HOST:PORT")
    s.add_argument("--workers", type=int, default=None, help="local workers (default: cores)")
    s.add_argument("--resume", action="store_true", help="run only chunks not yet in --out")
    s.add_argument("--overwrite", action="store_true", help="replace an earlier sweep in --out")
    s.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK, help="simulations per Batch")
    s.add_argument("--quiet", action="store_true", help="no progress")
    s.set_defaults(func=cmd_sweep)


def cmd_sweep(args) -> int:
    from rimp_arm.config.options import parse_sets
    from rimp_arm.signals import Interrupted

    random = parse_random(args.random)
    grid = parse_grid(args.grid)
    check_keys(grid, random)  # before asking for --samples: the conflict is the error
    if random and args.samples is None:
        raise _error("--random: give --samples N (the draws per grid point)")
    seen: set[str] = set()

    def note(msg: str) -> None:
        if msg not in seen and not args.quiet:
            seen.add(msg)
            print(msg, file=sys.stderr)

    with Interrupted():
        try:
            df = sweep(
                args.scenario,
                controllers=args.controller or None,
                grid=grid,
                random=random,
                samples=args.samples if args.samples is not None else 1,
                seed=args.seed,
                overrides=parse_sets(args.set),
                out=args.out,
                scheduler=args.scheduler,
                workers=args.workers,
                resume=args.resume,
                overwrite=args.overwrite,
                chunk_size=args.chunk_size,
                progress=False if args.quiet else None,
                note=note,
            )
        except KeyboardInterrupt as exc:
            if getattr(exc, "complete", False):
                print(
                    f"\nrimp-arm sweep: interrupted after every chunk had finished: "
                    f"{Path(args.out) / 'results.parquet'} and "
                    f"{Path(args.out) / 'summary.md'} are written",
                    file=sys.stderr,
                )
            else:
                print(
                    f"\nrimp-arm sweep: interrupted; finished chunks are in "
                    f"{Path(args.out) / 'results.parquet'}; --resume runs the rest",
                    file=sys.stderr,
                )
            return 130
    failed = df.attrs["failed"]
    if not args.quiet:
        print(
            f"{len(df)} rows ({df.attrs['chunks_run']} chunks run, "
            f"{df.attrs['chunks_skipped']} already done) -> {Path(args.out) / 'results.parquet'}, "
            f"{Path(args.out) / 'summary.md'}"
        )
    if failed:
        print(
            f"rimp-arm sweep: {len(failed)} chunk(s) failed: {Path(args.out) / 'failed.json'}",
            file=sys.stderr,
        )
        return 1
    return 0
