"""Case (ii) of section 4: law (24) with the adaptive gain (23), and `fixed_p`, the same law
without adaptation.

(24)  u(t + tau) = K_p(t) [r(t + dt) - psi(t)] / dt,  0 < tau <= dt   (printed "/t" is "/dt")
(23)  K_p(t + dt) = K_p(t) + gamma K_p(t) sgn eps(t),  eps(t) = r(t) - psi(t)

K_p (unit valve current per rad/s) is the inverse of the joint's velocity gain 1/g of
model (5): with K_p = g the joint lands on r(t + dt). As printed, (23) raises K_p whenever
the joint is behind in the positive sense. For a joint commanded to move in the negative
direction a lagging joint has eps < 0, and (23) lowers the gain: the wrong way. The
gradient of the one-step error e(t+dt) = d - G K_p d / dt with respect to K_p is
-(G/dt) d, with d = r(t+dt) - psi(t) the commanded displacement, so descent on e^2/2 moves
K_p along sgn(eps) sgn(d). That direction-aware form is the default; `literal_sign = true`
gives the printed form.
"""

from __future__ import annotations

import numpy as np

from .base import Controller, Param, hold, sgn

# 1/(nominal velocity gain), s per rad, of a law built without a plant. In a run the default
# is the selected plant's own figure (Param.nominal "kp": 1/mean of its +-0.3 step gains at
# `home` with the default payload, `Plant.nominal`; model README "Measured behaviour")
NOMINAL_KP = [0.72, 0.87, 0.79]
#: the factor on K_p that tuning searches (`Param.tune_scale`): a quarter to four times
#: the nominal 1/g, the same for every gain of section 4
GAIN_SCALE = (0.25, 4.0, True)


class FixedP(Controller):
    """Law (24) with a constant gain: the paper's law without adaptation."""

    name = "fixed_p"
    preview = 1
    state_units = {"kp": "unit current per rad/s"}
    params = {
        "kp": Param(
            NOMINAL_KP,
            "gain K_p of (24) (unit current per rad/s); default the plant's nominal 1/g",
            nominal=("kp", 1.0),
            tune_scale=GAIN_SCALE,
        )
    }

    def reset(self, nsim: int) -> None:
        super().reset(nsim)
        self.kp = np.array(self.per_channel("kp"), dtype=float)

    def _law(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        # eq. (24)
        return hold(self.kp * (ref[..., 1] - psi) / self.period, nstep)

    def state(self) -> dict[str, np.ndarray]:
        return {"kp": self.kp.copy()}


class SampledProportional(FixedP):
    """Case (ii): law (24) with adaptation (23)."""

    name = "sampled_proportional"
    params = {
        "kp": Param(
            NOMINAL_KP,
            "initial gain K_p(t0) of (24) (unit current per rad/s); default the plant's "
            "nominal 1/g",
            nominal=("kp", 1.0),
            tune_scale=GAIN_SCALE,
        ),
        "gamma": Param(
            0.05, "adaptation step gamma of (23) (dimensionless, > 0)", tune=(0.005, 0.5, True)
        ),
        "literal_sign": Param(
            False, "use sgn eps as printed in (23) instead of sgn(eps) sgn(d)", kind="bool"
        ),
        "deadband_lsb": Param(
            0.5,
            "no adaptation while |eps| < deadband (encoder LSBs); 0.5 computes eps in whole "
            "encoder counts, as a microprocessor implementation of (23) does (sgn 0 = 0)",
            positive=False,
        ),
        "kp_min_ratio": Param(0.2, "lower bound of K_p as a fraction of the initial K_p"),
        "kp_max_ratio": Param(5.0, "upper bound of K_p as a multiple of the initial K_p"),
    }

    def reset(self, nsim: int) -> None:
        super().reset(nsim)
        self.kp0 = self.kp.copy()
        self.last_d = np.zeros_like(self.kp)  # commanded displacement of the last interval
        self.started = False
        # constant over the run: computed once, not per interval
        self._band = self.per_channel("deadband_lsb") * self.lsb
        self._gamma = self.per_channel("gamma")
        self._lo = self.kp0 * self.per_channel("kp_min_ratio")
        self._hi = self.kp0 * self.per_channel("kp_max_ratio")

    def _adapt(self, eps: np.ndarray) -> None:
        # eq. (23), with the sign choice documented above
        band = self._band
        s = np.where(np.abs(eps) < band, 0.0, sgn(eps))
        if not self.values["literal_sign"]:
            # a displacement below one count carries no information on K_p (gradient ~ d)
            s = s * np.where(np.abs(self.last_d) < band, 0.0, sgn(self.last_d))
        kp = self.kp + self._gamma * self.kp * s
        self.kp = np.minimum(np.maximum(kp, self._lo), self._hi)  # np.clip, without its checks

    def _law(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        if self.started:  # eps(t) judges the gain used over the last interval
            self._adapt(ref[..., 0] - psi)
        self.started = True
        d = ref[..., 1] - psi
        self.last_d = d
        return hold(self.kp * d / self.period, nstep)
