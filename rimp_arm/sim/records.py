"""The Simulator's records: the mjData fields every rollout records (what the metrics
read, plus what sinks ask for), in buffers reused per rollout length, and the stepping
itself on `mujoco.batch.Batch` (its core called directly with buffers checked once)."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco.batch import SimulationError

#: what every rollout records, (nsim, nstep, ...) each: what the metrics need (joint angles,
#: the tool point); a sink asks for more with `fields` (the logs: velocities, drive states,
#: forces, body poses), and runs without one do not pay for them (about 0.4 us a step)
RECORD = ("qpos", "site_xpos")


class Records:
    """The Simulator's part that steps the batch and records (a mixin: it uses the
    Simulator's model, batch, nsim, command_scale and the payload's record fix)."""

    def _init_records(self, model: mujoco.MjModel) -> None:
        """What rollouts record and the buffers they fill; the problems and errors of a
        run."""
        #: (simulation, one line) per thing that went wrong in a run (a refused pick-up, ...)
        self.problems: list[tuple[int, str]] = []
        #: simulation -> the MuJoCo error that stopped it (it keeps its state; the others run)
        self.errors: dict[int, str] = {}
        #: fields every rollout records (RECORD plus what sinks asked for)
        self.record: tuple[str, ...] = RECORD
        self._out: dict[int, dict[str, np.ndarray]] = {}
        self._records: dict[int, list] = {}
        self._qpos = self.batch.bind("qpos")  # a live view of the states
        self._ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)
        #: Batch.rollout's own validation costs ~15 us a call, as much as a 1 ms step: with
        #: the pinned mujoco==4.0.1 the engine calls its core directly, with buffers it
        #: allocated and checked once (tests/test_engine.py compares both paths)
        self.fast_rollout = hasattr(self.batch, "_b") and hasattr(self.batch, "_check")

    def record_also(self, fields: Sequence[str]) -> None:
        """Record these mjData fields too (e.g. "xpos", "xquat" for body poses)."""
        record = tuple(dict.fromkeys((*self.record, *fields)))
        for name in record:
            if not hasattr(self._scratch, name):
                raise ValueError(f"cannot record {name!r}: not an mjData field")
        if record != self.record:
            self.record = record
            self._out.clear()
            self._records.clear()

    def rollout(self, control: np.ndarray) -> dict[str, np.ndarray]:
        """Advance every simulation by control.shape[1] physics steps with the controls
        control (nsim, nstep, nu) (ctrl itself, or times `command_scale` if set). Returns
        the records of `self.record` (RECORD unless `record_also` added fields),
        (nsim, nstep, ...), in buffers reused by the next call of the same length (copy to
        keep)."""
        nstep = control.shape[1]
        if self.command_scale is not None:
            control = control * self.command_scale
        out = self._out.get(nstep)
        if out is None:
            out = {}
            for name in self.record:
                shape = getattr(self._scratch, name).shape
                out[name] = np.empty((self.nsim, nstep, *shape), dtype=np.float64)
            self._out[nstep] = out
            self._records[nstep] = [(name, 0, buf) for name, buf in out.items()]
        if (
            self.fast_rollout
            and control.dtype == np.float64
            and control.flags.c_contiguous
            and control.shape == (self.nsim, nstep, self.model.nu)
        ):
            b = self.batch
            try:
                b._check(
                    None, b._b.rollout(None, nstep, control, self._ctrl_spec, self._records[nstep])
                )
            except SimulationError as exc:  # theirs alone: the others ran to completion
                self._note_errors(exc)
        else:
            try:
                self.batch.rollout(nstep, control=control, record=self.record, out=out)
            except SimulationError as exc:
                self._note_errors(exc)
        if self.held.any() and ("xpos" in out or "xquat" in out):
            self._fix_payload_records(out)
        self.step_count += nstep
        return out

    def _note_errors(self, exc: SimulationError) -> None:
        for i in np.asarray(exc.ids).tolist():
            self.errors.setdefault(int(i), self.batch.error(int(i)) or "a MuJoCo error")

    def warnings(self) -> np.ndarray:
        """MuJoCo warning counts per simulation (mjData.warning[:].number summed)."""
        # batch.warning is (nsim, mjNWARNING, 2): mjWarningStat's (lastinfo, number)
        return np.asarray(self.batch.warning)[:, :, 1].sum(axis=1)
