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


# --- identification along a path (`rimp-arm identify`) ------------------------------------


@dataclass
class PathIdentification:
    """Model (3) fitted in windows along a scenario's path, per joint.

    t_s: window centres (s); tau_s, gain: (nwin, 3) fitted J/g (s) and velocity gain 1/g
    (rad/s per unit current); dominance: RMS(g psi') / RMS(J psi'') over the run, (3,).
    """

    scenario: str
    window_s: float
    t_s: np.ndarray
    tau_s: np.ndarray
    gain: np.ndarray
    dominance: np.ndarray
    excitation: float
    joints: tuple[str, ...] = ()  # names of the columns (the plant's joints)

    def summary(self) -> dict:
        joints = self.joints or tuple(f"joint{j}" for j in range(self.gain.shape[1]))
        out = {
            "scenario": self.scenario,
            "window_s": self.window_s,
            "excitation_current": self.excitation,
            "joints": {},
        }
        for j, name in enumerate(joints):
            g = self.gain[:, j]
            ok = np.isfinite(g) & (g > 0)
            out["joints"][name] = {
                "tau_median_ms": float(np.nanmedian(self.tau_s[:, j]) * 1e3),
                "tau_max_ms": float(np.nanmax(self.tau_s[:, j]) * 1e3),
                "gain_min": float(g[ok].min()) if ok.any() else float("nan"),
                "gain_max": float(g[ok].max()) if ok.any() else float("nan"),
                "gain_variation": float(g[ok].max() / g[ok].min()) if ok.any() else float("nan"),
                "g_dominance": float(self.dominance[j]),
            }
        return out


def fit_window(u: np.ndarray, v: np.ndarray, v0: float, dt: float) -> ConceptualFit:
    """fit_conceptual_model for a window that starts at velocity v0 (rad/s)."""
    vv = np.concatenate([[v0], v])
    acc = np.diff(vv) / dt
    vm = 0.5 * (vv[1:] + vv[:-1])
    a = np.column_stack([acc, vm])
    (j, g), *_ = np.linalg.lstsq(a, u, rcond=None)
    return ConceptualFit(float(j), float(g))


def identify_path(
    u: np.ndarray,
    qvel: np.ndarray,
    dt: float,
    window_s: float = 0.5,
    scenario: str = "",
    excitation: float = 0.0,
    joints: tuple[str, ...] = (),
) -> PathIdentification:
    """Fit model (3) per joint in consecutive windows of a 1 kHz record.

    u, qvel: (nstep, 3) applied valve current and joint velocity after each step.
    """
    n = int(round(window_s / dt))
    nwin = len(u) // n
    tau = np.full((nwin, 3), np.nan)
    gain = np.full((nwin, 3), np.nan)
    num = np.zeros(3)
    den = np.zeros(3)
    for w in range(nwin):
        sl = slice(w * n, (w + 1) * n)
        for j in range(3):
            v0 = qvel[w * n - 1, j] if w else 0.0
            fit = fit_window(u[sl, j], qvel[sl, j], v0, dt)
            if fit.g_per_unit > 0:
                tau[w, j] = fit.tau_s
                gain[w, j] = fit.velocity_gain
            vv = np.concatenate([[v0], qvel[sl, j]])
            num[j] += ((fit.g_per_unit * 0.5 * (vv[1:] + vv[:-1])) ** 2).sum()
            den[j] += ((fit.J_per_unit * np.diff(vv) / dt) ** 2).sum()
    t = (np.arange(nwin) + 0.5) * window_s
    return PathIdentification(
        scenario, window_s, t, tau, gain, np.sqrt(num / den), excitation, tuple(joints)
    )
