"""One-way dependencies: controllers import neither mujoco nor loggers; the simulator does
not import loggers."""

import ast
from pathlib import Path

import rimp_arm
import rimp_arm.controllers as controllers
import rimp_arm.sim as sim

LOGGERS = {"mcap", "rerun", "foxglove", "matplotlib", "rimp_arm.logs"}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _bad(names: set[str], banned: set[str]) -> set[str]:
    return {n for n in names if any(n == b or n.startswith(b + ".") for b in banned)}


def test_controllers_import_no_mujoco_or_loggers():
    files = sorted(Path(controllers.__file__).parent.glob("*.py"))
    assert len(files) >= 5
    for f in files:
        assert not _bad(_imports(f), LOGGERS | {"mujoco", "dm_control"}), f


def test_simulator_imports_no_loggers():
    parts = sorted(Path(sim.__file__).parent.glob("*.py"))  # the Simulator's parts
    assert {p.stem for p in parts} >= {"__init__", "simulator", "payload", "drive", "records"}
    for f in parts:
        assert not _bad(_imports(f), LOGGERS), f
    assert not _bad(_imports(Path(rimp_arm.model.__file__)), LOGGERS)


def test_detector_sees_imports():
    # the check above would catch a logger import (the test can fail)
    assert _bad({"mcap.writer", "numpy"}, LOGGERS) == {"mcap.writer"}


# --------------------------------------------------------------------------- the layers

ROOT = Path(__file__).resolve().parent.parent  # the source tree: what the layers are of
#: lowest first; a module may import its own layer and those below, never one above
LAYERS: list[tuple[str, set[str]]] = [
    ("base", {"errors", "signals", "files", "identify", "_version", "_plugin", "controllers"}),
    ("arm", {"arm", "reference", "dynamics"}),  # what every arm model has, any drive
    ("simulator", {"sim"}),
    ("plants", {"plants"}),  # each arm's composition, drives, events and statics
    ("model", {"model"}),  # load_model by name, and the names re-exported since 0.1
    ("config", {"config"}),
    ("engine", {"engine", "env"}),
    ("logs", {"logs"}),
    ("studies", {"studies"}),
    ("commands", {"cli", "__main__", ""}),  # "": the package facade rimp_arm/__init__.py
]


def _modules() -> dict[str, Path]:
    mods = {}
    for f in sorted((ROOT / "rimp_arm").rglob("*.py")):
        parts = list(f.relative_to(ROOT).with_suffix("").parts)
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    for f in sorted((ROOT / "controllers").glob("*.py")):  # mapped into the package
        mods["rimp_arm.controllers" + ("" if f.stem == "__init__" else "." + f.stem)] = f
    return mods


def module_imports(name: str, source: str, mods: set[str], is_pkg: bool = False) -> set[str]:
    """The rimp_arm modules `source` imports, at any depth (function-level imports too)."""
    pkg = name if is_pkg else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                found.add(sub if sub in mods or sub.endswith("._build_info") else base)
    out = set()
    for n in found:
        if n.endswith("._build_info"):  # generated at build time, imports nothing
            continue
        while n and n not in mods:
            n = n.rpartition(".")[0]
        if n and n != name:
            out.add(n)
    return out


def import_graph() -> dict[str, set[str]]:
    mods = _modules()
    return {
        m: module_imports(m, f.read_text(), set(mods), f.name == "__init__.py")
        for m, f in mods.items()
    }


def layer_of(module: str) -> int:
    rest = module.removeprefix("rimp_arm").removeprefix(".")
    head = rest.split(".")[0]
    for i, (_, names) in enumerate(LAYERS):
        if head in names:
            return i
    raise AssertionError(f"module {module} is in no layer of tests/test_layering.py: place it")


def upward(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    return sorted((a, b) for a, bs in graph.items() for b in bs if layer_of(b) > layer_of(a))


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_runs_up_a_layer_and_no_circles():
    graph = import_graph()
    assert len(graph) >= 30
    for m in graph:
        layer_of(m)  # every module is placed
    assert upward(graph) == []
    assert cycles(graph) == []


def test_layer_checks_can_fail():
    """Negative controls: a function-level import up a layer is seen, and reported; a
    circle is found."""
    mods = {"rimp_arm.sim", "rimp_arm.cli", "rimp_arm.arm"}
    src = "def f():\n    from rimp_arm.cli import main\n    import rimp_arm.arm as m\n"
    seen = module_imports("rimp_arm.sim", src, mods)
    assert seen == {"rimp_arm.cli", "rimp_arm.arm"}
    assert upward({"rimp_arm.sim": seen}) == [("rimp_arm.sim", "rimp_arm.cli")]
    loop = {
        "rimp_arm.a": {"rimp_arm.b"},
        "rimp_arm.b": {"rimp_arm.c"},
        "rimp_arm.c": {"rimp_arm.a"},
    }
    assert cycles(loop) == [["rimp_arm.a", "rimp_arm.b", "rimp_arm.c"]]
    assert cycles({"rimp_arm.a": {"rimp_arm.b"}, "rimp_arm.b": set()}) == []


# --------------------------------------------------------------------------- the plants

#: the layers that must not know which arms exist: they reach a plant through the seam
#: (rimp_arm.plants, its base) or by name (rimp_arm.model), never a plant package
GENERIC = ("rimp_arm.arm", "rimp_arm.sim", "rimp_arm.reference", "rimp_arm.dynamics",
           "rimp_arm.config", "rimp_arm.engine", "rimp_arm.logs")  # fmt: skip
PLANT_PACKAGES = ("rimp_arm.plants.hydraulic", "rimp_arm.plants.electric")


def plant_leaks(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    return sorted(
        (a, b)
        for a, bs in graph.items()
        if a.startswith(GENERIC)
        for b in bs
        if b.startswith(PLANT_PACKAGES)
    )


def test_generic_layers_import_no_plant_package():
    graph = import_graph()
    assert any(m.startswith("rimp_arm.plants.hydraulic.") for m in graph)  # they are seen
    assert plant_leaks(graph) == []
    # negative control: an engine module importing the valves is reported
    leak = {"rimp_arm.engine.runner": {"rimp_arm.plants.hydraulic.valves", "rimp_arm.plants"}}
    assert plant_leaks(leak) == [("rimp_arm.engine.runner", "rimp_arm.plants.hydraulic.valves")]


def test_docs_metrics_table_is_the_declarations():
    import re

    from rimp_arm.engine.results import JOINT_METRICS

    section = (ROOT / "docs" / "metrics.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| (.+?) \|$", section, re.M))
    assert rows == {d.name: d.doc for d in JOINT_METRICS.values()}
