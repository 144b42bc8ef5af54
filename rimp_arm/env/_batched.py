"""N episodes of one scenario on one Simulator (one `mujoco.batch.Batch`), each at its own
time: the core of the vectorised environment (no Gymnasium needed here).

The runner's `Episode` steps its simulations in lockstep; a vectorised environment resets
each sub-environment when its own episode ends, so here every simulation has its own
interval index, and its events happen at its own physics steps. What a step computes is what
`Episode.advance` and `Metrics.sample` compute for one simulation (tests/test_env_vec.py
holds each sub-environment to a single environment's figures bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import rimp_arm.reference as refmod
from rimp_arm.engine.bank import EventSchedule, GridSignal
from rimp_arm.engine.loading import build_reference
from rimp_arm.engine.results import LOST_TRACKING_REV, quantise
from rimp_arm.errors import ScenarioError
from rimp_arm.plants import compile_model
from rimp_arm.sim import Simulator, steps_per_period


class BatchedEpisodes:
    """nsim episodes of a validated scenario (an `Environment`'s), each at its own interval.

    Between calls, `psi[i]` is sub-environment i's encoder reading at its sampling instant
    t_k (rad of psi) and `k[i]` its interval index."""

    def __init__(self, env: Any, nsim: int, nthread: int | None = None) -> None:
        scn, plant = env.scn, env.plant
        self.scn, self.plant, self.preview = scn, plant, env.preview
        try:
            model = compile_model(plant, scn, Simulator.hold_mode)
        except ValueError as exc:
            raise ScenarioError(f"{scn.path}: [plant]: {exc}") from None
        if nthread is None:
            nthread = max(1, min(nsim, _cpus()))
        self.sim = Simulator(
            model, nsim=nsim, nthread=nthread, command_scale=plant.command_scale(model)
        )
        self.nsim = nsim
        h = self.sim.timestep
        self.n = steps_per_period(scn["controller"]["period"], h, "[controller].period")
        self.total = int(round(scn["scenario"]["duration"] / h))
        self.nint = math.ceil(self.total / self.n)
        self.duration = float(scn["scenario"]["duration"])
        reference = build_reference(scn, refmod.ArmGeometry.from_model(model))
        self.scale = plant.psi_scale(model)
        scale = self.scale

        def r_psi(t: np.ndarray) -> np.ndarray:  # the reference in psi (rad), as setup's
            return reference(t) * scale

        fn = r_psi if np.any(scale != 1.0) else reference
        self.r_grid = GridSignal(fn, h, self.total + (self.preview + 1) * self.n + 1)
        # the arm's start pose from the grid's first values, as setup reads it
        self.arm_qpos0 = self.r_grid[0] / scale
        # the sub-environments read the grid at different times: one window holds it all,
        # computed at once (the same one window a single environment computes, up to 20 s
        # of grid), indexed directly
        g = self.r_grid
        g.window = max(g.window, g.nstep)
        g.at(0, np.array([0, g.nstep - 1]))
        if g.lo != 0 or len(g.values) != g.nstep:  # pragma: no cover - GridSignal changed
            raise RuntimeError("GridSignal did not compute the whole grid in one window")
        self.grid: np.ndarray = g.values  # (steps, 3): r(step h) in psi (rad)
        self.offsets = np.arange(self.preview + 1) * self.n
        bits = scn["plant"]["encoder_bits"]
        self.lsb = 2 * math.pi / 2**bits
        self.encoder_offset = float(scn["plant"]["encoder_offset"])
        self.lost_bound = LOST_TRACKING_REV * 2.0**bits * scale
        self.warn_every = max(1, int(round(1.0 / scn["controller"]["period"])))
        p = scn["plant"]
        self.payload_at = None if p["payload_attached"] else p["payload_start"]
        schedule = EventSchedule([scn], h)
        self.events = {s: [ev for ev, _ in group] for s, group in schedule.at.items()}
        self.event_steps = np.array(sorted(self.events), dtype=int)
        self.k = np.zeros(nsim, dtype=int)
        self.psi = np.zeros((nsim, len(plant.joints)))

    # --- resets -------------------------------------------------------------------------

    def reset(self, ids: np.ndarray, values: Sequence[Mapping[str, float]]) -> None:
        """Sub-environments ids at the start of an episode with their plant values."""
        ids = np.asarray(ids, dtype=int)
        self.sim.reset_ids(ids, self.arm_qpos0, values, self.payload_at)
        self.k[ids] = 0
        self.psi[ids] = self._encoders()[ids]

    def _encoders(self) -> np.ndarray:
        return quantise(
            self.plant.encoder_angles(self.sim) * self.scale, self.lsb, self.encoder_offset
        )

    # --- observations -------------------------------------------------------------------

    def reference(self, ids: np.ndarray) -> np.ndarray:
        """r(t_k + i dt), i = 0..preview, of sub-environments ids: (len(ids), 3, 1 + P)."""
        steps = self.k[ids][:, None] * self.n + self.offsets[None, :]
        return self.grid[steps].transpose(0, 2, 1)

    def time(self, ids: np.ndarray) -> np.ndarray:
        """t_k (s) of sub-environments ids, at most the duration."""
        return np.minimum(self.k[ids] * self.n * self.sim.timestep, self.duration)

    # --- stepping -----------------------------------------------------------------------

    def advance(self, profile: np.ndarray, live: np.ndarray) -> dict[str, np.ndarray]:
        """Apply the command profiles (nsim, n, 3) over each live sub-environment's current
        interval, events at their steps; the others are stepped with zeros and their
        figures are left out (they are reset next). Returns, for all sub-environments (only
        the live ones' are meaningful): "err_lsb" (nsim, 3) r(t_{k+1}) - psi in counts,
        "terminated" (diverged or tracking lost) and "truncated" (the duration reached)."""
        sim, n = self.sim, self.n
        nsim = self.nsim
        live = np.asarray(live, dtype=bool)
        every = bool(live.all())
        if not every:
            profile = np.where(live[:, None, None], profile, 0.0)
        step0 = self.k * n
        nk = np.minimum(n, self.total - step0)
        if not every:
            nk = np.where(live, nk, n)
        bounds = [0, n]
        if len(self.event_steps) or (nk < n).any():
            # cut the interval where a live sub-environment has an event, or where its last
            # interval ends early
            cuts = {0, n}
            rel = self.event_steps[None, :] - step0[:, None]  # (nsim, nevent)
            inside = (rel > 0) & (rel < nk[:, None]) & live[:, None]
            cuts.update(rel[inside].tolist())
            cuts.update(nk[live & (nk < n)].tolist())
            bounds = sorted(cuts)
        # Metrics._check: a non-finite reading or a MuJoCo error; a warning, checked every
        # simulated second; an error beyond the lost-tracking bound
        check_warn = (self.k % self.warn_every) == 0
        psi = np.full((nsim, len(self.plant.joints)), np.nan)
        errors = np.zeros(nsim, dtype=bool)
        warned = np.zeros(nsim, dtype=bool)
        taken = np.zeros(nsim, dtype=bool)
        for a, b in zip(bounds, bounds[1:], strict=False):
            if len(self.event_steps):
                self._apply_events(step0 + a, live & (a < nk))
            sim.rollout(profile if (a, b) == (0, n) else np.ascontiguousarray(profile[:, a:b]))
            ends = live & (nk == b) & ~taken
            if ends.any():  # the sample of each sub-environment whose interval ends here
                psi[ends] = self._encoders()[ends]
                if sim.errors:
                    errors[ends] = [int(i) in sim.errors for i in np.flatnonzero(ends)]
                if (ends & check_warn).any():
                    warned[ends] = sim.warnings()[ends] > 0
                taken |= ends
        step = step0 + nk
        ref = self.grid[np.minimum(step, len(self.grid) - 1)]
        if not every:
            ref = np.where(live[:, None], ref, np.nan)
        bad = ~np.isfinite(psi).all(axis=1) | errors | (warned & check_warn)
        with np.errstate(invalid="ignore"):
            counts = np.abs(ref - psi) / self.lsb
            lost = (counts > self.lost_bound).any(axis=1) & ~bad
        terminated = (bad | lost) & live
        self.psi[live] = psi[live]
        self.k[live] += 1
        truncated = live & ~terminated & (self.k >= self.nint)
        return {
            "err_lsb": (ref - psi) / self.lsb,
            "terminated": terminated,
            "truncated": truncated,
        }

    def _apply_events(self, steps: np.ndarray, mask: np.ndarray) -> None:
        """Events at physics step steps[i] of each masked sub-environment i."""
        if not len(self.event_steps) or not mask.any():
            return
        hit = mask & np.isin(steps, self.event_steps)
        for s in np.unique(steps[hit]).tolist():
            ids = np.flatnonzero(hit & (steps == s))
            for ev in self.events[s]:
                self.plant.events[ev["type"]].apply(self.sim, ev, ids)


def _cpus() -> int:
    import os

    return os.cpu_count() or 1
