"""Identification of the paper's conceptual joint model (3): J psi'' + g psi' = u."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ConceptualFit:
    """Least-squares fit of model (3) to one joint's response.

    J_per_unit: coefficient J of eq. (3) (s^2/rad per unit valve current).
    g_per_unit: coefficient g of eq. (3) (s/rad per unit valve current); 1/g is the
        velocity gain of model (5), rad/s per unit current.
    tau_s: J/g, the "time constant" the paper quotes (s).
    """

    J_per_unit: float
    g_per_unit: float

    @property
    def tau_s(self) -> float:
        return self.J_per_unit / self.g_per_unit

    @property
    def velocity_gain(self) -> float:
        return 1.0 / self.g_per_unit


def fit_conceptual_model(u: np.ndarray, qvel: np.ndarray, dt: float) -> ConceptualFit:
    """Fit J, g of eq. (3) from valve current u[k] held over step k and joint velocity qvel[k]
    at the end of step k (qvel[-1] of the step before is taken as 0: start at rest).

    Regresses u[k] on [(v[k]-v[k-1])/dt, (v[k]+v[k-1])/2] (trapezoidal), the discrete form
    of (3). Raises ValueError if the data cannot determine both coefficients.
    """
    u = np.asarray(u, dtype=float)
    v = np.concatenate([[0.0], np.asarray(qvel, dtype=float)])
    if u.shape != (len(v) - 1,):
        raise ValueError(f"u has shape {u.shape}, qvel has {len(v) - 1} samples")
    acc = np.diff(v) / dt
    vm = 0.5 * (v[1:] + v[:-1])
    a = np.column_stack([acc, vm])
    if np.linalg.matrix_rank(a) < 2:
        raise ValueError("response does not excite both terms of model (3)")
    (j, g), *_ = np.linalg.lstsq(a, u, rcond=None)
    return ConceptualFit(float(j), float(g))


def rise_time_63(qvel: np.ndarray, dt: float, steady: float) -> float:
    """Time (s) for a step response to first reach 63.2% of its steady value."""
    ratio = np.asarray(qvel) / steady
    idx = np.flatnonzero(ratio >= 1.0 - np.exp(-1.0))
    if idx.size == 0:
        raise ValueError("response never reaches 63% of the steady value")
    return float((idx[0] + 1) * dt)
