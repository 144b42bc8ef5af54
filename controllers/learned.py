"""Learned per-joint laws: a policy trained through the vector environment (`rimp-arm train`)
and run as a controller (`--controller learned:NAME`).

Each joint's command at t_k is a function of that joint's own signals only, the constraint
the paper's laws keep: its encoder reading psi(t_k), its reference samples
r(t_k + i dt), i = 0..2 (the preview of law (22)), and its own last command u(t_{k-1}).
Every joint has weights of its own; the command is held over the interval, as law (24)'s.

Two policy classes, both containing the paper's law (24) u = K_p [r(t + dt) - psi(t)] / dt:

- "linear": u = sum_i theta_i z_i + theta_3 u(t_{k-1}) + theta_4 psi / pi + theta_5, with
  z_i = K_ref [r(t_k + i dt) - psi(t_k)] / dt (unit current), K_ref the joint's nominal 1/g
  of model (5) at training time: theta = (0, 1, 0, 0, 0, 0) is law (24) with K_p = K_ref;
- "mlp": law (24) at K_ref plus a residual of a small per-joint network,
  u = z_1 + RESIDUAL tanh(w2 . tanh(W1 x + b1) + b2), on the inputs
  x = (asinh(e_i / lsb) / 4, i = 0..2; u(t_{k-1}); psi / pi): errors on a log-like scale, so
  that 1 LSB and 500 LSB both reach the network; w2 = b2 = 0 is law (24).

The math is here (no file reading, no mujoco): the trainer evaluates a population with
`command` on the same arrays a run gives `LearnedLaw._law`, so a policy scores the same in
training as in `rimp-arm run`. Files: `rimp_arm.config.learned`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from .base import Controller, hold

#: reference samples beyond r(t_k) a learned law reads (law (22)'s preview)
PREVIEW = 2
#: hidden units of the "mlp" class, per joint
HIDDEN = 8
#: inputs of the "mlp" class's network
MLP_INPUTS = 5
#: the largest residual the "mlp" class adds to law (24) (unit current)
RESIDUAL = 0.2
#: what a network input asinh(e / lsb) is divided by (asinh(500) ~ 6.9: order one)
ERROR_SQUASH = 4.0

#: parameters per joint of each class
SIZES: dict[str, int] = {
    "linear": PREVIEW + 1 + 3,
    "mlp": HIDDEN * MLP_INPUTS + HIDDEN + HIDDEN + 1,
}
KINDS = tuple(SIZES)


def law24_weights(kind: str, njoint: int = 3, rng: np.random.Generator | None = None) -> np.ndarray:
    """The weights (njoint, SIZES[kind]) at which the class is law (24) with K_p = K_ref: the
    start of training. For "mlp" the first layer is drawn from `rng` (N(0, 1/inputs)) and
    the output layer is zero; without rng it is zero too."""
    theta = np.zeros((njoint, SIZES[kind]))
    if kind == "linear":
        theta[:, 1] = 1.0
    elif rng is not None:
        w1 = HIDDEN * MLP_INPUTS
        theta[:, :w1] = rng.normal(0.0, 1.0 / math.sqrt(MLP_INPUTS), (njoint, w1))
    return theta


def command(
    kind: str,
    theta: np.ndarray,
    psi: np.ndarray,
    ref: np.ndarray,
    u_prev: np.ndarray,
    kp_ref: np.ndarray,
    period: float,
    lsb: float,
) -> np.ndarray:
    """The commands (nsim, njoint) in [-1, 1].

    theta: weights (njoint, n) or one set per simulation (nsim, njoint, n); psi (nsim,
    njoint) rad; ref (nsim, njoint, >= 3) rad; u_prev (nsim, njoint) the joint's last
    command; kp_ref (njoint,) unit current per rad/s; period dt (s); lsb: the error unit
    of the network's inputs (rad, the training encoder's)."""
    e = ref[..., : PREVIEW + 1] - psi[..., None]  # r(t_k + i dt) - psi(t_k), rad
    z = np.asarray(kp_ref)[..., None] * e / period  # unit current
    if kind == "linear":
        # the sum over the six features written out: one product per weight, no matmul
        u = (
            theta[..., 0] * z[..., 0]
            + theta[..., 1] * z[..., 1]
            + theta[..., 2] * z[..., 2]
            + theta[..., 3] * u_prev
            + theta[..., 4] * (psi / math.pi)
            + theta[..., 5]
        )
    elif kind == "mlp":
        x = np.concatenate(
            [np.arcsinh(e / lsb) / ERROR_SQUASH, u_prev[..., None], (psi / math.pi)[..., None]],
            axis=-1,
        )  # (nsim, njoint, MLP_INPUTS)
        n1 = HIDDEN * MLP_INPUTS
        w1 = theta[..., :n1].reshape(*theta.shape[:-1], HIDDEN, MLP_INPUTS)
        b1 = theta[..., n1 : n1 + HIDDEN]
        w2 = theta[..., n1 + HIDDEN : n1 + 2 * HIDDEN]
        b2 = theta[..., -1]
        h = np.tanh(np.einsum("...hi,...i->...h", w1, x) + b1)
        u = z[..., 1] + RESIDUAL * np.tanh(np.einsum("...h,...h->...", w2, h) + b2)
    else:
        raise ValueError(f"policy class {kind!r}; allowed: {', '.join(KINDS)}")
    u = np.where(np.isfinite(u), u, 0.0)  # a diverged reading: no command
    return np.minimum(np.maximum(u, -1.0), 1.0)


class LearnedLaw(Controller):
    """A learned law: `rimp_arm.config.learned.law_class` makes one subclass per policy
    file, with the file's weights as class attributes."""

    name = "learned"
    preview = PREVIEW
    params: ClassVar[dict[str, Any]] = {}
    state_units = {"u_prev": "unit current"}
    #: the policy class ("linear" or "mlp"), weights (njoint, n), K_ref (njoint,), the
    #: training lsb (rad) and period (s), and the arm it was trained on (plant model name)
    kind: ClassVar[str] = "linear"
    theta: ClassVar[np.ndarray] = law24_weights("linear")
    kp_ref: ClassVar[np.ndarray] = np.ones(3)
    train_lsb: ClassVar[float] = 2 * math.pi / 4096
    train_period: ClassVar[float] = 0.05
    model: ClassVar[str] = ""
    #: the file's training record (JSON object), for `rimp-arm list` and reports
    record: ClassVar[dict[str, Any]] = {}

    def reset(self, nsim: int) -> None:
        super().reset(nsim)
        self.u_prev = np.zeros((self.nsim, self.njoint))

    def _law(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        u = command(
            self.kind,
            self.theta,
            psi,
            ref,
            self.u_prev,
            self.kp_ref,
            self.period,
            self.train_lsb,
        )
        self.u_prev = u
        return hold(u, nstep)

    def state(self) -> dict[str, np.ndarray]:
        return {"u_prev": self.u_prev.copy()}
