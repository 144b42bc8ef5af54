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
    #: the encoders' phase per simulation (counts, `[plant] encoder_offset`)
    offset_per_sim: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: psi per joint angle (njoint,): the gear ratio where the encoder is on a motor shaft
    psi_scale: np.ndarray = field(default_factory=lambda: np.ones(3))


@dataclass
class RunResult:
    """Metrics and the arrays at sampling instants (for notebooks).

    t: (K,) sampling instants t_k (s), k = 1..K; ref, psi: (nsim, K, njoint) reference and
    encoder reading (rad of psi: the joint angle, or the motor-shaft angle where the plant's
    encoders are on the motors, `Plant.psi_scale`); err_lsb: (nsim, K, njoint); internals:
    name -> (nsim, K, njoint), the controller state used over the interval ending at t_k.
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

    def sim(self, i: int) -> RunResult:
        """Simulation i alone: its arrays (nsim axis of length 1) and its own metrics."""
        one = slice(i, i + 1)
        return RunResult(
            self.per_sim[i], self.t, self.ref[one], self.psi[one], self.err_lsb[one],
            {k: v[one] for k, v in self.internals.items()},
        )  # fmt: skip


def quantise(
    q: np.ndarray, lsb: float | np.ndarray, offset: float | np.ndarray = 0.0
) -> np.ndarray:
    """Encoder reading: the joint angle rounded to the nearest count (rad); offset (counts,
    in [0, 1)) is where the joint's zero falls between two counts, `[plant] encoder_offset`."""
    if np.all(np.asarray(offset) == 0.0):  # the zero on a count: the reading as it always was
        return np.round(q / lsb) * lsb
    return (np.round(q / lsb + offset) - offset) * lsb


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
        self.joints = ctx.sim.joints
        adr = ctx.sim.arm_qpos_adr
        contiguous = np.array_equal(adr, np.arange(adr[0], adr[0] + len(adr)))
        # a slice where the joints' qpos are contiguous: a view, not a gather
        self.qadr = slice(int(adr[0]), int(adr[0]) + len(adr)) if contiguous else adr
        self.t = np.empty(nint)
        nj = len(self.joints)
        self.ref = np.empty((nsim, nint, nj))
        self.psi = np.empty((nsim, nint, nj))
        self.internals: dict[str, np.ndarray] = {}
        self.tool_sq = np.zeros(nsim)
        self.cont_sq = np.zeros((nsim, nj))
        self.effort_sq = np.zeros((nsim, nj))
        self.saturated = np.zeros((nsim, nj))
        self.nphys = 0
        self.k = 0
        # each simulation runs until it fails (NaN, a MuJoCo warning or error, lost tracking),
        # then is frozen out of the figures: its first `valid_k` samples and `nphys_sim`
        # physics steps are its own; the others run on, as in a batch without it
        self.alive = np.ones(nsim, dtype=bool)
        self.valid_k = np.zeros(nsim, dtype=int)
        self.nphys_sim = np.zeros(nsim, dtype=int)
        #: simulation -> (t of the sample that found it, "diverged" | "lost_tracking", why)
        self.failure: dict[int, tuple[float, str, str]] = {}
        bits = np.array([s["plant"]["encoder_bits"] for s in ctx.scenarios], dtype=float)
        #: encoder counts of 1/8 joint revolution, (nsim, 3): beyond it tracking is lost
        self.lost_bound = LOST_TRACKING_REV * 2.0 ** bits[:, None] * ctx.psi_scale
        # the 1 kHz figures are reduced a block of rows at a time, not per rollout (at a
        # 1 ms period a rollout is one row); the buffers hold up to `rows` rows
        rows = max(1, min(total, 1000))
        self._buf_q = np.empty((nsim, rows, nj))
        self._buf_tool = np.empty((nsim, rows, 3))  # m, world
        self._buf_u = np.empty((nsim, rows, nj))
        self._fill, self._first = 0, 1
        self._prev_step = 0  # the physics step of the last sample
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
        # a failed simulation's rows since the last block are dropped (x + 0 is x exactly,
        # so the others' sums are those of a batch without it)
        a1, a2 = self.alive, self.alive[:, None]
        self.tool_sq += np.where(a1, ((tool - self.tool_grid[rows]) ** 2).sum(axis=(1, 2)), 0.0)
        self.cont_sq += np.where(
            a2, (((self.r_grid[rows] - q) / self.lsb[:, None]) ** 2).sum(axis=1), 0.0
        )
        self.effort_sq += np.where(a2, (u**2).sum(axis=1), 0.0)
        self.saturated += np.where(a2, (np.abs(u) >= 1.0).sum(axis=1), 0.0)
        self.nphys += n
        self.nphys_sim[a1] += n
        self._fill = 0

    def sample(self, k: int, step: int, psi: np.ndarray, state: Mapping[str, np.ndarray]):
        """The sample at the end of interval k (t_{k+1}); False once every simulation has
        failed (a failed one is frozen out of the figures; the others run on)."""
        self.t[k] = step * self.ctx.sim.timestep
        self.ref[:, k] = self.r_grid[step]
        self.psi[:, k] = psi
        internals = self.internals
        for name, v in state.items():
            store = internals.get(name)
            if store is None:  # made once (setdefault would allocate it at every sample)
                store = internals[name] = np.empty_like(self.ref)
            store[:, k] = v
        self.k = k + 1
        self._check(k, check_warnings=k % self._warn_every == 0, step=step)
        self.valid_k[self.alive] = k + 1
        self._prev_step = step
        return bool(self.alive.any())

    def _flush_failed(self, i: int, nrow: int) -> None:
        """Add simulation i's first nrow buffered rows (those it owns before it failed) to
        its own sums now: the block reduce leaves a failed simulation out, and the others'
        sums stay as in a batch without it."""
        if nrow <= 0:
            return
        rows = slice(self._first, self._first + nrow)
        tool, q, u = self._buf_tool[i, :nrow], self._buf_q[i, :nrow], self._buf_u[i, :nrow]
        self.tool_sq[i] += ((tool - self.tool_grid[rows]) ** 2).sum()
        self.cont_sq[i] += (((self.r_grid[rows] - q) / self.lsb[i]) ** 2).sum(axis=0)
        self.effort_sq[i] += (u**2).sum(axis=0)
        self.saturated[i] += (np.abs(u) >= 1.0).sum(axis=0)
        self.nphys_sim[i] += nrow

    def _check(self, k: int, check_warnings: bool, step: int) -> None:
        """Find the simulations that failed by sample k: a non-finite reading or a MuJoCo
        error (the sample is not theirs), a MuJoCo warning (checked every second and at
        the end), or an error beyond 1/8 joint revolution (tracking lost; the sample is)."""
        sim, t = self.ctx.sim, self.t[k]
        psi = self.psi[:, k]
        # the common case first: no error, no warning check due, every reading within the
        # bound (a NaN or inf compares False, and goes the whole way below)
        if not sim.errors and not check_warnings:
            if (np.abs(self.ref[:, k] - psi) / self.lsb <= self.lost_bound).all():
                return
        bad = ~np.isfinite(psi).all(axis=1)
        why = {int(i): "a non-finite encoder reading" for i in np.flatnonzero(bad)}
        for i, msg in sim.errors.items():
            bad[i] = True
            why.setdefault(i, f"a MuJoCo error ({msg})")
        if check_warnings:
            warned = sim.warnings() > 0
            for i in np.flatnonzero(warned & ~bad):
                why[int(i)] = "a MuJoCo warning"
            bad |= warned
        with np.errstate(invalid="ignore"):
            counts = np.abs(self.ref[:, k] - psi) / self.lsb
            lost = (counts > self.lost_bound).any(axis=1) & ~bad
        for i in np.flatnonzero((bad | lost) & self.alive):
            i = int(i)
            if bad[i]:
                self.failure[i] = (t, "diverged", why[i])
                self.valid_k[i] = k  # sample k is not its own, nor its interval's rows
                self._flush_failed(i, self._fill - (step - self._prev_step))
            else:
                j = int(np.argmax(counts[i] / self.lost_bound[i]))
                self.failure[i] = (
                    t,
                    "lost_tracking",
                    f"an error of {counts[i, j]:.0f} encoder counts ({self.joints[j]}; bound: "
                    f"1/{round(1 / LOST_TRACKING_REV)} joint revolution, "
                    f"{self.lost_bound[i, j]:g} counts)",
                )
                self.valid_k[i] = k + 1
                self._flush_failed(i, self._fill)
            self.alive[i] = False

    def result(self, wall: float) -> RunResult:
        self._reduce()
        if self.k:
            self._check(self.k - 1, check_warnings=True, step=self._prev_step)  # a warning late
            self.valid_k[self.alive] = self.k
        k = self.k
        t, ref, psi = self.t[:k], self.ref[:, :k], self.psi[:, :k]
        err = (ref - psi) / self.lsb[:, :, None]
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
        # a failed simulation's samples after its failure are not its own: NaN, left out
        vk = self.valid_k[sel]
        whole = bool(np.all(vk >= err.shape[1]))
        if not whole:
            err = err.copy()
            for row, n in enumerate(vk):
                err[row, n:] = np.nan
        own = np.isfinite(err)
        sim_time = (self.nphys if len(sel) > 1 else int(self.nphys_sim[sel[0]])) * h
        nrow = max(int(self.nphys_sim[sel].sum()), 1)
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
            "timestep_s": ctx.sim.timestep,  # the physics step the run took
            "lsb_rad": float(ctx.lsb_per_sim[sel[0]]),
            "sim_time_s": sim_time,
            "wall_time_s": wall,
            # per simulation: the batch shares the wall clock
            "real_time_factor": sim_time / wall if wall > 0 else float("inf"),
            # all simulations of the batch together
            "sim_seconds_per_wall_second": sim_time * nsim / wall if wall > 0 else float("inf"),
            "diverged": any(self.failure.get(int(i), (0, ""))[1] == "diverged" for i in sel),
            "lost_tracking": False,
            "problems": [],
            "mujoco_warnings": int(ctx.sim.warnings()[sel].sum()),
            "tool_path_rms_mm": float(1e3 * np.sqrt(self.tool_sq[sel].sum() / nrow)),
            "settle_s": settle,
            "window_s": scn["metrics"]["window"],
            "joints": {},
            "events": [],
        }
        for j, name in enumerate(self.joints):
            e, aft = err[:, :, j], after
            if not whole:  # the samples each simulation owns, flattened (one row)
                e = e[own[:, :, j]][None]
                aft = np.broadcast_to(after, own.shape[:2])[own[:, :, j]]
            s = JointSamples(
                e, aft, m["lsb_rad"], self.cont_sq[sel, j].sum(), self.effort_sq[sel, j].sum(),
                self.saturated[sel, j].sum(), nrow, xi=self._model_error(sel, j, own, whole),
            )  # fmt: skip
            m["joints"][name] = {
                key: float(d.fn(s)) for key, d in JOINT_METRICS.items() if d.applies(s)
            }
        self._problems(m, sel, err, own, scn)
        m["events"] = self._event_windows(sel, err, t, vk, scn)
        return m

    def _model_error(self, sel, j: int, own: np.ndarray, whole: bool) -> np.ndarray | None:
        """xi = y - psi (LSB) of a model-reference law (its state y, the output of model
        (7)) at joint j's own samples; None for a law without one."""
        y = self.internals.get("y")
        if y is None:
            return None
        xi = (y[sel, : self.k, j] - self.psi[sel, : self.k, j]) / self.lsb[sel]
        return xi if whole else xi[own[:, :, j]][None]

    def _problems(self, m: dict, sel: np.ndarray, err: np.ndarray, own: np.ndarray, scn) -> None:
        """lost_tracking and the problems of the simulations sel: tracking lost at a
        sample, each one's failure, and what the simulator noted (a refused pick-up)."""
        ctx = self.ctx
        # 1/8 of a revolution of the joint: of the encoder, times the gear ratio if on a motor
        bound = LOST_TRACKING_REV * 2 ** scn["plant"]["encoder_bits"] * ctx.psi_scale
        worst = np.abs(err).max(axis=(0, 1)) if err.size and own.all() else None
        if worst is not None and np.any(worst > bound):
            j = int(np.argmax(worst / bound))
            m["lost_tracking"] = True
            m["problems"].append(
                f"tracking lost: an error of {worst[j]:.0f} encoder counts at a sampling instant "
                f"({self.joints[j]}; bound: 1/{round(1 / LOST_TRACKING_REV)} joint revolution, "
                f"{bound[j]:g} counts)"
            )
        for i in sel:
            if int(i) not in self.failure:
                continue
            t_f, kind, why = self.failure[int(i)]
            who = f"simulation {int(i)}: " if len(sel) > 1 else ""
            if kind == "lost_tracking" and not m["lost_tracking"]:
                m["lost_tracking"] = True
                m["problems"].append(f"{who}tracking lost at t = {t_f:g} s: {why}")
            elif kind == "diverged":
                m["problems"].append(
                    f"{who}diverged: the simulation became unstable ({why}) at t = {t_f:g} s; "
                    "its figures cover its samples before"
                )
        mine = set(sel.tolist())
        m["problems"] += [text for i, text in ctx.sim.problems if i in mine]

    def _event_windows(self, sel, err, t, vk, scn) -> list[dict[str, Any]]:
        """Per event (in the file's order): its keys as given, and the error figures in
        the windows before and after it."""
        ctx, out = self.ctx, []
        window = scn["metrics"]["window"]
        for e, ev in enumerate(scn["events"]):
            # each simulation's window around its own event time (they may differ)
            before, aft = [], []
            # the event's keys (t and its type's own, e.g. a supply step's scale): one value
            # when every simulation has it, else each simulation's
            given: dict[str, list] = {k: [] for k in ev if k != "type"}
            for row, i in enumerate(sel):
                ev_i = ctx.scenarios[int(i)]["events"][e]
                t_e = ev_i["t"]
                for k in given:
                    given[k].append(ev_i[k])
                mine_t = np.arange(len(t)) < vk[row]
                before.append(err[row, (t > t_e - window) & (t <= t_e) & mine_t])
                aft.append(err[row, (t > t_e) & (t <= t_e + window) & mine_t])
            keys = {k: v[0] if len(set(map(repr, v))) == 1 else v for k, v in given.items()}
            out.append(
                {
                    "t": keys.pop("t"),
                    "type": ev["type"],
                    **keys,
                    "before": _window_stats(np.concatenate(before)[None]),
                    "after": _window_stats(np.concatenate(aft)[None]),
                }
            )
        return out


@dataclass(frozen=True)
class JointSamples:
    """One joint's own samples, what a per-joint metric is computed from."""

    e: np.ndarray  # (rows, n) error r - psi at the sampling instants (LSB)
    after: np.ndarray  # (n,) whether each sample is after [metrics].settle
    lsb_rad: float  # rad per LSB
    cont_sq: float  # sum over the 1 kHz steps of ((r - psi) / LSB)^2
    effort_sq: float  # sum over the 1 kHz steps of the command squared
    saturated: float  # how many 1 kHz steps had |command| >= 1
    nrow: int  # the 1 kHz steps summed
    #: (rows, n) y - psi (LSB) of a model-reference law (y: model (7)'s output), else None
    xi: np.ndarray | None = None


@dataclass(frozen=True)
class JointMetric:
    """A per-joint figure: `joints.<joint>.<name>` in the metrics and a sweep column of
    that name. NaN where it has no samples."""

    name: str
    doc: str
    fn: Callable[[JointSamples], float]
    #: whether the run has it (e.g. only a model-reference law has a model error)
    applies: Callable[[JointSamples], bool] = lambda s: True


#: the per-joint metrics, in the order of the metrics file; a new one is one declaration
#: (`joint_metric`)
JOINT_METRICS: dict[str, JointMetric] = {}


def joint_metric(name: str, doc: str, applies: Callable[[JointSamples], bool] | None = None):
    """Declare a per-joint metric: decorate fn(JointSamples) -> float; `applies` says for
    which runs (default all)."""

    def register(fn: Callable[[JointSamples], float]) -> Callable[[JointSamples], float]:
        JOINT_METRICS[name] = JointMetric(name, doc, fn, applies or (lambda s: True))
        return fn

    return register


_NAN = float("nan")


@joint_metric("rms_error_lsb", "RMS of r - psi at the sampling instants (LSB)")
def _rms(s: JointSamples) -> float:
    return np.sqrt((s.e**2).mean()) if s.e.size else _NAN


@joint_metric("max_abs_error_lsb", "largest |r - psi| at a sampling instant (LSB)")
def _max(s: JointSamples) -> float:
    return np.abs(s.e).max() if s.e.size else _NAN


@joint_metric("within_1lsb", "share of sampling instants with |r - psi| <= 1 LSB")
def _within(s: JointSamples) -> float:
    return (np.abs(s.e) <= 1.0).mean() if s.e.size else _NAN


@joint_metric("rms_error_rad", "RMS of r - psi at the sampling instants (rad)")
def _rms_rad(s: JointSamples) -> float:
    return np.sqrt((s.e**2).mean()) * s.lsb_rad if s.e.size else _NAN


@joint_metric("within_1lsb_after_settle", "within_1lsb over the samples after settle")
def _within_after(s: JointSamples) -> float:
    return (np.abs(s.e[:, s.after]) <= 1.0).mean() if s.after.any() else _NAN


@joint_metric("max_abs_error_lsb_after_settle", "max_abs_error_lsb after settle")
def _max_after(s: JointSamples) -> float:
    return np.abs(s.e[:, s.after]).max() if s.after.any() else _NAN


@joint_metric("rms_error_continuous_lsb", "RMS of r - q over every 1 kHz step (LSB)")
def _rms_cont(s: JointSamples) -> float:
    return np.sqrt(s.cont_sq / s.nrow)


@joint_metric("rms_current", "RMS of the command over every 1 kHz step (normalised)")
def _rms_command(s: JointSamples) -> float:
    return np.sqrt(s.effort_sq / s.nrow)


@joint_metric("saturation_fraction", "share of 1 kHz steps with the command at its limit")
def _saturation(s: JointSamples) -> float:
    return s.saturated / s.nrow


@joint_metric(
    "rms_model_error_lsb",
    "RMS of y - psi at the sampling instants (LSB): a model-reference law's own figure of "
    "merit (section 3), y the output of its model (7); only for those laws",
    applies=lambda s: s.xi is not None,
)
def _rms_model(s: JointSamples) -> float:
    return np.sqrt((s.xi**2).mean()) if s.xi.size else _NAN


def _window_stats(err: np.ndarray) -> dict[str, Any]:
    """err: (nsim, n, njoint) in LSB -> per-joint figures."""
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
    """The metrics as a plain-text table (e = r - psi; for a model-reference law also its
    own figure of merit y - psi, with a line saying so)."""
    model_error = any("rms_model_error_lsb" in j for j in m["joints"].values())
    lines = [
        (f"{m['pooled']}\n" if "pooled" in m else "")
        + f"scenario {m['scenario']}  controller {m['controller']}  "
        f"dt {m['period_s'] * 1e3:g} ms  encoder {m['encoder_bits']} bit "
        f"(1 LSB = {m['lsb_rad'] * 1e3:.3f} mrad)",
        f"{'joint':9s} {'1 LSB (run)':>12s} {'1 LSB (set.)':>12s} {'max |e| LSB':>11s} "
        f"{'RMS LSB':>8s} {'RMS mrad':>8s} {'RMS cont.':>9s}"
        + (f" {'RMS y-psi':>9s}" if model_error else ""),
    ]

    def pct(x: float) -> str:
        return f"{100 * x:11.1f}%" if x == x else f"{'n/a':>12s}"  # NaN: too few samples

    for name, j in m["joints"].items():
        lines.append(
            f"{name:9s} {pct(j['within_1lsb'])} "
            f"{pct(j['within_1lsb_after_settle'])} "
            f"{j['max_abs_error_lsb']:11.2f} {j['rms_error_lsb']:8.2f} "
            f"{j['rms_error_rad'] * 1e3:8.3f} {j['rms_error_continuous_lsb']:9.2f}"
            + (f" {j['rms_model_error_lsb']:9.2f}" if model_error else "")
        )
    lines.append(
        "1 LSB (run), (set.): share of sampling instants with |e| <= 1 LSB over the whole run, "
        f"and after the settle time ({m.get('settle_s', 0):g} s)"
    )
    if model_error:
        lines.append(
            "e = r - psi; the law's own figure of merit is y - psi (RMS y-psi), y the output "
            "of its reference model (7): r - psi adds the model's lag"
        )
    for ev in m["events"]:
        own = {k: v for k, v in ev.items() if k not in ("t", "type", "before", "after")}
        label = ev["type"] + "".join(
            f" {k}=" + "/".join(f"{x:g}" for x in (v if isinstance(v, list) else [v]))
            for k, v in own.items()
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
