"""Case (i) of section 4: the piecewise-linear velocity profile (22a, b) with the adaptive
gain (23).

(22a) u(t + tau) = K_p [V1 + 2 (V2 - V1) tau / dt],               0 < tau <= dt/2
(22b) u(t + tau) = K_p [V2 + 2 (V3 - V2) (tau / dt - 1/2)],       dt/2 < tau <= dt
      (printed "(tau/dt - dt/2)"; the term is (tau/dt - 1/2), or the profile jumps at dt/2)
      V3 = [r(t + 2 dt) - psi(t)] / (2 dt),  V2 = 2 [r(t + dt) - psi(t)] / dt - (V1 + V3) / 2
so that the area under V over the interval is r(t + dt) - psi(t) (the joint lands on
r(t + dt) if K_p is the inverse velocity gain of model (5)), with smooth velocity changes.

V1 = dpsi/dt(t). The encoder gives positions only; a backward difference of two readings
50 ms apart is the mean velocity of the last interval, 25 ms old and, at the end of a
ramp, quite wrong. The joint is a fast flow source (model (5), time constants of 1-2 ms
against dt = 50 ms), so at t it moves at the velocity this controller commanded for t:
the V3 of the previous interval. That is the default (`v1_source = "command"`);
`v1_source = "difference"` uses [psi(t) - psi(t - dt)] / dt instead.
"""

from __future__ import annotations

import numpy as np

from .base import Param
from .sampled_proportional import SampledProportional


class SampledVelocityProfile(SampledProportional):
    """Case (i): velocity profile (22a, b) with adaptation (23)."""

    name = "sampled_velocity_profile"
    preview = 2
    params = {
        **SampledProportional.params,
        "v1_difference": Param(
            False,
            "V1 from the last two encoder readings instead of the last commanded V3",
            kind="bool",
        ),
    }

    def reset(self, nsim: int) -> None:
        super().reset(nsim)
        self.v3_prev = np.zeros_like(self.kp)  # start at rest: V1 = 0
        self.psi_prev: np.ndarray | None = None

    def profile(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        """Velocity profile V(tau) (rad/s) of (22) at the physics-step midpoints,
        (nsim, nstep, njoint); u = K_p V."""
        dt = self.period
        if self.values["v1_difference"] and self.psi_prev is not None:
            v1 = (psi - self.psi_prev) / dt
        else:
            v1 = self.v3_prev
        v3 = (ref[..., 2] - psi) / (2 * dt)
        v2 = 2 * (ref[..., 1] - psi) / dt - 0.5 * (v1 + v3)
        # midpoints of the physics steps: the piecewise-linear profile's area is then exact
        tau = (np.arange(nstep) + 0.5) / nstep  # tau / dt
        first = tau <= 0.5
        s = tau[None, :, None]
        v = np.where(
            first[None, :, None],
            v1[:, None, :] + 2 * (v2 - v1)[:, None, :] * s,  # (22a)
            v2[:, None, :] + 2 * (v3 - v2)[:, None, :] * (s - 0.5),  # (22b), corrected
        )
        self.v3_prev = v3
        self.psi_prev = psi.copy()
        return v

    def _law(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        if self.started:
            self._adapt(ref[..., 0] - psi)  # eq. (23)
        self.started = True
        self.last_d = ref[..., 1] - psi
        return self.kp[:, None, :] * self.profile(psi, ref, nstep)
