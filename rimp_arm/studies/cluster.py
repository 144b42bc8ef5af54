"""The Dask cluster the studies run on: a hand-started scheduler by address, or a
LocalCluster of single-threaded worker processes on the loopback interface (`sweep`,
`reproduce --workers`, the boundary map); and the jobs of a study run on it or here, each
finished one kept in a folder (`JobStore`) so that an interrupted study resumes with the
rest, with progress (`Progress`)."""

from __future__ import annotations

import hashlib
import json
import logging
import operator
import os
import pickle
import re
import signal
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from rimp_arm.errors import ScenarioError
from rimp_arm.files import write_atomic


def _error(msg: str) -> Exception:
    return ScenarioError(msg)


class IgnoreSigint:
    """Worker processes started inside inherit SIGINT ignored (Python keeps an inherited
    SIG_IGN): a terminal's Ctrl-C reaches the driver only, which stops them cleanly."""

    def __enter__(self) -> None:
        try:
            self.old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the main thread
            self.old = None

    def __exit__(self, *exc) -> None:
        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)


def check_workers(scheduler: str | None, workers: int | None, allowed_min: int = 1) -> None:
    """Refuse, before any work, a worker count the cluster cannot have (ScenarioError):
    below `allowed_min` (0 where 0 means "here, no cluster"), or any with --scheduler."""
    if workers is None:
        return
    if scheduler:
        raise _error(
            "--workers: sizes the local cluster; with --scheduler the cluster's own "
            "workers run the chunks (start them with `dask worker ... --nthreads 1`)"
        )
    try:
        n = None if isinstance(workers, bool) else operator.index(workers)  # numpy ints too
    except TypeError:
        n = None
    if n is None or n < allowed_min:
        raise _error(f"--workers {workers}: must be an integer >= {allowed_min}")


def unguarded_script() -> str | None:
    """The running script's path if this call comes from its top-level code outside an
    `if __name__ == "__main__":` block (spawned worker processes import the main module
    again, which would run that code once more in each); else None (a guarded call, an
    interactive session, `python -c`, a command-line entry point)."""
    import ast
    import inspect

    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or not path or not os.path.isfile(path):
        return None
    line = None
    for info in inspect.stack(0):  # the outermost frame of the main module: its module code
        if info.frame.f_globals is main.__dict__ and info.function == "<module>":
            line = info.lineno
    if line is None:
        return None
    try:
        tree = ast.parse(open(path, encoding="utf-8").read())
    except (OSError, SyntaxError, UnicodeDecodeError):
        return None

    def is_guard(node: ast.AST) -> bool:
        t = getattr(node, "test", None)
        return (
            isinstance(node, ast.If)
            and isinstance(t, ast.Compare)
            and isinstance(t.left, ast.Name)
            and t.left.id == "__name__"
            and any(isinstance(c, ast.Constant) and c.value == "__main__" for c in t.comparators)
        )

    guarded = any(is_guard(n) and n.lineno <= line <= n.end_lineno for n in tree.body)
    return None if guarded else path


def _worker_environ() -> dict:
    """Dask's environment for the workers its nannies spawn, less MALLOC_TRIM_THRESHOLD_:
    a fixed trim threshold turns off glibc's dynamic mmap threshold, and the many small
    numpy arrays of a chunk's interval loop then go to mmap and back (a chunk of 50 x 12 s
    painting_line: 5.1 s with it, 4.3 s without). A nanny reads this when it is made, so
    a worker it restarts gets the same."""
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    return {"distributed.nanny.pre-spawn-environ": environ}


def connect(scheduler: str | None, workers: int | None):
    """(client, cluster or None): an existing scheduler, or a LocalCluster of processes,
    one single-threaded worker per core, on the loopback interface."""
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler:
        check_workers(scheduler, workers)
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise _error(
                f"--scheduler {scheduler}: no Dask scheduler answers there ({exc}); start one "
                "with `dask scheduler` and workers with `dask worker ADDRESS --nthreads 1`"
            ) from None
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            client.close()
            raise _error(
                f"--scheduler {scheduler}: the scheduler has no workers after 60 s; start "
                f"them with `dask worker {scheduler} --nthreads 1`"
            ) from None
        return client, None
    check_workers(scheduler, workers)
    n = workers if workers is not None else (os.cpu_count() or 1)
    # the INFO lines of the scheduler and nannies (here) and of the workers (spawned: they
    # read the environment when they import distributed) are not for people
    logging.getLogger("distributed").setLevel(logging.WARNING)
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")
    unguarded = unguarded_script()
    if unguarded:
        print(
            f"rimp_arm: {unguarded} starts a local Dask cluster at its top level, outside "
            '`if __name__ == "__main__":`; worker processes would run the script again, so '
            "this cluster's workers are threads of this process (put the call under the "
            "guard to have processes)",
            file=sys.stderr,
        )
    # no dashboard; the scheduler's HTTP server on a free loopback port (processes), none
    # for threads (their scheduler talks in-process)
    where = (
        {"processes": False, "scheduler_kwargs": {"dashboard": False}}
        if unguarded
        else {
            "processes": True,
            "host": "127.0.0.1",
            "scheduler_kwargs": {"dashboard_address": "127.0.0.1:0"},
        }
    )
    with IgnoreSigint(), dask.config.set(_worker_environ()):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, dashboard_address=None, **where)
    return Client(cluster), cluster


def close(client, cluster) -> bool:
    """Close the client and our local cluster (its worker processes stop); True if an
    interrupt came meanwhile (closing is then tried once more: the workers must go)."""
    hit = False
    for _ in range(2):
        try:
            client.close()
            if cluster is not None:
                cluster.close()
            return hit
        except KeyboardInterrupt:
            hit = True
    return hit


class Progress:
    """tqdm's bar on a terminal; elsewhere (a log file, a pipe) tqdm's status text as plain
    lines, after the first job, then every 10% or 30 s, and at the end: never carriage
    returns. Off with `on` False."""

    def __init__(self, total: int, desc: str, done: int = 0, on: bool | None = None) -> None:
        from tqdm import tqdm

        self.total, self.desc, self.done, self.initial = total, desc, done, done
        self.on = on is not False and total > done
        self.t0 = self.last = time.monotonic()
        self.last_frac = -1.0
        tty = sys.stderr.isatty()
        self.bar = None
        if self.on and tty:
            self.bar = tqdm(total=total, initial=done, desc=desc, unit="run", file=sys.stderr)

    def update(self, n: int = 1) -> None:
        from tqdm import tqdm

        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            return
        now, frac = time.monotonic(), self.done / max(self.total, 1)
        first, last = self.done - n == self.initial, self.done >= self.total
        step = frac - self.last_frac >= 0.1 - 1e-9  # 0.25 - 0.15 is 0.0999...
        if self.on and (first or last or step or now - self.last >= 30):
            self.last, self.last_frac = now, frac
            line = tqdm.format_meter(
                self.done, self.total, now - self.t0, ncols=0, prefix=self.desc, unit="run",
                initial=self.initial,
            )  # fmt: skip
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _storable(result: Any) -> Any:
    """A result as it is kept: a RunResult's per-simulation metrics made plain (its lazy
    function holds the simulator), lists of them likewise."""
    from rimp_arm.engine.results import RunResult

    if isinstance(result, list):
        return [_storable(r) for r in result]
    if isinstance(result, RunResult) and result.per_sim_fn is not None:
        return replace(result, per_sim_fn=None, _per_sim=result.per_sim)
    return result


class JobStore:
    """The finished jobs of a study, one pickle file each in `folder`, written atomically as
    each finishes and named by the job's key and a hash of what it computes (function,
    arguments, versions): an interrupted study resumes with only the rest, and a job whose
    arguments changed runs again. The files are this program's own cache: load only a
    folder it wrote. `planned`/`finished` record, per group, what was asked and done."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.planned: dict[str, list[Any]] = {}
        self.finished: dict[str, dict[Any, Any]] = {}

    def path(self, key: Any, job: tuple) -> Path:
        import mujoco

        from rimp_arm._version import __version__

        fn, *args = job
        what = [key, f"{fn.__module__}.{fn.__qualname__}", args, __version__, mujoco.__version__]
        digest = hashlib.sha256(json.dumps(what, default=repr).encode()).hexdigest()[:16]
        name = "_".join(map(str, key)) if isinstance(key, tuple) else str(key)
        slug = re.sub(r"[^A-Za-z0-9]+", "-", name).strip("-")[:60]
        return self.folder / f"{slug}-{digest}.pkl"

    def load(self, group: str, jobs: Mapping[Any, tuple]) -> dict[Any, Any]:
        """The jobs of `jobs` already kept, {key: result}."""
        self.planned[group] = list(jobs)
        done = self.finished.setdefault(group, {})
        for key, job in jobs.items():
            path = self.path(key, job)
            try:
                with open(path, "rb") as f:
                    done[key] = pickle.load(f)
            except FileNotFoundError:
                pass
            except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError):
                path.unlink(missing_ok=True)  # unreadable (another layout): run it again
        return dict(done)

    def put(self, group: str, key: Any, job: tuple, result: Any) -> Any:
        result = _storable(result)
        data = pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL)
        write_atomic(self.path(key, job), lambda tmp: Path(tmp).write_bytes(data))
        self.finished.setdefault(group, {})[key] = result
        return result


def run_jobs(
    jobs: Mapping[Any, tuple],
    workers: int | None,
    store: JobStore | None = None,
    group: str = "jobs",
    progress: bool | None = False,
    scheduler: str | None = None,
    on_result: Callable[[Any, Any], None] | None = None,
) -> dict[Any, Any]:
    """key -> fn(*args) for jobs {key: (fn, *args)}, in the order of `jobs`: on a
    LocalCluster (one single-threaded worker per core, or `workers`), or in this process
    with workers = 0, or on the cluster of `scheduler` (tcp://HOST:PORT; workers then None).
    Each job must be deterministic, so that the results do not depend on
    where it ran. With a `store`, the jobs it holds are not run again and each finished one
    is written to it at once (a KeyboardInterrupt keeps them). progress: `Progress`'s on.
    on_result(key, result): called for each job as it finishes."""
    done = {} if store is None else store.load(group, jobs)
    todo = {k: v for k, v in jobs.items() if k not in done}
    bar = Progress(len(jobs), group, len(done), progress)

    def finish(key: Any, result: Any) -> None:
        done[key] = result if store is None else store.put(group, key, todo[key], result)
        if on_result is not None:  # the caller keeps it its own way, as it arrives
            on_result(key, done[key])
        bar.update()

    try:
        if workers == 0 and not scheduler:
            for key, (fn, *args) in todo.items():
                finish(key, fn(*args))
        elif todo:
            _on_dask(todo, None if scheduler else workers, finish, scheduler)
    finally:
        bar.close()
    return {key: done[key] for key in jobs}


def _on_dask(
    todo: Mapping[Any, tuple], workers: int | None, finish: Callable, scheduler: str | None = None
) -> None:
    """The jobs on a LocalCluster (or the cluster of `scheduler`), each handed to
    finish(key, result) as it completes; on KeyboardInterrupt the pending ones are
    cancelled, a local cluster's workers stopped, then it is raised."""
    from dask.distributed import as_completed

    client, cluster = connect(scheduler, workers)
    interrupted = False
    try:
        futures = {}
        for key, (fn, *args) in todo.items():
            f = client.submit(fn, *args, pure=False)
            futures[f.key] = (f, key)
        for f in as_completed([f for f, _ in futures.values()]):
            finish(futures[f.key][1], f.result())
            f.release()
    except KeyboardInterrupt:
        interrupted = True
        client.cancel([f for f, _ in futures.values()], force=True)
    finally:
        interrupted |= close(client, cluster)
    if interrupted:
        raise KeyboardInterrupt
