"""Mutations of the verdict code against its tests (issue 28, item 5): the judge's
statistics and decisions (`rimp_arm/studies/claims/stats.py`), its windows and per-joint
figures (`judge.py`), and section 3's claim judges (`rimp_arm/studies/reproduce3.py`).

    python benchmarks/mutate_judges.py [--jobs N] [--list] [-k TEXT]

Without touching any file on disk, one mutation at a time is applied to one function and
the function's tests are run against it (tests/test_judge.py for the claims engine,
tests/test_section3.py for section 3's judges); a mutant is "caught" when some test fails.
Exit status 1 if a mutant survives that is not listed as equivalent, 2 if the unmutated
baseline does not pass.

What (every site of each kind in the function's body, by `ast`):
- a comparison reversed or loosened: `<` <-> `<=`, `>` <-> `>=`, `<` <-> `>`, `<=` <-> `>=`,
  `==` <-> `!=`, `in` <-> `not in`;
- `and` <-> `or`; a `not` removed;
- the verdict words swapped where they are returned or compared: "pass" <-> "fail",
  "HOLDS" <-> "FAILS", "before_event" <-> "after_event";
- `+` <-> `-`.

How: the mutated function's source is compiled in its module's namespace and set on the
module and on every loaded module and class that held the original (`from ... import`
copies), from a pytest plugin (`-p benchmarks.mutate_judges`) reading the mutant from the
environment.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV_SPEC = "JUDGE_MUTANT_SPEC"

#: (module, functions, tests)
TARGETS = (
    (
        "rimp_arm.studies.claims.stats",
        (
            "passes",
            "side",
            "side_without_interval",
            "family_side",
            "decide",
            "with_control",
            "clopper_pearson",
            "conditions_needed",
            "most_conditions_show",
        ),
        "tests/test_judge.py",
    ),
    (
        "rimp_arm.studies.claims.judge",
        ("worst", "window_mask", "per_joint", "failed"),
        "tests/test_judge.py",
    ),
    (
        "rimp_arm.studies.reproduce3",
        (
            "_claim_a1", "_claim_a2", "_claim_b", "_claim_c", "_claim_c2", "_claims_d",
            "judge_c2_tuned", "printed_table",
        ),
        "tests/test_section3.py",
    ),
    (
        "rimp_arm.studies.claims.command",
        ("sensitivity_lines",),
        "tests/test_judge_sensitivity.py",
    ),
    # the comparisons between runs (section 3's declarations) and the nominal key (the map's)
    (
        "rimp_arm.studies.claims.judge",
        ("pick", "ratio", "figure"),
        "tests/test_judge_relative.py",
    ),
    ("rimp_arm.studies.claims.stats", ("ratio_interval",), "tests/test_judge_relative.py"),
    ("rimp_arm.studies.claims.declare", ("_nominal",), "tests/test_judge_map.py"),
)  # fmt: skip
#: mutants that cannot change behaviour: (module, function, description) -> reason
EQUIVALENT: dict[tuple[str, str, str], str] = {}

_CMP_SWAPS = {
    ast.Lt: (ast.LtE, ast.Gt),
    ast.LtE: (ast.Lt, ast.GtE),
    ast.Gt: (ast.GtE, ast.Lt),
    ast.GtE: (ast.Gt, ast.LtE),
    ast.Eq: (ast.NotEq,),
    ast.NotEq: (ast.Eq,),
    ast.In: (ast.NotIn,),
    ast.NotIn: (ast.In,),
}
_WORDS = {
    "pass": "fail",
    "fail": "pass",
    "HOLDS": "FAILS",
    "FAILS": "HOLDS",
    "before_event": "after_event",
    "after_event": "before_event",
}
_SYM = {
    ast.Lt: "<",
    ast.LtE: "<=",
    ast.Gt: ">",
    ast.GtE: ">=",
    ast.Eq: "==",
    ast.NotEq: "!=",
    ast.In: "in",
    ast.NotIn: "not in",
}


@dataclass(frozen=True)
class Mutant:
    module: str
    function: str
    index: int  # the site's number in the function, in `sites` order
    what: str
    tests: str


def _function(module: str, name: str) -> tuple[ast.FunctionDef, str]:
    path = Path(importlib.import_module(module).__file__)
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name == name:
            return node, path.read_text()
    raise LookupError(f"{module}.{name}")


def sites(fn: ast.FunctionDef) -> list[tuple[ast.AST, str, object]]:
    """(node, description, replacement) for every mutation of fn, in walk order."""
    out = []
    for node in ast.walk(fn):
        if isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                for new in _CMP_SWAPS.get(type(op), ()):
                    out.append(
                        (node, f"line {node.lineno}: {_SYM[type(op)]} -> {_SYM[new]}", (i, new))
                    )
        elif isinstance(node, ast.BoolOp):
            new = ast.Or if isinstance(node.op, ast.And) else ast.And
            out.append(
                (node, f"line {node.lineno}: {type(node.op).__name__} -> {new.__name__}", new)
            )
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            out.append((node, f"line {node.lineno}: not removed", None))
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add | ast.Sub):
            new = ast.Sub if isinstance(node.op, ast.Add) else ast.Add
            out.append(
                (node, f"line {node.lineno}: {type(node.op).__name__} -> {new.__name__}", new)
            )
        elif isinstance(node, ast.Constant) and node.value in _WORDS:
            out.append(
                (node, f"line {node.lineno}: {node.value!r} -> {_WORDS[node.value]!r}", None)
            )
    return out


class _Apply(ast.NodeTransformer):
    def __init__(self, target: ast.AST, replacement: object) -> None:
        self.target, self.replacement = target, replacement

    def visit(self, node):
        if node is self.target:
            r = self.replacement
            if isinstance(node, ast.Compare):
                i, new = r
                node.ops[i] = new()
                return node
            if isinstance(node, ast.BoolOp):
                node.op = r()
                return node
            if isinstance(node, ast.UnaryOp):
                return self.generic_visit(node.operand)
            if isinstance(node, ast.BinOp):
                node.op = r()
                return node
            if isinstance(node, ast.Constant):
                return ast.copy_location(ast.Constant(_WORDS[node.value]), node)
        return self.generic_visit(node)


def mutated_function(module: str, name: str, index: int):
    """The function `module.name` with mutation `index` applied, compiled in the module."""
    fn, _ = _function(module, name)
    node, _, replacement = sites(fn)[index]
    fn = _Apply(node, replacement).visit(fn)
    fn.decorator_list = []
    tree = ast.fix_missing_locations(ast.Module(body=[fn], type_ignores=[]))
    mod = importlib.import_module(module)
    namespace = dict(vars(mod))
    exec(compile(tree, f"<mutant {module}.{name}#{index}>", "exec"), namespace)
    return getattr(mod, name), namespace[name]


def install(module: str, name: str, index: int) -> None:
    """Put the mutant in place of the original everywhere it is referenced."""
    original, mutant = mutated_function(module, name, index)
    for mod in list(sys.modules.values()):
        if mod is None or not getattr(mod, "__name__", "").startswith(("rimp_arm", "controllers")):
            continue
        for attr, value in list(vars(mod).items()):
            if value is original:
                setattr(mod, attr, mutant)


def pytest_configure(config) -> None:  # the plugin: the mutant from the environment
    spec = os.environ.get(ENV_SPEC)
    if spec:
        m = json.loads(spec)
        install(m["module"], m["function"], m["index"])


def mutants(select: str = "") -> list[Mutant]:
    out = []
    for module, functions, tests in TARGETS:
        for name in functions:
            fn, _ = _function(module, name)
            for i, (_, what, _) in enumerate(sites(fn)):
                m = Mutant(module, name, i, what, tests)
                if select in f"{module}.{name} {what}":
                    out.append(m)
    return out


def run(m: Mutant | None, timeout: float = 600.0) -> tuple[bool, str]:
    """(caught, the first failing test or the reason)."""
    env = dict(os.environ)
    tests = m.tests if m else "tests/test_judge.py tests/test_section3.py"
    if m is not None:
        env[ENV_SPEC] = json.dumps({"module": m.module, "function": m.function, "index": m.index})
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "benchmarks.mutate_judges",
           "-p", "no:cacheprovider", *(Path(t).name for t in tests.split())]  # fmt: skip
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    try:
        p = subprocess.run(
            cmd, cwd=ROOT / "tests", env=env, capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return True, "timeout"
    failed = [line for line in p.stdout.splitlines() if line.startswith(("FAILED", "ERROR"))]
    return p.returncode != 0, failed[0] if failed else ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--list", action="store_true")
    ap.add_argument("-k", default="", help="only mutants whose name contains this")
    args = ap.parse_args()
    ms = mutants(args.k)
    if args.list:
        for m in ms:
            print(f"{m.module}.{m.function} #{m.index}: {m.what}")
        print(f"{len(ms)} mutants")
        return 0
    t0 = time.perf_counter()
    ok, why = run(None)
    if ok:
        print(f"the unmutated code fails its tests: {why}")
        return 2
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run, ms))
    survivors = []
    for m, (caught, _why) in zip(ms, results, strict=True):
        if not caught:
            key = (m.module, m.function, m.what)
            note = f"  (equivalent: {EQUIVALENT[key]})" if key in EQUIVALENT else ""
            survivors.append((m, note))
    caught = len(ms) - len(survivors)
    equivalent = sum(1 for _, note in survivors if note)
    print(f"command: python benchmarks/mutate_judges.py{' -k ' + args.k if args.k else ''}")
    print(
        f"{len(ms)} mutants: {caught} caught, {equivalent} equivalent, "
        f"{len(survivors) - equivalent} survived ({time.perf_counter() - t0:.0f} s)"
    )
    by_fn: dict[str, list[int]] = {}
    for m, (c, _) in zip(ms, results, strict=True):
        by_fn.setdefault(f"{m.module.rsplit('.', 1)[-1]}.{m.function}", [0, 0])
        by_fn[f"{m.module.rsplit('.', 1)[-1]}.{m.function}"][0] += 1
        by_fn[f"{m.module.rsplit('.', 1)[-1]}.{m.function}"][1] += int(c)
    for name, (n, c) in by_fn.items():
        print(f"  {name:36s} {c}/{n} caught")
    for m, note in survivors:
        print(f"  SURVIVED {m.module}.{m.function} #{m.index}: {m.what}{note}")
    return 1 if len(survivors) > equivalent else 0


if __name__ == "__main__":
    raise SystemExit(main())
