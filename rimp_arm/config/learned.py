"""Learned-law files: a policy trained by `rimp-arm train`, saved as JSON (weights plus the
training record) and run by name, `learned:NAME` (a file shipped in
`controllers/policies/NAME.json`) or `learned:PATH.json`, wherever a law is named.

The file's keys (`FORMAT`, version 1):

| key | what |
|---|---|
| format, version | "rimp-arm learned law", 1 |
| kind | the policy class: "linear" or "mlp" (`rimp_arm.controllers.learned`) |
| model | the arm it was trained on ([scenario] model); runs of other arms are refused |
| period_s | the sampling period it was trained at (s); runs at another are refused |
| lsb_rad | the training encoder's resolution (rad), the unit of the network's inputs |
| kp_ref | per joint, K_ref of the features (unit current per rad/s) |
| weights | per joint, the class's parameters (6 for linear, 57 for mlp) |
| record | the training record: scenarios, conditions, seed, budget, versions, rewards |
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.errors import ScenarioError

FORMAT = "rimp-arm learned law"
VERSION = 1
#: a learned law: learned:NAME (shipped) or learned:PATH.json
LEARNED_LAW = re.compile(r"^learned:(?P<ref>.+)$")


def is_learned_law(name: object) -> bool:
    return isinstance(name, str) and LEARNED_LAW.match(name) is not None


def policies_dir() -> Path:
    """Where the shipped policies are (`controllers/policies`, installed with the laws)."""
    import rimp_arm.controllers

    return Path(rimp_arm.controllers.__file__).parent / "policies"


def shipped() -> dict[str, Path]:
    """The shipped learned laws: name (as in learned:NAME) -> file."""
    folder = policies_dir()
    return {p.stem: p for p in sorted(folder.glob("*.json"))} if folder.is_dir() else {}


def policy_path(name: str, where: str = "") -> Path:
    """The file of learned:REF: REF.json as a path, else a shipped name."""
    m = LEARNED_LAW.match(name)
    head = f"{where}: " if where else ""
    if m is None:
        raise ScenarioError(f"{head}{name!r}: not a learned law; allowed: learned:NAME")
    ref = m["ref"]
    if ref.endswith(".json"):
        path = Path(ref).expanduser()
        if not path.is_file():
            raise ScenarioError(f"{head}{name}: no such file {path} (a learned law: a .json file)")
        return path
    found = shipped()
    if ref not in found:
        raise ScenarioError(
            f"{head}{name}: no shipped learned law {ref!r}; allowed: "
            + (", ".join(f"learned:{k}" for k in found) or "(none shipped)")
            + ", or learned:PATH.json (a file of `rimp-arm train`)"
        )
    return found[ref]


def _finite(v: Any) -> bool:
    """A finite JSON number (not a bool; an integer too large for a float is not one)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _numbers(value: Any, n: int) -> bool:
    return isinstance(value, list) and len(value) == n and all(_finite(v) for v in value)


def read_policy(path: str | Path, name: str = "") -> dict[str, Any]:
    """The checked content of a learned-law file; ScenarioError naming the file, the key and
    what is allowed."""
    from rimp_arm.controllers.learned import KINDS, SIZES
    from rimp_arm.plants import PLANTS

    path = Path(path)
    head = f"{name}: {path}" if name else str(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ScenarioError(f"{head}: not a readable JSON file: {exc}") from None

    def bad(key: str, allowed: str) -> ScenarioError:
        got = data.get(key, "(missing)") if isinstance(data, dict) else "(not an object)"
        shown = repr(got) if len(repr(got)) <= 60 else repr(got)[:57] + "..."
        return ScenarioError(f"{head}: {key}: allowed: {allowed}; got {shown}")

    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise bad("format", f'"{FORMAT}" (a file written by `rimp-arm train`)')
    version = data.get("version")
    if isinstance(version, bool) or version != VERSION:
        raise bad("version", f"{VERSION} (this rimp-arm reads version {VERSION})")
    kind = data.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise bad("kind", " or ".join(f'"{k}"' for k in KINDS))
    model = data.get("model")
    if not isinstance(model, str) or model not in PLANTS:
        raise bad("model", ", ".join(f'"{k}"' for k in PLANTS))
    njoint = len(PLANTS[model].joints)
    for key in ("period_s", "lsb_rad"):
        v = data.get(key)
        if not (_finite(v) and 0 < v < 10):
            raise bad(key, "a number in (0, 10)")
    kp = data.get("kp_ref")
    if not _numbers(kp, njoint) or min(kp) <= 0:
        raise bad("kp_ref", f"a list of {njoint} positive numbers (unit current per rad/s)")
    w = data.get("weights")
    size = SIZES[kind]
    if not (isinstance(w, list) and len(w) == njoint and all(_numbers(x, size) for x in w)):
        raise bad("weights", f"{njoint} lists (one per joint) of {size} finite numbers ({kind})")
    if not isinstance(data.get("record", {}), dict):
        raise bad("record", "an object (the training record)")
    return data


def law_class(name: str, where: str = "") -> type:
    """A LearnedLaw subclass carrying the weights of the file learned:REF names."""
    from rimp_arm.controllers.learned import LearnedLaw

    path = policy_path(name, where)
    data = read_policy(path, f"{where}: {name}" if where else name)
    attrs = {
        "name": name,
        "kind": data["kind"],
        "theta": np.asarray(data["weights"], dtype=float),
        "kp_ref": np.asarray(data["kp_ref"], dtype=float),
        "train_lsb": float(data["lsb_rad"]),
        "train_period": float(data["period_s"]),
        "default_period": float(data["period_s"]),
        "model": data["model"],
        "record": data.get("record", {}),
        "source": str(path),
        "__doc__": f"Learned law ({data['kind']}) of {path.name}, trained on {data['model']}.",
    }
    stem = re.sub(r"\W", "_", path.stem)
    cls = type(f"Learned_{stem}", (LearnedLaw,), attrs)
    cls.__module__ = LearnedLaw.__module__
    return cls


def policy_json(
    kind: str,
    theta: np.ndarray,
    kp_ref: np.ndarray,
    lsb: float,
    period: float,
    model: str,
    record: dict[str, Any],
) -> str:
    """The text of a learned-law file (weights at full float64 precision: repr round-trips)."""
    data = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "model": model,
        "period_s": float(period),
        "lsb_rad": float(lsb),
        "kp_ref": [float(x) for x in kp_ref],
        "weights": [[float(x) for x in row] for row in np.asarray(theta)],
        "record": record,
    }
    return json.dumps(data, indent=1) + "\n"
