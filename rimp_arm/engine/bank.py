"""The engine's per-run parts: the controller bank (one law per group of simulations),
the reference on the physics grid, the event schedule."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from rimp_arm.config.laws import resolve_law
from rimp_arm.config.scenario import (
    Scenario,
)
from rimp_arm.controllers import Controller
from rimp_arm.plants import Plant, get_plant
from rimp_arm.sim import Simulator


def make_controller(
    scn: Scenario, lsb: float, nominal: Mapping[str, Any] | None = None
) -> Controller:
    """The scenario's law; defaults that follow the plant (`Param.nominal`) take the selected
    plant's measured values (`Plant.nominal`, computed here when not given)."""
    c = scn["controller"]
    cls = resolve_law(c["name"])  # a law of the user's own file is imported once here too
    params = {k: v for k, v in c.items() if k not in ("name", "period")}
    plant = get_plant(scn["scenario"]["model"])
    if nominal is None and any(p.nominal for p in cls.params.values()):
        nominal = plant.nominal(scn["plant"])
    return cls(c["period"], len(plant.joints), lsb, nominal=nominal, **params)


class ControllerBank(Controller):
    """The law of every simulation: one controller per group of simulations with the same
    parameters and encoder resolution (a batch whose simulations share them is one group),
    stepped on its rows. Decentralised like its members."""

    def __init__(self, groups: list[tuple[np.ndarray, Controller]]) -> None:
        self.groups = groups
        first = groups[0][1]
        self.name, self.period, self.preview = first.name, first.period, first.preview
        self.njoint, self.lsb, self.values = first.njoint, first.lsb, first.values
        self.state_units = first.state_units
        # a group whose law reads the tachometer makes the bank read it for all
        self.uses_velocity = any(c.uses_velocity for _, c in groups)
        self.needs_model = any(c.needs_model for _, c in groups)
        self.nsim = 0

    def observe(self, velocity: np.ndarray) -> None:
        for idx, c in self.groups:
            if c.uses_velocity:
                c.observe(velocity if len(self.groups) == 1 else velocity[idx])

    def attach(self, oracle: Any) -> None:
        for _, c in self.groups:
            if c.needs_model:
                c.attach(oracle)

    def reset(self, nsim: int) -> None:
        self.nsim = nsim
        for idx, c in self.groups:
            c.reset(len(idx))

    def step(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        if len(self.groups) == 1:
            return self.groups[0][1].step(psi, ref, nstep)
        out = np.empty((psi.shape[0], nstep, psi.shape[1]))
        for idx, c in self.groups:
            out[idx] = c.step(psi[idx], ref[idx], nstep)
        return out

    def state(self) -> dict[str, np.ndarray]:
        if len(self.groups) == 1:
            return self.groups[0][1].state()
        out: dict[str, np.ndarray] = {}
        for idx, c in self.groups:
            for name, v in c.state().items():
                out.setdefault(name, np.full((self.nsim, self.njoint), np.nan))[idx] = v
        return out


class GridSignal:
    """f(step * h) of a path on the physics grid, computed a window of steps at a time, so
    that memory does not grow with the run (the loop reads it nearly in order: the
    reference a few intervals ahead, the metrics up to a block behind). Indexing takes a
    step, an array of steps or a slice; values equal those of f on the whole grid."""

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], h: float, nstep: int) -> None:
        self.fn, self.h, self.nstep = fn, h, nstep
        self.lo, self.values = 0, fn(np.arange(0, min(nstep, 1) + 1) * h)
        self.window = 20_000  # steps (20 s): 0.5 MB per 3-vector signal
        self.back = 2_000  # kept behind the first step asked for

    def _ensure(self, first: int, last: int) -> None:
        if self.lo <= first and last < self.lo + len(self.values):
            return
        lo = max(0, first - self.back)
        hi = min(self.nstep, max(last + 1, lo + self.window))
        self.lo, self.values = lo, self.fn(np.arange(lo, hi) * self.h)

    def at(self, first: int, offsets: np.ndarray) -> np.ndarray:
        """Values at steps first + offsets (offsets sorted, ascending): `self[first +
        offsets]` without a search for the window."""
        lo = first + int(offsets[0])
        hi = first + int(offsets[-1])
        if not (self.lo <= lo and hi < self.lo + len(self.values)):
            self._ensure(lo, hi)
        return self.values[offsets + (first - self.lo)]

    def __getitem__(self, idx):
        if isinstance(idx, int):
            if not self.lo <= idx < self.lo + len(self.values):
                self._ensure(idx, idx)
            return self.values[idx - self.lo]
        if isinstance(idx, slice):
            self._ensure(idx.start, idx.stop - 1)
            return self.values[idx.start - self.lo : idx.stop - self.lo]
        steps = np.asarray(idx)
        self._ensure(int(steps.min()), int(steps.max()))
        return self.values[steps - self.lo]


class EventSchedule:
    """Events at their physics steps, each for the simulations whose scenario has it there
    (per-simulation event times and keys group simulations with the same event)."""

    def __init__(self, scenarios: Sequence[Scenario], timestep: float) -> None:
        at: dict[int, dict[str, tuple[dict[str, Any], list[int]]]] = {}
        for i, scn in enumerate(scenarios):
            for ev in scn["events"]:
                key = repr(sorted(ev.items()))
                at.setdefault(int(round(ev["t"] / timestep)), {}).setdefault(key, (ev, []))[
                    1
                ].append(i)
        self.at = {s: [(ev, np.array(ids)) for ev, ids in g.values()] for s, g in at.items()}
        self.steps = sorted(self.at)

    def pieces(self, step0: int, nk: int) -> list[tuple[int, int]]:
        """[a, b) offsets of the interval starting at step0, cut at events inside it."""
        cuts = [s - step0 for s in self.steps if step0 < s < step0 + nk]
        if not cuts:
            return [(0, nk)]
        cuts = [0, *cuts, nk]
        return list(zip(cuts, cuts[1:], strict=False))


def controller_bank(
    scenarios: Sequence[Scenario], lsb: np.ndarray, wrap, nominal: Mapping[str, Any] | None = None
) -> ControllerBank:
    groups: dict[str, tuple[list[int], Scenario]] = {}
    for i, scn in enumerate(scenarios):
        key = repr((sorted(scn["controller"].items()), float(lsb[i])))
        groups.setdefault(key, ([], scn))[0].append(i)
    bank = []
    for ids, scn in groups.values():
        c = make_controller(scn, float(lsb[ids[0]]), nominal)
        bank.append((np.array(ids), wrap(c) if wrap is not None else c))
    return ControllerBank(bank)


def apply_events(
    plant: Plant, sim: Simulator, schedule: EventSchedule, step: int, sinks, notify=True
):
    for ev, ids in schedule.at.get(step, ()):
        plant.events[ev["type"]].apply(sim, ev, ids)
        if notify:
            for s in sinks:
                s.event(step, ev)
