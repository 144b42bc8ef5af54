"""Controller interface: per-joint (decentralised) sampled-data laws, vectorised.

A controller sees, at each sampling instant t_k, for every channel (one joint of one
simulation) only that channel's encoder reading psi(t_k), its reference samples
r(t_k), r(t_k + dt), ..., r(t_k + preview dt), and its own internal state. It returns the
command profile u(t_k + tau), 0 < tau <= dt, for the next interval on the physics
grid. This module must not import mujoco or any logger (one-way dependencies).

Decentralisation is structural: the engine flattens (nsim, njoint) into channels and
per-joint parameters into per-channel arrays; a law is written elementwise over channels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np


@dataclass(frozen=True)
class Param:
    """A law parameter: `kind` is "float", "bool" or "choice" (one of the strings in
    `choices`); per-joint floats accept a scalar or one value per joint. `positive`
    requires > 0; every float is at most `hi` in magnitude (a bound that keeps gains and
    table sizes sane); `integer` requires a whole number."""

    default: Any
    doc: str
    kind: str = "float"
    per_joint: bool = True
    positive: bool = True
    hi: float = 1e6
    integer: bool = False
    #: (quantity, factor): when the scenario leaves the parameter out, its default is
    #: factor x the selected plant's measured `quantity` (per joint), e.g. ("kp", 1.0) for
    #: the inverse velocity gain of model (5); `default` is then only the fallback of a law
    #: built without a plant
    nominal: tuple[str, float] | None = None
    choices: tuple[str, ...] = ()
    #: (lo, hi, log): the range `rimp-arm tune` searches by default (one value for every
    #: joint), log = sampled on a log scale; None = not tuned unless asked for
    tune: tuple[float, float, bool] | None = None
    #: (lo, hi, log): for a per-joint gain, the range of a factor on its per-joint default
    #: (the plant's measured value where the law follows it) that `rimp-arm tune` searches:
    #: 1 is the default, and the joints keep their ratios
    tune_scale: tuple[float, float, bool] | None = None


class Controller:
    """Base class. Subclasses set `name`, `params`, `preview`, and implement `_law`."""

    name: ClassVar[str] = ""
    #: how many reference samples beyond r(t_k) the law needs (r(t_k + i dt), i = 1..preview)
    preview: ClassVar[int] = 0
    params: ClassVar[Mapping[str, Param]] = {}
    #: default sampling period (s)
    default_period: ClassVar[float] = 0.05
    #: units of the internals `state()` returns, for plots and logs
    state_units: ClassVar[Mapping[str, str]] = {}
    #: the law reads a tachometer: the engine calls `observe(velocity)` before each step
    uses_velocity: bool = False
    #: a centralised baseline: the engine calls `attach(dynamics)` with the arm's model
    #: (an object with `inverse(psi, dpsi, ddpsi)` and `gravity(psi)`, normalised commands)
    needs_model: ClassVar[bool] = False

    def __init__(
        self,
        period: float,
        njoint: int,
        lsb: float,
        nominal: Mapping[str, Any] | None = None,
        **params: Any,
    ) -> None:
        """period: sampling period dt (s); lsb: encoder resolution (rad); nominal: the plant's
        measured quantities (name -> per-joint values) that defaults with `Param.nominal`
        follow; params: the law's parameters (validated by the scenario loader; unknown
        names raise KeyError)."""
        for key, value in self.followed_defaults(nominal).items():
            params.setdefault(key, value)
        unknown = set(params) - set(self.params)
        if unknown:
            raise KeyError(f"unknown parameter(s) {sorted(unknown)} for {self.name}")
        problems = self.check(params, int(njoint))  # e.g. a non-SPR h of law (21)
        if problems:
            raise ValueError(f"{self.name}: {problems[0]}")
        self.period = float(period)
        self.njoint = int(njoint)
        self.lsb = float(lsb)
        self.values: dict[str, Any] = {}
        for key, spec in self.params.items():
            value = params.get(key, spec.default)
            if spec.kind == "float" and spec.per_joint:
                arr = np.broadcast_to(np.asarray(value, dtype=float), (self.njoint,)).copy()
                self.values[key] = arr
            else:
                self.values[key] = value
        self.nsim = 0
        self._channels: dict[str, np.ndarray] = {}

    @classmethod
    def followed_defaults(cls, nominal: Mapping[str, Any] | None) -> dict[str, list[float]]:
        """The defaults that follow the plant (`Param.nominal`), at its measured quantities
        `nominal` (name -> per-joint values): what a law built without those parameters
        uses, and what `rimp-arm list` shows."""
        out: dict[str, list[float]] = {}
        for key, spec in cls.params.items():
            if nominal and spec.nominal and spec.nominal[0] in nominal:
                q, factor = spec.nominal
                out[key] = [factor * float(x) for x in nominal[q]]
        return out

    def reset(self, nsim: int) -> None:
        """Start nsim independent copies of the law (one per simulation)."""
        self.nsim = int(nsim)
        self._channels: dict[str, np.ndarray] = {}

    def per_channel(self, key: str) -> np.ndarray:
        """A per-joint parameter as an (nsim, njoint) array (read-only)."""
        arr = self._channels.get(key)
        if arr is None:
            arr = np.broadcast_to(self.values[key], (self.nsim, self.njoint))
            self._channels[key] = arr
        return arr

    @classmethod
    def check(cls, params: Mapping[str, Any], njoint: int) -> list[str]:
        """Problems of a combination of (individually valid) parameters, as messages
        "key: what is wrong; allowed: ..." (e.g. a non-SPR vector of law (21))."""
        return []

    def observe(self, velocity: np.ndarray) -> None:
        """The tachometer reading dpsi/dt at t_k (rad/s), (nsim, njoint)."""
        self.velocity = velocity

    def attach(self, dynamics: Any) -> None:
        """The arm's dynamics, for a law with `needs_model` (never a decentralised one)."""
        self.dynamics = dynamics

    def step(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        """One sampling instant.

        psi: (nsim, njoint) encoder readings at t_k (rad, quantised).
        ref: (nsim, njoint, 1 + preview) reference r(t_k + i dt), i = 0..preview (rad).
        nstep: physics steps in the interval.
        Returns the command profile, (nsim, nstep, njoint), for
        tau = h, 2h, ..., dt (h the physics step), in [-1, 1].
        """
        if ref.shape[-1] < 1 + self.preview:
            raise ValueError(f"{self.name} needs {self.preview} preview samples")
        return clip_command(self._law(psi, ref, nstep))

    def _law(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        raise NotImplementedError

    def state(self) -> dict[str, np.ndarray]:
        """Internal state for logs and metrics: name -> (nsim, njoint) array."""
        return {}


def clip_command(u: np.ndarray) -> np.ndarray:
    """u limited to the drive's range [-1, 1] (np.clip without its dispatch cost)."""
    return np.minimum(np.maximum(u, -1.0), 1.0)


def sgn(x: np.ndarray) -> np.ndarray:
    """sgn with sgn(0) = 0, as in eqs. (23), (26)."""
    return np.sign(x)


def reference_rates(ref: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """r' and r'' at t_k from the samples r(t_k), r(t_k + dt), r(t_k + 2 dt) of ref
    (..., >= 3): second-order one-sided differences (rad/s, rad/s^2)."""
    r0, r1, r2 = ref[..., 0], ref[..., 1], ref[..., 2]
    return (-3.0 * r0 + 4.0 * r1 - r2) / (2.0 * dt), (r0 - 2.0 * r1 + r2) / dt**2


def hold(u: np.ndarray, nstep: int) -> np.ndarray:
    """A constant profile over the interval: (nsim, njoint) -> (nsim, nstep, njoint)."""
    return np.repeat(u[:, None, :], nstep, axis=1)


def validate_params(cls: type[Controller], params: Mapping[str, Any], njoint: int) -> list[str]:
    """Problems with params for cls, as messages naming the key and what is allowed."""
    problems = []
    for key, value in params.items():
        spec = cls.params.get(key)
        if spec is None:
            allowed = ", ".join(sorted(cls.params)) or "(none)"
            problems.append(f"{key}: unknown parameter of {cls.name}; allowed: {allowed}")
            continue
        if spec.kind == "bool":
            if not isinstance(value, bool):
                problems.append(f"{key}: must be true or false, got {value!r}")
            continue
        if spec.kind == "choice":
            if not isinstance(value, str) or value not in spec.choices:
                allowed = ", ".join(f'"{c}"' for c in spec.choices)
                problems.append(f"{key}: must be one of {allowed}, got {value!r}")
            continue
        values: Sequence[Any] = value if isinstance(value, list) else [value]
        if isinstance(value, list) and (not spec.per_joint or len(value) != njoint):
            what = f"a list of {njoint} numbers or one number" if spec.per_joint else "a number"
            problems.append(f"{key}: must be {what}, got {value!r}")
            continue
        for v in values:
            try:
                finite = (
                    not isinstance(v, bool)
                    and isinstance(v, int | float)
                    and math.isfinite(float(v))
                )
            except OverflowError:  # an integer too long for a float
                finite = False
            try:
                shown = repr(v) if len(repr(v)) <= 40 else repr(v)[:37] + "..."
            except ValueError:  # an integer beyond Python's 4300-digit str limit
                shown = "a number of more than 4300 digits"
            if not finite:
                problems.append(f"{key}: must be a finite number, got {shown}")
                break
            if abs(v) > spec.hi:
                problems.append(f"{key}: must be at most {spec.hi:g} in magnitude, got {shown}")
                break
            if spec.positive and v <= 0:
                problems.append(f"{key}: must be > 0, got {shown}")
                break
            if spec.integer and v != int(v):
                problems.append(f"{key}: must be a whole number, got {shown}")
                break
    if not problems:
        problems = cls.check(params, njoint)
    return problems


class ContinuousController(Controller):
    """Base of laws with internal states in continuous time, after python-control's
    `NonlinearIOSystem(updfcn, outfcn)`:

        dx/dt = updfcn(t, x, psi, ref)     x: (nsim, njoint, nstate)
        u     = outfcn(t, x, psi, ref)     u: (nsim, njoint)

    Integration rule: explicit (forward) Euler on the physics grid of the interval, the
    encoder reading psi and the reference samples held over it (zero-order hold): with
    h = period / nstep, for i = 0 .. nstep - 1
        u_i     = outfcn(t_k + i h, x_i, psi, ref)
        x_{i+1} = project(x_i + h updfcn(t_k + i h, x_i, psi, ref))
    (`project` is the identity unless a law bounds its states, e.g. gains to an interval).
    At period = h = 1 ms (the default) it is one step per sample: the "analog" laws of
    sections 2-3 of the paper. The discrete map is exactly python-control's
    nlsys(lambda t, x, u, p: x + h f(...), g, dt=h) (tests/test_runner_parts.py).
    """

    nstate: ClassVar[int] = 0
    default_period: ClassVar[float] = 0.001

    def reset(self, nsim: int) -> None:
        super().reset(nsim)
        self.x: np.ndarray | None = None
        self.t = 0.0

    def initial_state(self, psi: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """x at the first sample, (nsim, njoint, nstate); default zeros."""
        return np.zeros((*psi.shape, self.nstate))

    def updfcn(self, t: float, x: np.ndarray, psi: np.ndarray, ref: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def project(self, x: np.ndarray) -> np.ndarray:
        """x after each Euler step, mapped back into its allowed set (default: as is)."""
        return x

    def outfcn(self, t: float, x: np.ndarray, psi: np.ndarray, ref: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _law(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        if self.x is None:
            self.x = self.initial_state(psi, ref)
        h = self.period / nstep
        u = np.empty((psi.shape[0], nstep, psi.shape[1]))
        x = self.x
        for i in range(nstep):
            t = self.t + i * h
            u[:, i] = self.outfcn(t, x, psi, ref)
            x = self.project(x + h * self.updfcn(t, x, psi, ref))
        self.x = x
        self.t += self.period
        return u
