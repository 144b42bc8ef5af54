"""The runner: wires scenario, simulator, controller, reference and log sinks together."""

from __future__ import annotations

import math
import os
import sys
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, Protocol, runtime_checkable

import numpy as np

import rimp_arm.reference as refmod
from rimp_arm.config.scenario import (
    DELETE,
    MIN_SAMPLES,
    Scenario,
    ScenarioError,
    load,
    read_text,
    resolve,
)
from rimp_arm.controllers import REGISTRY, Controller
from rimp_arm.model import JOINTS
from rimp_arm.plants import Plant, get_plant
from rimp_arm.sim import Simulator, steps_per_period


@runtime_checkable
class Sink(Protocol):
    """Receives the run as it happens (loggers implement this; the engine never imports
    them). Arrays passed in are reused by the engine: copy what you keep.

    A sink may also have a `fields` attribute: mjData fields it needs in `records` beyond
    the engine's (sim.RECORD: qpos and site_xpos), e.g. ("qvel", "act", "xpos",
    "xquat"); runs without such a sink record nothing extra. close() is called once
    whatever happens after start() (an exception, KeyboardInterrupt, divergence)."""

    def start(self, run: RunContext) -> None: ...

    def physics(
        self, step0: int, records: Mapping[str, np.ndarray], control: np.ndarray
    ) -> None: ...

    def sample(
        self,
        k: int,
        t: float,
        ref: np.ndarray,
        psi: np.ndarray,
        internals: Mapping[str, np.ndarray],
        profile: np.ndarray,
    ) -> None: ...

    def event(self, step: int, event: Mapping[str, Any]) -> None: ...

    def close(self) -> None: ...


class SinkBase:
    """A Sink that ignores everything: subclass it and override only the callbacks you
    need (a probe that watches physics records, a recorder of controls, ...)."""

    def start(self, run: RunContext) -> None:
        pass

    def physics(self, step0: int, records: Mapping[str, np.ndarray], control: np.ndarray) -> None:
        pass

    def sample(
        self,
        k: int,
        t: float,
        ref: np.ndarray,
        psi: np.ndarray,
        internals: Mapping[str, np.ndarray],
        profile: np.ndarray,
    ) -> None:
        pass

    def event(self, step: int, event: Mapping[str, Any]) -> None:
        pass

    def close(self) -> None:
        pass


@dataclass
class RunContext:
    """What sinks see at start: the scenario (of simulation 0; `scenarios` has one per
    simulation), the plant, model, simulator, controller, reference and encoder LSB (rad;
    `lsb_per_sim` per simulation)."""

    scenario: Scenario
    model: Any
    sim: Simulator
    controller: Controller
    reference: refmod.Reference
    lsb: float
    nstep_interval: int
    plant: Plant = None  # type: ignore[assignment]
    scenarios: list[Scenario] = field(default_factory=list)
    lsb_per_sim: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: psi per joint angle (3,): the gear ratio where the encoder is on a motor shaft
    psi_scale: np.ndarray = field(default_factory=lambda: np.ones(3))


@dataclass
class RunResult:
    """Metrics and the arrays at sampling instants (for notebooks).

    t: (K,) sampling instants t_k (s), k = 1..K; ref, psi: (nsim, K, 3) reference and
    encoder reading (rad of psi: the joint angle, or the motor-shaft angle where the plant's
    encoders are on the motors, `Plant.psi_scale`); err_lsb: (nsim, K, 3); internals:
    name -> (nsim, K, 3), the controller state used over the interval ending at t_k.
    metrics pools all simulations (metrics["pooled"] says so when nsim > 1); per_sim[i]
    are simulation i's own metrics, equal to a single run of that simulation's scenario.
    """

    metrics: dict[str, Any]
    t: np.ndarray
    ref: np.ndarray
    psi: np.ndarray
    err_lsb: np.ndarray
    internals: dict[str, np.ndarray] = field(default_factory=dict)
    #: computes simulation i's metrics (lazily: a big batch pays only when asked)
    per_sim_fn: Callable[[int], dict[str, Any]] | None = field(default=None, repr=False)
    _per_sim: list[dict[str, Any]] | None = field(default=None, repr=False)

    @property
    def per_sim(self) -> list[dict[str, Any]]:
        """Each simulation's metrics, as a single run of its scenario gives them."""
        if self._per_sim is None:
            n = self.psi.shape[0]
            fn = self.per_sim_fn
            self._per_sim = [self.metrics] if n == 1 and fn is None else [fn(i) for i in range(n)]
        return self._per_sim


def quantise(q: np.ndarray, lsb: float | np.ndarray) -> np.ndarray:
    """Encoder reading: the joint angle rounded to the nearest count (rad)."""
    return np.round(q / lsb) * lsb


#: references built in this process, by (reference table, geometry): a Reference does not
#: change once built, and repeated runs (reproduce, sweeps, benchmarks) reuse it
_REFERENCES: dict[tuple, refmod.Reference] = {}


def build_reference(scn: Scenario, geometry: refmod.ArmGeometry) -> refmod.Reference:
    r = scn["reference"]
    key = (
        repr(sorted(r.items())),
        *(
            tuple(np.atleast_1d(getattr(geometry, f)).tolist())
            for f in geometry.__dataclass_fields__
        ),
    )
    ref = _REFERENCES.get(key)
    if ref is not None:
        return ref
    try:
        ref = refmod.REFERENCE_TYPES[r["type"]].build(r, geometry)
    except (refmod.UnreachableError, ValueError) as exc:
        raise ScenarioError(f"{scn.path}: [reference]: {exc}") from None
    if len(_REFERENCES) >= 64:
        _REFERENCES.clear()
    _REFERENCES[key] = ref
    return ref


def make_controller(
    scn: Scenario, lsb: float, nominal: Mapping[str, Any] | None = None
) -> Controller:
    """The scenario's law; defaults that follow the plant (`Param.nominal`) take the selected
    plant's measured values (`Plant.nominal`, computed here when not given)."""
    c = scn["controller"]
    cls = REGISTRY[c["name"]]
    params = {k: v for k, v in c.items() if k not in ("name", "period")}
    if nominal is None and any(p.nominal for p in cls.params.values()):
        nominal = get_plant(scn["scenario"]["model"]).nominal(scn["plant"])
    return cls(c["period"], len(JOINTS), lsb, nominal=nominal, **params)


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


#: batches up to this size list each simulation's metrics in the metrics dict (the JSON);
#: RunResult.per_sim gives them for any size
PER_SIM_IN_METRICS = 256
#: samples a run keeps (simulations x sampling instants): about 100 MB per result array
MAX_SAMPLES = 4e6
#: tracking is lost (a flagged result, exit status 1) beyond this fraction of a revolution
#: of the encoder at a sampling instant
LOST_TRACKING_REV = 1 / 8


class Metrics:
    """Accumulates the run's figures per simulation; `result` gives one simulation's dict
    (or several pooled) in the layout of `rimp-arm run --metrics`."""

    def __init__(self, ctx: RunContext, total: int, nint: int, r_grid, tool_grid) -> None:
        nsim = ctx.sim.nsim
        self.ctx, self.total, self.r_grid, self.tool_grid = ctx, total, r_grid, tool_grid
        self.lsb = ctx.lsb_per_sim[:, None]
        self.scale = None if np.all(ctx.psi_scale == 1.0) else ctx.psi_scale
        self.tool_site = ctx.model.site("tool").id
        adr = ctx.sim.arm_qpos_adr
        contiguous = np.array_equal(adr, np.arange(adr[0], adr[0] + len(adr)))
        # a slice where the joints' qpos are contiguous: a view, not a gather
        self.qadr = slice(int(adr[0]), int(adr[0]) + len(adr)) if contiguous else adr
        self.t = np.empty(nint)
        self.ref = np.empty((nsim, nint, 3))
        self.psi = np.empty((nsim, nint, 3))
        self.internals: dict[str, np.ndarray] = {}
        self.tool_sq = np.zeros(nsim)
        self.cont_sq = np.zeros((nsim, 3))
        self.effort_sq = np.zeros((nsim, 3))
        self.saturated = np.zeros((nsim, 3))
        self.nphys = 0
        self.k = 0
        self.diverged = False
        # the 1 kHz figures are reduced a block of rows at a time, not per rollout (at a
        # 1 ms period a rollout is one row); the buffers hold up to `rows` rows
        rows = max(1, min(total, 1000))
        self._buf_q = np.empty((nsim, rows, 3))
        self._buf_tool = np.empty((nsim, rows, 3))
        self._buf_u = np.empty((nsim, rows, 3))
        self._fill, self._first = 0, 1
        # MuJoCo warnings are checked every simulated second and at the end (the batch stops
        # a simulation whose warnings rise, so nothing runs on; NaN: at every sample)
        self._warn_every = max(1, int(round(1.0 / ctx.controller.period)))

    def physics(self, step0: int, rec: Mapping[str, np.ndarray], u: np.ndarray) -> None:
        n, off = u.shape[1], 0
        while off < n:
            if self._fill == 0:
                self._first = step0 + off + 1  # records are the states after each step
            take = min(n - off, self._buf_q.shape[1] - self._fill)
            dst, src = slice(self._fill, self._fill + take), slice(off, off + take)
            q = rec["qpos"][:, src][:, :, self.qadr]
            self._buf_q[:, dst] = q if self.scale is None else q * self.scale
            self._buf_tool[:, dst] = rec["site_xpos"][:, src, self.tool_site]
            self._buf_u[:, dst] = u[:, src]
            self._fill += take
            off += take
            if self._fill == self._buf_q.shape[1]:
                self._reduce()

    def _reduce(self) -> None:
        n = self._fill
        if n == 0:
            return
        rows = slice(self._first, self._first + n)
        tool, q, u = self._buf_tool[:, :n], self._buf_q[:, :n], self._buf_u[:, :n]
        self.tool_sq += ((tool - self.tool_grid[rows]) ** 2).sum(axis=(1, 2))
        self.cont_sq += (((self.r_grid[rows] - q) / self.lsb[:, None]) ** 2).sum(axis=1)
        self.effort_sq += (u**2).sum(axis=1)
        self.saturated += (np.abs(u) >= 1.0).sum(axis=1)
        self.nphys += n
        self._fill = 0

    def sample(self, k: int, step: int, psi: np.ndarray, state: Mapping[str, np.ndarray]):
        """The sample at the end of interval k (t_{k+1}); False once a simulation diverged."""
        self.t[k] = step * self.ctx.sim.timestep
        self.ref[:, k] = self.r_grid[step]
        self.psi[:, k] = psi
        for name, v in state.items():
            self.internals.setdefault(name, np.empty_like(self.ref))[:, k] = v
        self.k = k + 1
        if not np.isfinite(psi).all() or (
            k % self._warn_every == 0 and self.ctx.sim.warnings().any()
        ):
            self.diverged = True
        return not self.diverged

    def result(self, wall: float) -> RunResult:
        self._reduce()
        if self.ctx.sim.warnings().any():
            self.diverged = True
        k = self.k
        t, ref, psi = self.t[:k], self.ref[:, :k], self.psi[:, :k]
        err = (ref - psi) / self.lsb[:, :, None]
        if not np.isfinite(err).all() or not np.isfinite(self.cont_sq).all():
            self.diverged = True
        internals = {name: v[:, :k] for name, v in self.internals.items()}
        nsim = ref.shape[0]
        pooled = self.metrics(np.arange(nsim), err, t, wall)

        def one(i: int) -> dict[str, Any]:
            return self.metrics(np.array([i]), err, t, wall)

        res = RunResult(pooled, t, ref, psi, err, internals, one if nsim > 1 else None)
        if nsim == 1:
            res._per_sim = [pooled]
        else:
            pooled["pooled"] = f"all {nsim} simulations pooled"
            if nsim <= PER_SIM_IN_METRICS:  # the JSON lists them; bigger batches: from Python
                pooled["pooled"] += "; per-simulation figures: per_sim"
                pooled["per_sim"] = res.per_sim
        return res

    def metrics(self, sel: np.ndarray, err: np.ndarray, t: np.ndarray, wall: float) -> dict:
        ctx, scn = self.ctx, self.ctx.scenarios[int(sel[0])]
        h, nsim = ctx.sim.timestep, ctx.sim.nsim
        err = err[sel]
        sim_time = self.nphys * h
        nrow = max(self.nphys * len(sel), 1)
        settle = scn["metrics"]["settle"]
        after = t > settle
        if after.sum() < MIN_SAMPLES:  # too few samples for a fraction to mean anything
            after = np.zeros_like(after)
        m: dict[str, Any] = {
            "scenario": scn.name,
            "scenario_file": scn.path,
            "controller": ctx.controller.name,
            "period_s": ctx.controller.period,
            "nsim": len(sel),
            "encoder_bits": scn["plant"]["encoder_bits"],
            "lsb_rad": float(ctx.lsb_per_sim[sel[0]]),
            "sim_time_s": sim_time,
            "wall_time_s": wall,
            # per simulation: the batch shares the wall clock
            "real_time_factor": sim_time / wall if wall > 0 else float("inf"),
            # all simulations of the batch together
            "sim_seconds_per_wall_second": sim_time * nsim / wall if wall > 0 else float("inf"),
            "diverged": bool(self.diverged),
            "lost_tracking": False,
            "problems": [],
            "mujoco_warnings": int(ctx.sim.warnings()[sel].sum()),
            "tool_path_rms_mm": float(1e3 * np.sqrt(self.tool_sq[sel].sum() / nrow)),
            "settle_s": settle,
            "window_s": scn["metrics"]["window"],
            "joints": {},
            "events": [],
        }
        for j, name in enumerate(JOINTS):
            e = err[:, :, j]
            ea = np.abs(e)
            m["joints"][name] = {
                "rms_error_lsb": float(np.sqrt((e**2).mean())) if e.size else float("nan"),
                "max_abs_error_lsb": float(ea.max()) if e.size else float("nan"),
                "within_1lsb": float((ea <= 1.0).mean()) if e.size else float("nan"),
                "rms_error_rad": float(np.sqrt((e**2).mean()) * m["lsb_rad"])
                if e.size
                else float("nan"),
                "within_1lsb_after_settle": float((ea[:, after] <= 1.0).mean())
                if after.any()
                else float("nan"),
                "max_abs_error_lsb_after_settle": float(ea[:, after].max())
                if after.any()
                else float("nan"),
                "rms_error_continuous_lsb": float(np.sqrt(self.cont_sq[sel, j].sum() / nrow)),
                "rms_current": float(np.sqrt(self.effort_sq[sel, j].sum() / nrow)),
                "saturation_fraction": float(self.saturated[sel, j].sum() / nrow),
            }
        # 1/8 of a revolution of the joint: of the encoder, times the gear ratio if on a motor
        bound = LOST_TRACKING_REV * 2 ** scn["plant"]["encoder_bits"] * ctx.psi_scale
        worst = np.abs(err).max(axis=(0, 1)) if err.size and np.isfinite(err).all() else None
        if worst is not None and np.any(worst > bound):
            j = int(np.argmax(worst / bound))
            m["lost_tracking"] = True
            m["problems"].append(
                f"tracking lost: an error of {worst[j]:.0f} encoder counts at a sampling instant "
                f"({JOINTS[j]}; bound: 1/{round(1 / LOST_TRACKING_REV)} joint revolution, "
                f"{bound[j]:g} counts)"
            )
        if m["diverged"]:
            m["problems"].append(
                "diverged: the simulation became unstable (NaN or a MuJoCo warning) at "
                f"t = {self.t[max(self.k - 1, 0)]:g} s"
            )
        mine = set(sel.tolist())
        m["problems"] += [text for i, text in ctx.sim.problems if i in mine]
        window = scn["metrics"]["window"]
        for e, ev in enumerate(scn["events"]):
            # each simulation's window around its own event time (they may differ)
            before, aft, times, scales = [], [], [], []
            for row, i in enumerate(sel):
                ev_i = ctx.scenarios[int(i)]["events"][e]
                t_e = ev_i["t"]
                times.append(t_e)
                scales.append(ev_i["scale"])
                before.append(err[row, (t > t_e - window) & (t <= t_e)])
                aft.append(err[row, (t > t_e) & (t <= t_e + window)])
            m["events"].append(
                {
                    "t": ev["t"] if len(set(times)) == 1 else times,
                    "type": ev["type"],
                    "scale": ev["scale"] if len(set(scales)) == 1 else scales,
                    "before": _window_stats(np.concatenate(before)[None]),
                    "after": _window_stats(np.concatenate(aft)[None]),
                }
            )
        return m


def _window_stats(err: np.ndarray) -> dict[str, Any]:
    """err: (nsim, n, 3) in LSB -> per-joint figures."""
    if err.shape[1] == 0:
        return {"n": 0}
    a = np.abs(err)
    return {
        "n": int(err.shape[1]),
        "within_1lsb": [float(x) for x in (a <= 1.0).mean(axis=(0, 1))],
        "max_abs_error_lsb": [float(x) for x in a.max(axis=(0, 1))],
        "rms_error_lsb": [float(x) for x in np.sqrt((err**2).mean(axis=(0, 1)))],
    }


def _controller_bank(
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


def setup(
    scenarios: Sequence[Scenario],
    sinks: Sequence[Sink] = (),
    nthread: int | None = None,
    wrap_controller: Callable[[Controller], Controller] | None = None,
    preview: int | None = None,
) -> tuple[RunContext, np.ndarray, np.ndarray, EventSchedule, int]:
    """Plant, model, batch, reference, controllers and the event schedule for a run of
    one scenario per simulation; returns (context, r on the physics grid, the tool
    reference on it, schedule, total physics steps). preview: reference samples beyond
    r(t_k) to provide (default the controller's)."""
    scn = scenarios[0]
    nsample = len(scenarios) * scn["scenario"]["duration"] / scn["controller"]["period"]
    if nsample > MAX_SAMPLES:
        raise ScenarioError(
            f"{scn.path}: {len(scenarios)} simulation(s) x "
            f"{nsample / len(scenarios):.0f} sampling instants: the results keep every "
            f"sample; allowed: at most {MAX_SAMPLES:.0e} in all (a longer [controller].period, "
            "a shorter [scenario].duration or fewer simulations)"
        )
    plant = get_plant(scn["scenario"]["model"])
    try:
        model = plant.load_model(scn["plant"])
    except ValueError as exc:  # a [plant] value the model cannot take
        raise ScenarioError(f"{scn.path}: [plant]: {exc}") from None
    nsim = len(scenarios)
    if nthread is None:
        nthread = max(1, min(nsim, os.cpu_count() or 1))
    sim = Simulator(model, nsim=nsim, nthread=nthread, command_scale=plant.command_scale(model))
    extra = [f for s in sinks for f in getattr(s, "fields", ())]
    if extra:
        sim.record_also(extra)
    reference = build_reference(scn, refmod.ArmGeometry.from_model(model))
    lsb = np.array([2 * math.pi / 2 ** s["plant"]["encoder_bits"] for s in scenarios])
    ctrl = _controller_bank(scenarios, lsb, wrap_controller, plant.nominal(scn["plant"]))
    h = sim.timestep
    n = steps_per_period(scn["controller"]["period"], h, "[controller].period")
    total = int(round(scn["scenario"]["duration"] / h))
    # r(t) and the tool reference on the whole physics grid, once: the loop only indexes
    npre = ctrl.preview if preview is None else preview
    scale = plant.psi_scale(model)

    def r_psi(t: np.ndarray) -> np.ndarray:  # the reference in psi (rad)
        return reference(t) * scale

    r_grid = GridSignal(r_psi if np.any(scale != 1.0) else reference, h, total + (npre + 1) * n + 1)
    tool_grid = GridSignal(reference.tool, h, total + 1)
    values = {}
    for key in plant.per_sim_params:
        v = [s["plant"][key] for s in scenarios]
        if any(x != v[0] for x in v):
            values[key] = np.array(v, dtype=float)
    p = scn["plant"]
    if not p["payload_attached"]:
        _check_first_pickup(scn, model, reference)
    plant.reset(
        sim, r_grid[0] / scale, values, None if p["payload_attached"] else p["payload_start"]
    )
    ctrl.reset(nsim)
    if ctrl.needs_model:  # a centralised baseline: the engine lends it the arm's dynamics
        from rimp_arm.dynamics import ArmDynamics

        ctrl.attach(ArmDynamics(model, plant))
    ctx = RunContext(
        scn, model, sim, ctrl, reference, float(lsb[0]), n, plant, list(scenarios), lsb, scale
    )
    return ctx, r_grid, tool_grid, EventSchedule(scenarios, h), total


class Episode:
    """One run, one controller interval at a time: `run_scenario` steps it with the
    scenario's law, `rimp_arm.env.Environment` with a policy's actions. Between intervals,
    `psi` is the encoder reading at the current sampling instant and `reference()` the
    reference samples a law may use."""

    def __init__(
        self,
        scenarios: Sequence[Scenario],
        sinks: Sequence[Sink] = (),
        nthread: int | None = None,
        wrap_controller: Callable[[Controller], Controller] | None = None,
        preview: int | None = None,
    ) -> None:
        self.wall0 = time.perf_counter()
        self.ctx, self.r_grid, tool_grid, self.schedule, self.total = setup(
            scenarios, sinks, nthread, wrap_controller, preview
        )
        ctx = self.ctx
        self.sim, self.n = ctx.sim, ctx.nstep_interval
        self.nint = math.ceil(self.total / self.n)
        npre = ctx.controller.preview if preview is None else preview
        self.offsets = np.arange(npre + 1) * self.n
        self.lsb = ctx.lsb_per_sim[:, None]
        self.acc = Metrics(ctx, self.total, self.nint, self.r_grid, tool_grid)
        self.sinks, self.started = sinks, []
        self.k = 0
        #: run_scenario's result after a KeyboardInterrupt with keep_partial
        self.interrupted_result: RunResult | None = None
        self.scale = self.acc.scale  # None where psi is the joint angle itself
        self.psi = self._read_encoders()
        self.ok = True
        # physics steps per rollout call: ~0.2 s of work per call whatever nsim (about
        # 10 us per simulation-step on one thread), so that Ctrl-C is seen within 1 s
        threads = max(1, min(self.sim.nsim, os.cpu_count() or 1))
        self.max_steps = max(1, int(0.2 / (10e-6 * self.sim.nsim / threads)))

    @property
    def done(self) -> bool:
        return self.k >= self.nint or not self.ok

    @property
    def time(self) -> float:
        """The current sampling instant t_k (s)."""
        return self.k * self.n * self.sim.timestep

    def start(self) -> None:
        for s in self.sinks:
            s.start(self.ctx)
            self.started.append(s)

    def _read_encoders(self) -> np.ndarray:
        q = self.sim.arm_qpos()
        return quantise(q if self.scale is None else q * self.scale, self.lsb)

    def velocity(self) -> np.ndarray:
        """Tachometer reading dpsi/dt at the current sampling instant (rad/s), (nsim, 3)."""
        v = self.sim.arm_qvel()
        return v if self.scale is None else v * self.scale

    def reference(self) -> np.ndarray:
        """r(t_k + i dt), i = 0..preview: (nsim, 3, 1 + preview) (rad)."""
        r = self.r_grid.at(self.k * self.n, self.offsets).T[None]  # one for every simulation
        return np.broadcast_to(r, (self.sim.nsim, *r.shape[1:])) if self.sim.nsim > 1 else r

    def advance(self, profile: np.ndarray, state: Mapping[str, np.ndarray], r=None) -> bool:
        """Apply the valve-current profile (nsim, nstep, nu) over interval k, with events
        at their steps; then sample t_{k+1}. False once a simulation diverged."""
        sim, n, k, sinks = self.sim, self.n, self.k, self.sinks
        step0 = k * n
        nk = min(n, self.total - step0)
        r = self.reference() if r is None else r
        for s in sinks:
            s.sample(k, step0 * sim.timestep, r[..., 0], self.psi, state, profile)
        for a, b in self._chunked(self.schedule.pieces(step0, nk)):
            _events(self.ctx.plant, sim, self.schedule, step0 + a, sinks)
            u = profile[:, a:b] if (a, b) != (0, n) else profile
            rec = sim.rollout(np.ascontiguousarray(u))
            for s in sinks:
                s.physics(step0 + a, rec, u)
            self.acc.physics(step0 + a, rec, u)
        if step0 + nk == self.total:  # an event at the very end of the run
            _events(self.ctx.plant, sim, self.schedule, self.total, sinks, notify=False)
        self.psi = self._read_encoders()  # t_{k+1}: this sample, the next's input
        self.ok = self.acc.sample(k, step0 + nk, self.psi, state)
        self.k = k + 1
        return self.ok

    def _chunked(self, pieces: list[tuple[int, int]]) -> list[tuple[int, int]]:
        """Pieces of at most `max_steps` steps: a KeyboardInterrupt is seen between rollout
        calls, so a big batch must not step a whole interval in one call (Ctrl-C within 1 s)."""
        if self.max_steps >= self.n:
            return pieces
        out = []
        for a, b in pieces:
            out += [(c, min(c + self.max_steps, b)) for c in range(a, b, self.max_steps)]
        return out

    def abort(self) -> None:
        _close_sinks(self.started, keep_going=True)

    def finish(self, raise_sink_errors: bool = True) -> RunResult:
        """Close the sinks and compute the metrics. A sink that fails to close is raised
        (after every sink was closed), or with raise_sink_errors=False noted in the
        metrics' `problems` so that the result is not lost."""
        errors = _close_sinks(self.started, collect=not raise_sink_errors)
        result = self.acc.result(time.perf_counter() - self.wall0)
        for sink, exc in errors:
            note = f"output {type(sink).__name__} failed: {exc}"
            result.metrics["problems"].append(note)
            for m in result.metrics.get("per_sim", ()):
                m["problems"].append(note)
        return result

    def interrupted(self) -> RunResult:
        """After KeyboardInterrupt: sinks finished, the metrics of the part that ran."""
        self.abort()
        result = self.acc.result(time.perf_counter() - self.wall0)
        for m in (result.metrics, *result.metrics.get("per_sim", ())):
            m["interrupted"] = True
        return result


def _check_first_pickup(scn: Scenario, model: Any, reference: refmod.Reference) -> None:
    """A pick-up of a payload resting at payload_start must find it at the grip point of the
    reference pose (within GRIP_DISTANCE_M), else the scenario asks for a grip in the air."""
    import mujoco

    from rimp_arm.model import payload_offset
    from rimp_arm.sim import GRIP_DISTANCE_M

    for i, ev in enumerate(scn["events"]):
        if ev["type"] == "payload_drop":
            return  # the payload was on the flange again before: nothing to predict
        if ev["type"] != "payload_pickup":
            continue
        d = mujoco.MjData(model)
        q = reference(np.array([ev["t"]]))[0]
        for name, v in zip(JOINTS, q, strict=True):
            d.joint(name).qpos = v
        mujoco.mj_kinematics(model, d)
        fore = d.body("forearm")
        grip = fore.xpos + fore.xmat.reshape(3, 3) @ payload_offset(model)
        dist = float(np.linalg.norm(grip - np.asarray(scn["plant"]["payload_start"])))
        if dist > GRIP_DISTANCE_M:
            raise ScenarioError(
                f"{scn.path}: events.{i}: the payload_pickup at t = {ev['t']:g} s finds the "
                f"payload {dist:.3f} m from the grip point of the reference pose; allowed: "
                f"within {GRIP_DISTANCE_M:g} m (move [plant].payload_start or the path)"
            )
        return


def run_scenario(
    scn: Scenario | Sequence[Scenario],
    sinks: Sequence[Sink] = (),
    progress: Callable[[float], None] | None = None,
    nthread: int | None = None,
    wrap_controller: Callable[[Controller], Controller] | None = None,
    *,
    keep_partial: bool = False,
) -> RunResult:
    """Run a validated scenario (nsim copies of it), or one scenario per simulation of a
    batch (`load_batch`); returns metrics and sampling-instant arrays.

    wrap_controller: replaces each controller by wrap_controller(controller) (e.g. to
    superimpose an identification excitation). nthread: Batch threads; default one per
    simulation up to the CPU count (results are bit-identical at any count).
    keep_partial: on KeyboardInterrupt return the part that ran (metrics["interrupted"]),
    and note a failing output in metrics["problems"] instead of raising (the CLI)."""
    if isinstance(scn, Scenario):
        scn = [scn] * scn["scenario"]["nsim"]
    groups = model_groups(scn)
    if len(groups) > 1:
        if sinks:
            raise ScenarioError(
                f"{scn[0].path}: outputs (logs, plots) need one model for all simulations; "
                f"these run on {len(groups)} (the sizing keys differ): run them one at a time"
            )
        parts, done = [], 0
        for ids in groups:
            part = None
            if progress is not None:
                share, before = len(ids) / len(scn), done / len(scn)
                part = lambda f, b=before, w=share: progress(b + w * f)  # noqa: E731
            ep = _run_episode([scn[i] for i in ids], (), part, nthread, wrap_controller)
            done += len(ids)
            parts.append((ids, ep.acc, ep.finish()))
        return _merge_groups(parts, len(scn))
    ep = _run_episode(scn, sinks, progress, nthread, wrap_controller, keep_partial)
    if ep.interrupted_result is not None:
        return ep.interrupted_result
    return ep.finish(raise_sink_errors=not keep_partial)


def model_groups(scenarios: Sequence[Scenario]) -> list[np.ndarray]:
    """The simulations (indices) that share one compiled model: equal values of the plant's
    `model_params` (the sizing keys), in order of first appearance."""
    keys: dict[str, list[int]] = {}
    for i, scn in enumerate(scenarios):
        plant = get_plant(scn["scenario"]["model"])
        key = repr([scn["scenario"]["model"], *(scn["plant"].get(k) for k in plant.model_params)])
        keys.setdefault(key, []).append(i)
    return [np.array(ids) for ids in keys.values()]


def _merge_groups(parts: list[tuple[np.ndarray, Metrics, RunResult]], nsim: int) -> RunResult:
    """One RunResult from runs of the groups of `model_groups`, in the simulations' order:
    per_sim[i] is the group's own (a single run's figures), the pooled metrics are those of
    one batch holding them all (the groups' accumulators joined). A group that diverged
    early has fewer samples: its missing ones are NaN."""
    order = np.argsort(np.concatenate([ids for ids, _, _ in parts]), kind="stable")
    accs = [acc for _, acc, _ in parts]
    k = max(acc.k for acc in accs)
    longest = max(accs, key=lambda a: a.k)

    def join(get) -> np.ndarray:
        out = []
        for acc in accs:
            x = get(acc)[:, : acc.k]
            pad = np.full((x.shape[0], k - acc.k, *x.shape[2:]), np.nan)
            out.append(np.concatenate([x, pad], axis=1))
        return np.concatenate(out)[order]

    merged = object.__new__(Metrics)
    merged.__dict__.update(longest.__dict__)
    first = accs[0].ctx
    warnings = np.concatenate([acc.ctx.sim.warnings() for acc in accs])[order]
    problems = [(int(ids[i]), text) for ids, acc, _ in parts for i, text in acc.ctx.sim.problems]
    sim = SimpleNamespace(
        timestep=first.sim.timestep, nsim=nsim, warnings=lambda: warnings, problems=problems
    )
    scenarios = [None] * nsim
    for ids, acc, _ in parts:
        for j, i in enumerate(ids):
            scenarios[int(i)] = acc.ctx.scenarios[j]
    merged.ctx = SimpleNamespace(
        controller=first.controller,
        sim=sim,
        scenarios=scenarios,
        lsb_per_sim=np.concatenate([acc.ctx.lsb_per_sim for acc in accs])[order],
        psi_scale=first.psi_scale,
    )
    merged.lsb = merged.ctx.lsb_per_sim[:, None]
    merged.t, merged.k = longest.t, k
    merged.ref, merged.psi = join(lambda a: a.ref), join(lambda a: a.psi)
    merged.internals = {name: join(lambda a, n=name: a.internals[n]) for name in longest.internals}
    for name in ("tool_sq", "cont_sq", "effort_sq", "saturated"):
        setattr(merged, name, np.concatenate([getattr(acc, name) for acc in accs])[order])
    merged.nphys = max(acc.nphys for acc in accs)
    merged.diverged = any(acc.diverged for acc in accs)
    merged._fill = 0
    wall = sum(r.metrics["wall_time_s"] for _, _, r in parts)
    res = merged.result(wall)
    per_sim: list[dict[str, Any]] = [{}] * nsim
    for ids, _, r in parts:
        for j, i in enumerate(ids):
            per_sim[int(i)] = r.per_sim[j]
    res._per_sim = per_sim
    res.metrics["models"] = len(parts)
    if "per_sim" in res.metrics:
        res.metrics["per_sim"] = per_sim
    return res


def _run_episode(
    scn: Sequence[Scenario],
    sinks: Sequence[Sink],
    progress: Callable[[float], None] | None,
    nthread: int | None,
    wrap_controller: Callable[[Controller], Controller] | None,
    keep_partial: bool = False,
) -> Episode:
    """Step an Episode of one model to its end (sinks aborted on an error)."""
    ep = Episode(scn, sinks, nthread, wrap_controller)
    ctrl = ep.ctx.controller
    try:
        ep.start()
        while not ep.done:
            r = ep.reference()
            if ctrl.uses_velocity:
                ctrl.observe(ep.velocity())
            profile = ctrl.step(ep.psi, r, ep.n)
            ep.advance(profile, ctrl.state(), r)
            if progress is not None:
                progress(min(ep.k * ep.n, ep.total) / ep.total)
    except KeyboardInterrupt:
        if keep_partial:
            ep.interrupted_result = ep.interrupted()
            return ep
        ep.abort()
        raise
    except BaseException:  # files are finished, then it goes on
        ep.abort()
        raise
    return ep


def _events(plant: Plant, sim: Simulator, schedule: EventSchedule, step: int, sinks, notify=True):
    for ev, ids in schedule.at.get(step, ()):
        plant.events[ev["type"]].apply(sim, ev, ids)
        if notify:
            for s in sinks:
                s.event(step, ev)


def _close_sinks(
    sinks: Sequence[Sink], keep_going: bool = False, collect: bool = False
) -> list[tuple[Sink, Exception]]:
    """Close every sink even if one fails; the first failure is raised afterwards, or
    only reported when another exception is already on its way (keep_going), or
    returned as (sink, error) pairs (collect)."""
    first: BaseException | None = None
    failed: list[tuple[Sink, Exception]] = []
    for s in sinks:
        try:
            s.close()
        except Exception as exc:
            if keep_going:
                print(f"rimp-arm: closing {type(s).__name__} failed: {exc!r}", file=sys.stderr)
            elif collect:
                failed.append((s, exc))
            elif first is None:
                first = exc
        except BaseException as exc:  # KeyboardInterrupt while finishing: finish the rest
            if keep_going:
                print(f"rimp-arm: closing {type(s).__name__} interrupted: {exc!r}", file=sys.stderr)
            elif first is None:
                first = exc
    if first is not None:
        raise first
    return failed


def run(
    scenario: str,
    *,
    controller: str | None = None,
    sinks: Sequence[Sink] = (),
    per_sim: Mapping[str, Sequence[Any]] | None = None,
    **overrides: Any,
) -> RunResult:
    """Python API: run a bundled scenario (name) or file, with overrides given as
    section__key=value (e.g. controller__gamma=0.1) or {"section.key": value} via
    `overrides`. per_sim: {"plant.payload_mass": [10, 50, 100], ...}, keys as for --set,
    one value per simulation: one batch whose simulation i runs the scenario with the i-th
    values (see `load_batch`); sizing keys (e.g. "plant.area_scale") give each value its own
    batch, run one after the other. Returns metrics and recorded arrays."""
    flat = flatten_overrides(overrides)
    if per_sim:
        return run_scenario(load_batch(scenario, flat, controller, per_sim), sinks)
    return run_scenario(load_for_run(scenario, flat, controller), sinks)


def flatten_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword overrides section__key=value (and a dict under `overrides`) as --set keys."""
    flat: dict[str, Any] = {}
    for key, value in overrides.items():
        if key == "overrides":
            flat.update(value)
        else:
            flat[key.replace("__", ".", 1)] = value
    return flat


def per_sim_keys(scn: Scenario) -> list[str]:
    """The --set keys that may differ between the simulations of one batch."""
    keys = [f"plant.{k}" for k in get_plant(scn["scenario"]["model"]).per_sim_params]
    keys.append("plant.encoder_bits")
    keys += [f"controller.{k}" for k in REGISTRY[scn["controller"]["name"]].params]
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
    lengths = {len(v) for v in per_sim.values()}
    if len(lengths) != 1 or 0 in lengths:
        raise ScenarioError(f"{scenario}: per_sim: every list needs the same length >= 1")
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
        if controller not in REGISTRY:
            raise ScenarioError(
                f"--controller {controller}: unknown controller; allowed: " + ", ".join(REGISTRY)
            )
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


def format_table(m: Mapping[str, Any]) -> str:
    """The metrics as a plain-text table."""
    lines = [
        (f"{m['pooled']}\n" if "pooled" in m else "")
        + f"scenario {m['scenario']}  controller {m['controller']}  "
        f"dt {m['period_s'] * 1e3:g} ms  encoder {m['encoder_bits']} bit "
        f"(1 LSB = {m['lsb_rad'] * 1e3:.3f} mrad)",
        f"{'joint':9s} {'within 1 LSB':>12s} {'after settle':>12s} {'max |e| LSB':>11s} "
        f"{'RMS LSB':>8s} {'RMS mrad':>8s} {'RMS cont.':>9s}",
    ]

    def pct(x: float) -> str:
        return f"{100 * x:11.1f}%" if x == x else f"{'n/a':>12s}"  # NaN: too few samples

    for name, j in m["joints"].items():
        lines.append(
            f"{name:9s} {pct(j['within_1lsb'])} "
            f"{pct(j['within_1lsb_after_settle'])} "
            f"{j['max_abs_error_lsb']:11.2f} {j['rms_error_lsb']:8.2f} "
            f"{j['rms_error_rad'] * 1e3:8.3f} {j['rms_error_continuous_lsb']:9.2f}"
        )
    for ev in m["events"]:
        scale = ev["scale"] if isinstance(ev["scale"], list) else [ev["scale"]]
        label = ev["type"] + (
            " x" + "/".join(f"{x:g}" for x in scale) if scale[0] is not None else ""
        )
        for when in ("before", "after"):
            w = ev[when]
            if not w.get("n"):
                continue
            within = "/".join(f"{100 * x:.0f}%" for x in w["within_1lsb"])
            mx = "/".join(f"{x:.1f}" for x in w["max_abs_error_lsb"])
            at = ev["t"] if isinstance(ev["t"], list) else [ev["t"]]
            lines.append(
                f"  event {label} at {'/'.join(f'{x:g}' for x in at)} s, {when:6s}: "
                f"within 1 LSB {within}, "
                f"max |e| {mx} LSB"
            )
    lines.append(
        f"tool path RMS {m['tool_path_rms_mm']:.2f} mm   sim {m['sim_time_s']:.2f} s in "
        f"{m['wall_time_s']:.2f} s wall (x{m['real_time_factor']:.1f} real time"
        + (
            f" per simulation, {m['sim_seconds_per_wall_second']:.1f} sim s / wall s in all"
            if m["nsim"] > 1
            else ""
        )
        + ")   "
        f"diverged {'YES' if m['diverged'] else 'no'}"
    )
    if any(
        j["within_1lsb_after_settle"] != j["within_1lsb_after_settle"] for j in m["joints"].values()
    ):
        lines.append(
            f"  (n/a after settle: fewer than {MIN_SAMPLES} samples after [metrics].settle)"
        )
    lines += [f"PROBLEM: {p}" for p in m.get("problems", [])]
    return "\n".join(lines)
