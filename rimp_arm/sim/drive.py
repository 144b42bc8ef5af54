"""The Simulator's drive parameters: each a slice of an mjData field the drive names
(`rimp_arm.arm.Drive.slots`, e.g. a valve's live supply pressure), read and written per
simulation by name, with each simulation's nominal values (what events scale)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from rimp_arm.arm import Drive, drive_for


@dataclass(frozen=True)
class PlantParams:
    """Per-simulation plant parameters: payload mass (kg) and the drive's parameters
    (`Drive.params`, e.g. a valve's supply pressure in Pa), each (nsim,) or (nsim, n)."""

    payload_mass: np.ndarray  # (nsim,)
    drive: Mapping[str, np.ndarray] = field(default_factory=dict)


class DriveParameters:
    """The Simulator's part that knows its drive and the drive's per-simulation parameters
    (a mixin: it uses the Simulator's model, batch and nsim)."""

    def _find_drive(self, model: mujoco.MjModel, drive: Drive | None) -> None:
        """The drive and its parameters: compiled, and each simulation's nominal."""
        self.drive = drive_for(model) if drive is None else drive
        self._slots = {p: self.drive.slots(model, p) for p in self.drive.params}
        fresh = mujoco.MjData(model)
        #: each drive parameter's compiled values, one per actuator that has it
        self.compiled = {p: getattr(fresh, f)[i].copy() for p, (f, i) in self._slots.items()}
        #: each simulation's nominal drive parameters, (nsim, n) each: the compiled ones
        #: unless reset() was given per-simulation values; events that scale one scale these
        self.nominal = {
            p: np.broadcast_to(v, (self.nsim, len(v))).copy() for p, v in self.compiled.items()
        }

    def drive_param(self, param: str) -> np.ndarray:
        """Live values of a drive parameter (e.g. "supply_pressure", Pa), (nsim, n): a copy."""
        field_name, idx = self._slot(param)
        return self.batch.bind(field_name)[:, idx]

    def set_drive_param(self, param: str, values, ids: Sequence[int] | None = None) -> None:
        """Live values of a drive parameter for simulations ids (default all): scalar, (n,)
        one per simulation, or (n, k) one per actuator; from the next step. The drive
        checks them (ValueError naming what is allowed)."""
        field_name, idx = self._slot(param)
        sel = np.arange(self.nsim) if ids is None else np.asarray(ids, dtype=int)
        p = self.drive.check(self.model, param, values)
        if p.ndim == 1:
            p = p[:, None]
        state = self.batch.bind(field_name)
        state[np.ix_(sel, idx)] = np.broadcast_to(p, (len(sel), len(idx)))

    def _slot(self, param: str) -> tuple[str, np.ndarray]:
        if param not in self._slots:
            allowed = ", ".join(self._slots) or "none"
            raise KeyError(f"drive parameter {param!r}: the {self.drive.name} drive has {allowed}")
        return self._slots[param]
