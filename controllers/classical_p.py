"""classical_p: the industrial baseline, u(t + tau) = K [r(t) - psi(t)] (law (6) with
K_v = 0 and a constant gain), held over the sampling interval."""

from __future__ import annotations

import numpy as np

from .base import Controller, Param, hold
from .sampled_proportional import GAIN_SCALE


class ClassicalP(Controller):
    """Fixed-gain P on the sampled error, held over the interval (industrial baseline)."""

    name = "classical_p"
    preview = 0
    params = {
        "k": Param(
            [14.3, 17.4, 15.8],
            "proportional gain K (unit valve current per rad); default: deadbeat for the "
            "plant's nominal velocity gains at the default 50 ms period, K = 1/(G dt)",
            # K = K_p / dt with K_p = 1/G the plant's measured figure, as fixed_p's gain
            nominal=("kp", 1.0 / Controller.default_period),
            tune_scale=GAIN_SCALE,
        ),
    }

    def _law(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        return hold(self.per_channel("k") * (ref[..., 0] - psi), nstep)
