"""Scenarios as the engine runs them: validated with overrides, one per simulation of a
batch, the keys that may differ, and the reference they describe (cached)."""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

import rimp_arm.reference as refmod
from rimp_arm.config.laws import resolve_law
from rimp_arm.config.options import is_value_list
from rimp_arm.config.scenario import (
    DELETE,
    Scenario,
    ScenarioError,
    load,
    read_text,
    resolve,
)
from rimp_arm.controllers import REGISTRY
from rimp_arm.plants import get_plant

#: references built in this process, by (reference table, geometry): a Reference does not
#: change once built, and repeated runs (reproduce, sweeps, benchmarks) reuse it
_REFERENCES: dict[tuple, refmod.Reference] = {}


def build_reference(
    scn: Scenario, geometry: refmod.ArmGeometry | refmod.ChainKinematics
) -> refmod.Reference:
    r = scn["reference"]
    # a closed-form geometry is its numbers (cached by them); another arm's is its model
    fields = getattr(geometry, "__dataclass_fields__", None)
    key = None
    if fields is not None:
        key = (
            repr(sorted(r.items())),
            *(tuple(np.atleast_1d(getattr(geometry, f)).tolist()) for f in fields),
        )
    ref = _REFERENCES.get(key) if key is not None else None
    if ref is not None:
        return ref
    try:
        ref = refmod.REFERENCE_TYPES[r["type"]].build(r, geometry)
    except (refmod.UnreachableError, ValueError) as exc:
        raise ScenarioError(f"{scn.path}: [reference]: {exc}") from None
    if len(_REFERENCES) >= 64:
        _REFERENCES.clear()
    if key is not None:
        _REFERENCES[key] = ref
    return ref


def plain(value: Any) -> Any:
    """numpy scalars and arrays as the Python numbers and lists a scenario file holds (so
    that np.int64(10) is the integer 10 to the checks, as it is to a user)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


def flatten_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword overrides section__key=value (and a dict under `overrides`) as --set keys;
    a key given both ways is refused (which one was meant is not ours to guess)."""
    flat: dict[str, Any] = {}
    given = dict(overrides)
    if "overrides" in given and not isinstance(given["overrides"], Mapping):
        raise ScenarioError(
            f"overrides: must be a dict {{'section.key': value}}, got {given['overrides']!r}"
        )
    for key, value in given.pop("overrides", {}).items():
        if not isinstance(key, str):
            raise ScenarioError(
                f"overrides: keys are 'section.key' strings (as for --set), got "
                f"{type(key).__name__} {key!r:.80}"
            )
        flat[key] = plain(value)
    for key, value in given.items():
        dotted = key.replace("__", ".", 1)
        if dotted in flat:
            raise ScenarioError(
                f"{dotted}: given twice (as overrides[{dotted!r}] and as {key}=); allowed: once"
            )
        flat[dotted] = plain(value)
    return flat


def check_per_sim(per_sim: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, list]:
    """per_sim as {key: list}: one value per simulation, every list as long, and no
    [scenario].nsim override that says otherwise."""
    out = {}
    for key, values in per_sim.items():
        if not is_value_list(values):
            raise ScenarioError(
                f"per_sim: {key}: must be a list of values, one per simulation; got {values!r}"
            )
        out[key] = plain(list(values))
    lengths = {len(v) for v in out.values()}
    if len(lengths) != 1 or 0 in lengths:
        shown = ", ".join(f"{k}: {len(v)}" for k, v in out.items())
        raise ScenarioError(f"per_sim: every list needs the same length >= 1; got {shown}")
    nsim = overrides.get("scenario.nsim")
    if nsim is not None and nsim != next(iter(lengths)):
        raise ScenarioError(
            f"scenario.nsim = {nsim!r}: per_sim gives {next(iter(lengths))} simulations; "
            "allowed: leave scenario.nsim out (the lists' length is the batch size)"
        )
    return out


def per_sim_keys(scn: Scenario) -> list[str]:
    """The --set keys that may differ between the simulations of one batch."""
    keys = [f"plant.{k}" for k in get_plant(scn["scenario"]["model"]).per_sim_params]
    keys += ["plant.encoder_bits", "plant.encoder_offset"]
    keys += [f"controller.{k}" for k in resolve_law(scn["controller"]["name"]).params]
    for i, ev in enumerate(scn["events"]):
        keys += [f"events.{i}.t", *(f"events.{i}.{k}" for k in ev if k not in ("t", "type"))]
    return keys


def load_batch(
    scenario: str,
    overrides: Mapping[str, Any],
    controller: str | None,
    per_sim: Mapping[str, Sequence[Any]],
    note: Callable[[str], None] | None = None,
) -> list[Scenario]:
    """One validated scenario per simulation: the i-th has overrides plus the i-th value of
    every per_sim key (so simulation i equals `rimp-arm run` with those --set values). Only
    `per_sim_keys` may differ; [scenario].nsim is the length of the lists."""
    try:
        per_sim = check_per_sim(per_sim, overrides)
    except ScenarioError as exc:
        raise ScenarioError(f"{scenario}: {exc}") from None
    lengths = {len(v) for v in per_sim.values()}
    first = {k: v[0] for k, v in per_sim.items()}
    base = load_for_run(scenario, {**overrides, **first}, controller, note)
    # the sizing keys compile into the model: run_scenario gives each value its own batch
    model_keys = [f"plant.{k}" for k in get_plant(base["scenario"]["model"]).model_params]
    allowed = per_sim_keys(base) + model_keys
    for key in per_sim:
        if key not in allowed:
            raise ScenarioError(
                f"{base.path}: per_sim: {key}: cannot differ between the simulations of one "
                f"run; allowed: {', '.join(allowed)}"
            )
    (n,) = lengths
    out = []
    for i in range(n):
        over = {**overrides, **{k: v[i] for k, v in per_sim.items()}, "scenario.nsim": 1}
        out.append(load_for_run(scenario, over, controller))
    return out


def load_for_run(
    scenario: str,
    overrides: Mapping[str, Any],
    controller: str | None,
    note: Callable[[str], None] | None = None,
) -> Scenario:
    """Load with overrides; `controller` replaces [controller].name and drops the
    parameters the new law does not have (reported through note)."""
    overrides = dict(overrides)
    if controller is not None:
        from rimp_arm.config.laws import resolve_law

        resolve_law(controller, f"--controller {controller}")
        path = resolve(scenario)
        try:
            raw = tomllib.loads(read_text(path))
        except ValueError as exc:
            raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
        cls = REGISTRY[controller]
        table = raw.get("controller", {})
        other = table.get("name") != controller  # the file's values are another law's
        for key in table:
            if key in ("name", "period") or f"controller.{key}" in overrides:
                continue
            if key not in cls.params:
                overrides[f"controller.{key}"] = DELETE
                if note:
                    note(f"note: ignoring [controller].{key} (not a parameter of {controller})")
            elif other and note:  # the same name may mean something else in another law
                note(
                    f"note: keeping [controller].{key} = {table[key]!r} of {table.get('name')} "
                    f"for {controller} ({cls.params[key].doc})"
                )
        overrides["controller.name"] = controller
    return load(scenario, overrides)
