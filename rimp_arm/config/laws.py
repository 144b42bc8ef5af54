"""A law of the user's own, named by its file: `--controller my_law.py` (the file's one
`Controller` subclass) or `my_law.py:MyLaw`, in a scenario's `[controller] name`, a claims
file's `law`, `rimp-arm tune LAW` and `rimp_arm.run(controller=...)`. A learned law,
`learned:NAME` or `learned:PATH.json` (`rimp_arm.config.learned`), is named by its file too.

The file is imported once per process and its class registered in `controllers.REGISTRY`
under the name as given, so everything that looks a law up by name (validation, the
controller bank, the tuner, the judge) takes it as it takes a bundled one. Before that it
must pass the check every bundled law passes in the suite (`tests/test_engine.py`,
`test_decentralised`): perturbing one joint's measurement and reference leaves the other
joints' commands unchanged over several intervals. A law that declares `needs_model` (a
centralised law) is refused: the testbed's laws see their own joint only.

Sweeps and tuning on a cluster import the file in every worker: a relative name is read
against the worker's folder (a local cluster's is the caller's; give an absolute path for
machines of their own).
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
import sys
from pathlib import Path

import numpy as np

from rimp_arm.config.learned import is_learned_law, law_class, policy_path
from rimp_arm.controllers import REGISTRY, Controller
from rimp_arm.errors import ScenarioError

#: a law named by its file: PATH.py, or PATH.py:ClassName
FILE_LAW = re.compile(r"^(?P<path>.+\.py)(?::(?P<cls>[A-Za-z_]\w*))?$")


def is_file_law(name: object) -> bool:
    """A law named by a file: PATH.py[:Class], or a learned law (learned:NAME|PATH.json)."""
    return isinstance(name, str) and (FILE_LAW.match(name) is not None or is_learned_law(name))


def law_file(name: str) -> Path | None:
    """The file a law named by its file reads (None for a registered law)."""
    if is_learned_law(name):
        return policy_path(name)
    m = FILE_LAW.match(name) if isinstance(name, str) else None
    return Path(m["path"]).expanduser() if m else None


def law_digest(name: str) -> str:
    """sha256 of the file a law named by its file reads ('' for a registered law): what a
    kept result depends on besides the law's name."""
    path = law_file(name) if is_file_law(name) else None
    return hashlib.sha256(path.read_bytes()).hexdigest() if path and path.is_file() else ""


def resolve_law(name: str, where: str = "") -> type[Controller]:
    """The law class of a registered name or a file reference (imported, checked and
    registered on first use); ScenarioError naming `where`, the file and what is wrong."""
    if isinstance(name, str) and name in REGISTRY:
        return REGISTRY[name]
    head = f"{where}: " if where else ""
    if is_learned_law(name):
        cls = law_class(name, where)
        problem = decentralisation_problem(cls, period=cls.train_period)
        if problem:
            raise ScenarioError(f"{head}{name}: not decentralised: {problem}")
        REGISTRY[name] = cls
        return cls
    m = FILE_LAW.match(name) if isinstance(name, str) else None
    if m is None:
        raise ScenarioError(
            f"{head}{name!r}: unknown controller; allowed: {', '.join(REGISTRY)}, a law "
            "of your own as PATH.py or PATH.py:ClassName, or a learned law as learned:NAME "
            "or learned:PATH.json"
        )
    path = Path(m["path"]).expanduser()
    if not path.is_file():
        raise ScenarioError(f"{head}{name}: no such file {path} (a law of your own: a .py file)")
    module = _import(path, name, head)
    found = {
        k: v
        for k, v in vars(module).items()
        if isinstance(v, type) and issubclass(v, Controller) and v.__module__ == module.__name__
    }
    if m["cls"]:
        if m["cls"] not in found:
            raise ScenarioError(
                f"{head}{name}: {path} defines no Controller subclass {m['cls']}; it defines: "
                f"{', '.join(found) or '(none)'}"
            )
        cls = found[m["cls"]]
    elif len(found) == 1:
        (cls,) = found.values()
    else:
        raise ScenarioError(
            f"{head}{name}: {path} defines {len(found)} Controller subclasses "
            f"({', '.join(found) or 'none'}); allowed: exactly one, or name it as "
            f"{m['path']}:ClassName"
        )
    if cls.needs_model:
        raise ScenarioError(
            f"{head}{name}: {cls.__name__} declares needs_model (a centralised law); allowed: a "
            "decentralised law, which sees its own joint's encoder and reference only"
        )
    problem = decentralisation_problem(cls)
    if problem:
        raise ScenarioError(f"{head}{name}: {cls.__name__} is not decentralised: {problem}")
    REGISTRY[name] = cls
    return cls


def _import(path: Path, name: str, head: str):
    digest = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
    modname = f"rimp_arm_user_law_{digest}"
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        raise ScenarioError(f"{head}{name}: {path}: not a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # the user's code: any error, reported with the file
        del sys.modules[modname]
        raise ScenarioError(
            f"{head}{name}: importing {path} failed: {type(exc).__name__}: {exc}"
        ) from None
    return module


def decentralisation_problem(
    cls: type[Controller], period: float = 0.05, nstep: int = 50, steps: int = 6
) -> str:
    """'' if perturbing joint 1's encoder reading, tachometer and reference leaves joints 0
    and 2's commands unchanged over `steps` intervals from the law's defaults (internal
    states included) and the perturbation reaches joint 1; else what went wrong."""
    lsb = 2 * np.pi / 4096
    rng = np.random.default_rng(1)
    try:
        a, b = cls(period, 3, lsb), cls(period, 3, lsb)
        a.reset(2)
        b.reset(2)
        reached = False
        for _ in range(steps):
            psi = rng.normal(0, 0.1, (2, 3))
            ref = psi[..., None] + rng.normal(0, 0.02, (2, 3, 1 + a.preview))
            psi_b, ref_b = psi.copy(), ref.copy()
            psi_b[:, 1] += 0.05
            ref_b[:, 1] -= 0.03
            if a.uses_velocity:
                v = rng.normal(0, 0.5, (2, 3))
                v_b = v.copy()
                v_b[:, 1] += 0.2
                a.observe(v)
                b.observe(v_b)
            ua, ub = np.asarray(a.step(psi, ref, nstep)), np.asarray(b.step(psi_b, ref_b, nstep))
            if ua.shape != (2, nstep, 3):
                return f"step returned shape {ua.shape}; allowed: (nsim, nstep, njoint)"
            if not np.array_equal(ua[..., [0, 2]], ub[..., [0, 2]]):
                return "changing joint 1's reading and reference changed joint 0's or 2's command"
            reached |= not np.array_equal(ua[..., 1], ub[..., 1])
    except Exception as exc:  # the user's code
        return f"running it on test inputs failed: {type(exc).__name__}: {exc}"
    return "" if reached else "its command does not depend on its joint's reading or reference"
