"""The dm_env environment on the testbed's own loop (`Environment`), its per-joint view
(`JointView`, `decentralised`); re-exported by rimp_arm.env, whose docstring tells more."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Mapping
from typing import Any

import dm_env
import numpy as np
from dm_env import specs

from rimp_arm.config.scenario import Scenario
from rimp_arm.engine.results import quantise
from rimp_arm.engine.runner import Episode, flatten_overrides, load_for_run
from rimp_arm.env._params import INFO_KEYS, Randomizer, check_values, holding_error, option_keys
from rimp_arm.errors import ScenarioError
from rimp_arm.plants import get_plant
from rimp_arm.sim import Simulator

#: reward(err_lsb (3,), observation) -> float: err_lsb = r(t_k) - encoder, in counts
RewardFn = Callable[[np.ndarray, Mapping[str, np.ndarray]], float]


def squared_error_reward(err_lsb: np.ndarray, obs: Mapping[str, np.ndarray]) -> float:
    """Minus the sum of squared errors in encoder counts at the sampling instant."""
    return -float(np.sum(err_lsb**2))


class Environment(dm_env.Environment):
    """The scenario as a dm_env.Environment (one simulation).

    Args:
      scenario: a bundled name or a path; overrides as in `rimp_arm.run`
        (`scenario__duration=1.0`, or `overrides={"events.0.t": 2.0}`).
      action: "hold" (default), valve currents (3,) held over the interval; "profile",
        a (nstep, 3) profile over its physics steps (as law (22) needs); or "residual",
        (3,) added to what `residual_law` commands (its profile, then clipped to [-1, 1]):
        the zero action is that law.
      residual_law: the law under action "residual", as `rimp-arm run --controller` builds
        it (its defaults following the plant, `nominal`); default "fixed_p", the paper's (24)
        with the plant's nominal gain.
      preview: reference samples beyond r(t_k) in the observation; default the scenario's
        [reference].preview in case B, else its law's preview (at least 1).
      reward: reward(err_lsb, observation), default `squared_error_reward`.
      label: the `controller` name the metrics report (default "external").
      randomize: per-episode plant parameters drawn uniformly, {"plant.payload_mass":
        (lo, hi), "plant.supply_pressure": (lo, hi)} (kg, Pa; the keys of `option_keys`),
        from `rng` (seeded by `seed`); a reset's options take precedence.

    Observation (OrderedDict): `encoder` (3,) the encoder reading (rad), `reference`
    (3, 1 + preview) the samples r(t_k + i dt) (rad), `time` () t_k (s). The episode ends at
    the scenario's duration (LAST, discount 1) or when the simulation diverges or loses
    tracking (an error beyond 1/8 joint revolution; LAST, discount 0).

    reset(options={"plant.payload_mass": kg, "plant.supply_pressure": Pa}) runs the episode
    with those parameters on the compiled model (no recompile: the batch's per-simulation
    fields); a key or value the plant cannot take is a ScenarioError naming it and what is
    allowed. `plant_values` are the episode's.
    """

    def __init__(
        self,
        scenario: str,
        *,
        action: str = "hold",
        preview: int | None = None,
        reward: RewardFn = squared_error_reward,
        label: str = "external",
        randomize: Mapping[str, Any] | None = None,
        seed: int | None = None,
        residual_law: str = "fixed_p",
        **overrides: Any,
    ) -> None:
        if action not in ("hold", "profile", "residual"):
            raise ScenarioError(f"action {action!r}: allowed: 'hold', 'profile' or 'residual'")
        self._overrides = flatten_overrides(overrides)
        self.scn: Scenario = load_for_run(scenario, self._overrides, None)
        self._scenario_name = scenario
        if self.scn["scenario"]["nsim"] != 1:
            raise ScenarioError(
                "the environment runs one simulation: [scenario].nsim must be 1 "
                "(VecEnv runs several)"
            )
        ref = self.scn["reference"]
        need = 0  # the samples ahead the law under a residual reads
        if action == "residual" and isinstance(residual_law, str):
            from rimp_arm.config.laws import resolve_law

            need = resolve_law(residual_law, f"--controller {residual_law}").preview
        if preview is None:
            from rimp_arm.controllers import REGISTRY

            law = REGISTRY[self.scn["controller"]["name"]].preview
            preview = ref["preview"] if ref["case"] == "B" else max(1, law, need)
        elif isinstance(preview, bool) or not isinstance(preview, int | np.integer) or preview < 0:
            raise ScenarioError(
                f"preview {preview!r}: allowed: an integer >= 0 (reference samples beyond r(t_k))"
            )
        elif ref["case"] == "B" and preview > (ref["preview"] or 0):
            raise ScenarioError(
                f"preview {preview}: case B gives only {ref['preview'] or 0} sample(s) ahead"
            )
        elif preview < need:
            raise ScenarioError(
                f"preview {preview}: residual_law {residual_law} reads {need} sample(s) "
                f"ahead; allowed: >= {need}"
            )
        self.preview = int(preview)
        self.action_mode, self.reward_fn, self.label = action, reward, label
        self._episode: Episode | None = None
        self._result = None
        from rimp_arm.sim import steps_per_period

        step = self.scn["scenario"]["timestep"]
        self.nstep = steps_per_period(self.scn["controller"]["period"], step)
        shape = (self.nstep, 3) if action == "profile" else (3,)
        self.plant = get_plant(self.scn["scenario"]["model"])
        #: the plant's measured figures that laws' defaults follow, per joint (e.g. "kp",
        #: 1/g of model (5) in unit current per rad/s): what `rimp-arm list` shows
        self.nominal: dict[str, list[float]] = {
            k: list(v) for k, v in self.plant.nominal(self.scn["plant"]).items()
        }
        self._base = self.law(residual_law) if action == "residual" else None
        #: the reset options this plant takes ("plant.payload_mass", ...)
        self.option_keys = option_keys(self.plant)
        self.randomizer = Randomizer(randomize, self.scn, self.plant)
        if self.randomizer:
            self._check_holdable(self.randomizer.worst(), "randomize")
        #: the generator of the `randomize` draws (GymEnv puts its np_random here)
        self.rng = np.random.default_rng(seed)
        self._values: dict[str, float] = {}
        # named for what the plant's command is: valve currents, or normalised motor torques
        command = self.plant.command[0]
        self._action_spec = specs.BoundedArray(shape, np.float64, -1.0, 1.0, name=command)
        self._obs_spec = OrderedDict(
            encoder=specs.Array((3,), np.float64, name="encoder"),
            reference=specs.Array((3, 1 + self.preview), np.float64, name="reference"),
            time=specs.BoundedArray(
                (), np.float64, 0.0, self.scn["scenario"]["duration"], name="time"
            ),
        )

    # --- dm_env -------------------------------------------------------------------------

    def reset(self, options: Mapping[str, Any] | None = None) -> dm_env.TimeStep:
        """A new episode; options: plant parameters for it (see the class)."""
        values = self.episode_values(options)
        self.close()
        ep = Episode([self.scn], preview=self.preview)
        if values:
            try:
                self._reset_plant(ep, values)
            except ValueError as exc:  # the hold computation: a payload the valves cannot carry
                ep.abort()
                raise holding_error(exc, values, "reset(options)") from None
        self._episode, self._values = ep, values
        if self._base is not None:
            self._base.reset(1)
        ep.ctx.controller.name = self.label  # the metrics' "controller"
        ep.start()
        self._result = None
        return dm_env.restart(self._observation())

    def episode_values(self, options: Mapping[str, Any] | None) -> dict[str, float]:
        """The plant parameters of the next episode: the `randomize` draws (every key,
        every reset), overridden by the checked options; {} for the scenario's own."""
        given = {} if options is None else check_values(options, self.scn, self.plant, "reset")
        drawn = self.randomizer.draw(self.rng) if self.randomizer else {}
        return {**drawn, **given}

    def _check_holdable(self, values: Mapping[str, float], where: str) -> None:
        # every draw must be an arm the drives can hold at its start pose: the worst one is
        ep = Episode([self.scn], preview=self.preview)
        try:
            self._reset_plant(ep, values)
        except ValueError as exc:
            raise holding_error(exc, values, where) from None
        finally:
            ep.abort()

    def _reset_plant(self, ep: Episode, values: Mapping[str, float]) -> None:
        # the reset `setup` did, again with this episode's per-simulation values: the plant
        # writes the batch's per-simulation fields, the model is not compiled again
        p, sim = self.scn["plant"], ep.sim
        arm_qpos = ep.r_grid[0] / ep.ctx.psi_scale
        payload_at = None if p["payload_attached"] else p["payload_start"]
        ep.ctx.plant.reset(sim, arm_qpos, {k: np.array([v]) for k, v in values.items()}, payload_at)
        q = ep.ctx.plant.encoder_angles(sim)
        ep.psi = quantise(q if ep.scale is None else q * ep.scale, ep.lsb, ep.encoder_offset)

    @property
    def plant_values(self) -> dict[str, float]:
        """This episode's plant parameters: {"payload_mass_kg": ..., and on the hydraulic
        arms "supply_pressure_pa": ...} (the nominal supply, before any event)."""
        if self._episode is None:
            raise RuntimeError("plant_values: reset() first")
        return plant_values(self._episode.sim, 0)

    @property
    def sim(self) -> Simulator:
        """The current episode's Simulator (one simulation), e.g. to render it."""
        if self._episode is None:
            raise RuntimeError("sim: reset() first")
        return self._episode.sim

    def step(self, action) -> dm_env.TimeStep:
        ep = self._episode
        if ep is None or ep.done:
            return self.reset()
        a = check_action(action, self._action_spec.shape)
        if self._base is not None:  # the residual on the law's own profile
            base = self._base.step(ep.psi, ep.reference(), ep.n)  # (1, nstep, 3)
            profile = np.clip(base + a[None, None, :], -1.0, 1.0)
        else:
            profile = np.repeat(a[None, None, :], ep.n, axis=1) if a.ndim == 1 else a[None]
        ok = ep.advance(np.ascontiguousarray(profile), {})
        obs = self._observation()
        err = (ep.acc.ref[0, ep.k - 1] - ep.psi[0]) / ep.lsb[0, 0]
        reward = self.reward_fn(err, obs)
        if not ok:
            self._finish()
            return dm_env.termination(reward, obs)
        if ep.done:
            self._finish()
            return dm_env.truncation(reward, obs, discount=1.0)
        return dm_env.transition(reward, obs)

    def observation_spec(self):
        return self._obs_spec

    def action_spec(self):
        return self._action_spec

    def close(self) -> None:
        if self._episode is not None and self._result is None:
            self._episode.abort()
        self._episode = None

    # --- testbed ------------------------------------------------------------------------

    def law(self, name: str = "sampled_proportional", **params: Any):
        """The registered law `name` as `rimp-arm run --controller name` builds it for this
        scenario (its defaults following the plant: `nominal`), params overriding them; a
        policy for this environment: `law.reset(1)`, then each step
        `law.step(obs["encoder"][None], obs["reference"][None], env.nstep)[0, 0]` (action
        "hold")."""
        from rimp_arm.engine.bank import make_controller

        if not isinstance(name, str):
            raise TypeError(f"law: a registered law's name (`rimp-arm list`), got {name!r:.80}")
        sets = {**self._overrides, **{f"controller.{k}": v for k, v in params.items()}}
        scn = load_for_run(self._scenario_name, sets, name)
        return make_controller(scn, 2 * np.pi / 2 ** scn["plant"]["encoder_bits"])

    def metrics(self) -> dict[str, Any]:
        """After LAST: the metrics dict of `rimp-arm run --metrics` for this episode."""
        if self._result is None:
            raise RuntimeError("metrics() is available after the episode's last step")
        return self._result.metrics

    @property
    def result(self):
        """After LAST: the RunResult (arrays at the sampling instants, as rimp_arm.run)."""
        return self._result

    def _finish(self) -> None:
        self._result = self._episode.finish()

    def _observation(self) -> OrderedDict:
        ep = self._episode
        return OrderedDict(
            encoder=np.array(ep.psi[0], dtype=np.float64),
            reference=np.array(ep.reference()[0], dtype=np.float64),
            time=np.float64(min(ep.time, self.scn["scenario"]["duration"])),
        )


def check_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as float64, clipped to [-1, 1]; ValueError naming what is wrong (a shape
    or a non-finite value: a NaN would only show up later as a diverged simulation)."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action: must be numbers of shape {shape}, got {action!r}") from None
    if a.shape != shape:
        raise ValueError(f"action shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action: must be finite (allowed: [-1, 1], clipped), got {a.tolist()}")
    return np.clip(a, -1.0, 1.0)


def plant_values(sim: Simulator, i: int) -> dict[str, float]:
    """Simulation i's plant parameters: payload mass (kg), nominal supply pressure (Pa)."""
    out = {INFO_KEYS["payload_mass"]: float(sim.payload_mass()[i])}
    if "supply_pressure" in sim.nominal:
        out[INFO_KEYS["supply_pressure"]] = float(sim.nominal["supply_pressure"][i, 0])
    return out


class JointView(dm_env.Environment):
    """The decentralised view of an Environment: every array has the joint as its first
    axis, and a law written for one joint is applied to each, as the paper's laws are.

    Observation: `encoder` (3, 1), `reference` (3, 1 + preview), `time` (3, 1), `joint`
    (3,) the joint index; action (3, 1) (or (3, nstep) for action="profile"): row i is
    joint i's. `decentralised(policy)` turns a one-joint policy
    policy(encoder (), reference (1 + preview,), time (), joint int) -> u (or (nstep,))
    into a JointView action."""

    def __init__(self, env: Environment) -> None:
        self.env = env
        inner = env.action_spec()
        shape = (3, 1) if inner.shape == (3,) else (3, inner.shape[0])
        self._action_spec = specs.BoundedArray(shape, np.float64, -1.0, 1.0, name=inner.name)
        p = env.preview
        self._obs_spec = OrderedDict(
            encoder=specs.Array((3, 1), np.float64, name="encoder"),
            reference=specs.Array((3, 1 + p), np.float64, name="reference"),
            time=specs.Array((3, 1), np.float64, name="time"),
            joint=specs.BoundedArray((3,), np.int64, 0, 2, name="joint"),
        )

    def _view(self, ts: dm_env.TimeStep) -> dm_env.TimeStep:
        o = ts.observation
        obs = OrderedDict(
            encoder=o["encoder"][:, None],
            reference=o["reference"],
            time=np.full((3, 1), o["time"]),
            joint=np.arange(3, dtype=np.int64),
        )
        return ts._replace(observation=obs)

    def reset(self, options: Mapping[str, Any] | None = None) -> dm_env.TimeStep:
        return self._view(self.env.reset(options))

    def step(self, action) -> dm_env.TimeStep:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._action_spec.shape:
            raise ValueError(f"action shape {a.shape}, expected {self._action_spec.shape}")
        inner = a[:, 0] if self.env.action_spec().shape == (3,) else a.T
        return self._view(self.env.step(inner))

    def observation_spec(self):
        return self._obs_spec

    def action_spec(self):
        return self._action_spec

    def close(self) -> None:
        self.env.close()

    def metrics(self) -> dict[str, Any]:
        return self.env.metrics()


def decentralised(policy: Callable[..., Any]) -> Callable[[Mapping[str, np.ndarray]], np.ndarray]:
    """A JointView policy from a one-joint policy (see JointView): each joint's action
    depends only on that joint's observation."""

    def act(obs: Mapping[str, np.ndarray]) -> np.ndarray:
        rows = [
            np.atleast_1d(
                policy(
                    float(obs["encoder"][j, 0]),
                    np.asarray(obs["reference"][j]),
                    float(obs["time"][j, 0]),
                    int(obs["joint"][j]),
                )
            )
            for j in range(obs["encoder"].shape[0])
        ]
        return np.stack(rows).astype(np.float64)

    return act
