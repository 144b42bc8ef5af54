"""The runner: wires scenario, simulator, controller, reference and log sinks together
(setup, the Episode loop, run_scenario, run). Re-exports the engine's parts
(results, sinks, bank, loading) for the callers that import them from here."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np

import rimp_arm.reference as refmod
from rimp_arm.config.scenario import (
    Scenario,
    ScenarioError,
)
from rimp_arm.controllers import Controller
from rimp_arm.engine.bank import (  # noqa: F401
    ControllerBank,
    EventSchedule,
    GridSignal,
    apply_events,
    controller_bank,
    make_controller,
)
from rimp_arm.engine.loading import (  # noqa: F401
    build_reference,
    flatten_overrides,
    load_batch,
    load_for_run,
    per_sim_keys,
)
from rimp_arm.engine.results import (  # noqa: F401
    LOST_TRACKING_REV,
    MAX_SAMPLES,
    PER_SIM_IN_METRICS,
    Metrics,
    RunContext,
    RunResult,
    format_table,
    quantise,
)
from rimp_arm.engine.sinks import Sink, SinkBase, close_sinks  # noqa: F401
from rimp_arm.plants import compile_model, get_plant
from rimp_arm.signals import interrupt_behind
from rimp_arm.sim import Simulator, steps_per_period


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
        model = compile_model(plant, scn, Simulator.hold_mode)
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
    ctrl = controller_bank(scenarios, lsb, wrap_controller, plant.nominal(scn["plant"]))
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
        scn, model, sim, ctrl, reference, float(lsb[0]), n, plant, list(scenarios), lsb,
        np.array([float(s["plant"]["encoder_offset"]) for s in scenarios]), scale,
    )  # fmt: skip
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
        self.encoder_offset = ctx.offset_per_sim[:, None]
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
        q = self.ctx.plant.encoder_angles(self.sim)
        return quantise(q if self.scale is None else q * self.scale, self.lsb, self.encoder_offset)

    def velocity(self) -> np.ndarray:
        """Tachometer reading dpsi/dt at the current sampling instant (rad/s), (nsim, njoint)."""
        v = self.ctx.plant.encoder_rates(self.sim)
        return v if self.scale is None else v * self.scale

    def reference(self) -> np.ndarray:
        """r(t_k + i dt), i = 0..preview: (nsim, njoint, 1 + preview) (rad)."""
        r = self.r_grid.at(self.k * self.n, self.offsets).T[None]  # one for every simulation
        return np.broadcast_to(r, (self.sim.nsim, *r.shape[1:])) if self.sim.nsim > 1 else r

    def advance(self, profile: np.ndarray, state: Mapping[str, np.ndarray], r=None) -> bool:
        """Apply the command profile (nsim, nstep, nu) over interval k, with events
        at their steps; then sample t_{k+1}. False once a simulation diverged."""
        sim, n, k, sinks = self.sim, self.n, self.k, self.sinks
        step0 = k * n
        if not self.acc.alive.all():  # a failed simulation is driven no further
            profile = np.where(self.acc.alive[:, None, None], profile, 0.0)
        nk = min(n, self.total - step0)
        r = self.reference() if r is None else r
        for s in sinks:
            s.sample(k, step0 * sim.timestep, r[..., 0], self.psi, state, profile)
        for a, b in self._chunked(self.schedule.pieces(step0, nk)):
            apply_events(self.ctx.plant, sim, self.schedule, step0 + a, sinks)
            u = profile[:, a:b] if (a, b) != (0, n) else profile
            rec = sim.rollout(np.ascontiguousarray(u))
            for s in sinks:
                s.physics(step0 + a, rec, u)
            self.acc.physics(step0 + a, rec, u)
        if step0 + nk == self.total:  # an event at the very end of the run
            apply_events(self.ctx.plant, sim, self.schedule, self.total, sinks, notify=False)
        self.psi = self._read_encoders()  # t_{k+1}: this sample, the next's input
        plant_state = self.ctx.plant.sampled(sim)
        if plant_state:
            state = {**state, **plant_state}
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
        close_sinks(self.started, keep_going=True)

    def finish(self, raise_sink_errors: bool = True) -> RunResult:
        """Close the sinks and compute the metrics. A sink that fails to close is raised
        (after every sink was closed), or with raise_sink_errors=False noted in the
        metrics' `problems` so that the result is not lost."""
        errors = close_sinks(self.started, collect=not raise_sink_errors)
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

    from rimp_arm.arm import arm_joints, flange_body, payload_offset
    from rimp_arm.sim import GRIP_DISTANCE_M

    for i, ev in sorted(enumerate(scn["events"]), key=lambda p: p[1]["t"]):
        if ev["type"] == "payload_drop":
            return  # the payload was on the flange again before: nothing to predict
        if ev["type"] != "payload_pickup":
            continue
        d = mujoco.MjData(model)
        q = reference(np.array([ev["t"]]))[0]
        for name, v in zip(arm_joints(model), q, strict=True):
            d.joint(name).qpos = v
        mujoco.mj_kinematics(model, d)
        f = flange_body(model)
        grip = d.xpos[f] + d.xmat[f].reshape(3, 3) @ payload_offset(model)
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
        timestep=first.sim.timestep,
        nsim=nsim,
        warnings=lambda: warnings,
        problems=problems,
        errors={},  # the groups' errors are in their accumulators' failures already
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
        offset_per_sim=np.concatenate([acc.ctx.offset_per_sim for acc in accs])[order],
        psi_scale=first.psi_scale,
    )
    merged.lsb = merged.ctx.lsb_per_sim[:, None]
    merged.t, merged.k = longest.t, k
    merged.ref, merged.psi = join(lambda a: a.ref), join(lambda a: a.psi)
    merged.internals = {name: join(lambda a, n=name: a.internals[n]) for name in longest.internals}
    for name in ("tool_sq", "cont_sq", "effort_sq", "saturated", "alive", "nphys_sim"):
        setattr(merged, name, np.concatenate([getattr(acc, name) for acc in accs])[order])
    merged.lost_bound = np.concatenate([acc.lost_bound for acc in accs])[order]
    merged.valid_k = np.concatenate([acc.valid_k for acc in accs])[order]
    merged.failure = {int(ids[i]): f for ids, acc, _ in parts for i, f in acc.failure.items()}
    merged.nphys = max(acc.nphys for acc in accs)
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
    except BaseException as exc:
        if keep_partial and interrupt_behind(exc):  # a Ctrl-C, even one a C solver reworded
            ep.interrupted_result = ep.interrupted()
            return ep
        ep.abort()  # files are finished, then it goes on
        raise
    return ep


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
    from rimp_arm.engine.sinks import check_sinks

    # the arguments' types and the outputs first, before any work (the command line's checks)
    if not isinstance(scenario, str | os.PathLike):
        raise TypeError(
            f"scenario: a bundled scenario's name or a .toml path, got {type(scenario).__name__}"
        )
    if controller is not None and not isinstance(controller, str):
        raise TypeError(
            f"controller: a registered law's name (`rimp-arm list`) or None, got "
            f"{type(controller).__name__} {controller!r:.80}"
        )
    if per_sim is not None and not isinstance(per_sim, Mapping):
        raise TypeError(
            f"per_sim: a mapping of keys (as for --set) to one value per simulation, got "
            f"{type(per_sim).__name__}"
        )
    sinks = check_sinks(sinks)
    flat = flatten_overrides(overrides)
    if per_sim:
        return run_scenario(load_batch(scenario, flat, controller, per_sim), sinks)
    return run_scenario(load_for_run(scenario, flat, controller), sinks)
