"""Per-episode plant parameters of the environments: the `reset(options=...)` keys, their
checks, and the uniform draws of `randomize=` (no Gymnasium needed here)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from rimp_arm.config.scenario import Scenario
from rimp_arm.errors import ScenarioError
from rimp_arm.plants import Plant

#: what each option is, for messages and for `info` (key without "plant." -> info key)
INFO_KEYS = {"payload_mass": "payload_mass_kg", "supply_pressure": "supply_pressure_pa"}


def option_keys(plant: Plant) -> tuple[str, ...]:
    """The reset options a plant takes: "plant.<key>" for each of its per-simulation
    parameters (payload mass in kg; supply pressure in Pa on the hydraulic arms). These are
    the parameters a batch may vary without compiling the model again."""
    return tuple(f"plant.{k}" for k in plant.per_sim_params)


def _number(key: str, value: Any, where: str) -> float:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"{where}: {key}: must be a finite number, got {value!r}")
    return float(value)


def _known(key: Any, plant: Plant, where: str) -> str:
    allowed = option_keys(plant)
    if key in allowed:
        return key
    extra = ""
    if key == "plant.supply_pressure":
        extra = f" (the {plant.name} arm has no hydraulic supply)"
    raise ScenarioError(
        f"{where}: {key!r}: not a per-episode plant parameter{extra}; allowed: "
        + ", ".join(allowed)
    )


def check_values(
    values: Mapping[str, Any], scn: Scenario, plant: Plant, where: str
) -> dict[str, float]:
    """{"plant.payload_mass": 60.0, ...} checked as the scenario file's [plant] keys are
    (the plant's own ranges and messages); returns {"payload_mass": 60.0, ...}."""
    if not isinstance(values, Mapping):
        raise ScenarioError(
            f"{where}: must be a dict {{'plant.payload_mass': kg, ...}}, got {values!r}"
        )
    out: dict[str, float] = {}
    for key, value in values.items():
        out[_known(key, plant, where).removeprefix("plant.")] = _number(key, value, where)
    if out:
        _check_plant(scn, plant, out, where)
    return out


def _check_plant(scn: Scenario, plant: Plant, values: Mapping[str, float], where: str) -> None:
    # the scenario loader's checks: the [plant] ranges, and events the new values allow
    data = {"plant": {**scn["plant"], **values}}
    plant.check(data, where)
    for i, ev in enumerate(scn["events"]):
        plant.check_event(ev, f"events.{i}", data, where)


class Randomizer:
    """Uniform draws of plant parameters per episode: {"plant.payload_mass": (lo, hi), ...}
    (kg, Pa), each end checked as a reset option is. Every reset draws every key, in the
    order given, from the environment's generator (so an option given to one reset does not
    shift the draws of the next)."""

    def __init__(self, ranges: Mapping[str, Any] | None, scn: Scenario, plant: Plant) -> None:
        where = "randomize"
        self.ranges: dict[str, tuple[float, float]] = {}
        if ranges is None:
            return
        if not isinstance(ranges, Mapping):
            raise ScenarioError(
                f"{where}: must be a dict {{'plant.payload_mass': (lo, hi), ...}}, got {ranges!r}"
            )
        for key, pair in ranges.items():
            name = _known(key, plant, where).removeprefix("plant.")
            if isinstance(pair, str | bytes) or not hasattr(pair, "__len__") or len(pair) != 2:
                raise ScenarioError(
                    f"{where}: {key}: must be a pair (lo, hi) of numbers, got {pair!r}"
                )
            lo, hi = (_number(key, v, where) for v in pair)
            if lo > hi:
                raise ScenarioError(f"{where}: {key}: must be (lo, hi) with lo <= hi, got {pair!r}")
            for end in (lo, hi):
                _check_plant(scn, plant, {name: end}, where)
            self.ranges[name] = (lo, hi)

    def __bool__(self) -> bool:
        return bool(self.ranges)

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self.ranges.items()}

    def worst(self) -> dict[str, float]:
        """The corner the valves find hardest to hold: the heaviest payload on the lowest
        supply pressure."""
        out = {}
        for k, (lo, hi) in self.ranges.items():
            out[k] = hi if k == "payload_mass" else lo
        return out


def holding_error(exc: ValueError, values: Mapping[str, float], where: str) -> ScenarioError:
    """A reset the drives cannot hold (ValueError of the hold computation) as a
    ScenarioError naming the options that made it."""
    given = ", ".join(f"plant.{k}={v:g}" for k, v in values.items()) or "the scenario's"
    return ScenarioError(f"{where}: {given}: the arm cannot be held at its start pose: {exc}")
