"""What a run gives: the context sinks see (RunContext), the result (RunResult), the
metrics accumulator (Metrics) and the text table of the metrics."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import rimp_arm.reference as refmod
from rimp_arm.config.scenario import (
    MIN_SAMPLES,
    Scenario,
)
from rimp_arm.controllers import Controller
from rimp_arm.model import JOINTS
from rimp_arm.plants import Plant
from rimp_arm.sim import Simulator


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
