"""Baselines a control engineer expects beside the decentralised laws, both centralised:
they use the arm's full rigid-body model (the engine's `attach`, `needs_model`), which the
paper's decentralised laws avoid. Run "analog" at the physics rate.

computed_torque   u = M(q) (r'' + K_d (r' - psi') + K_p (r - psi)) + c(q, q') + g(q)
                  + the model's viscous and Coulomb joint friction (mj_inverse with
                  frictionloss; the nominal model: rated payload rigidly held; in psi)
pd_gravity        u = K_p (r - psi) - K_v psi' + g(q)      (law (6) plus gravity)
"""

from __future__ import annotations

from .base import ContinuousController, Param, reference_rates
from .mrac import _kp0, _kv0


class _ModelBased(ContinuousController):
    needs_model = True
    nstate = 1  # the velocity filter

    def __init__(self, period, njoint, lsb, **params):
        super().__init__(period, njoint, lsb, **params)
        self.uses_velocity = bool(self.values["tachometer"])
        self.velocity = None

    def initial_state(self, psi, ref):
        return psi[..., None].copy()

    def _v(self, x, psi):
        if self.uses_velocity:
            return self.velocity
        return (psi - x[..., 0]) / self.values["t_filter"]

    def updfcn(self, t, x, psi, ref):
        return (psi[..., None] - x) / self.values["t_filter"]


class ComputedTorque(_ModelBased):
    """Computed torque with the nominal model; r' and r'' from the reference samples
    r(t_k), r(t_k + dt), r(t_k + 2 dt) (second-order one-sided differences)."""

    name = "computed_torque"
    preview = 2
    params = {
        "wn": Param(
            20.0,
            "closed-loop natural frequency of the error dynamics (rad/s)",
            tune=(5.0, 100.0, True),
        ),
        "zeta": Param(1.0, "closed-loop damping ratio", tune=(0.5, 2.0, True)),
        "tachometer": Param(True, "velocity from the tachometer (else a filtered encoder)", "bool"),
        "t_filter": Param(0.005, "velocity filter time constant (s), without tachometer"),
    }

    def outfcn(self, t, x, psi, ref):
        r0 = ref[..., 0]
        rd, rdd = reference_rates(ref, self.period)
        wn, zeta = self.per_channel("wn"), self.per_channel("zeta")
        v = self._v(x, psi)
        acc = rdd + 2.0 * zeta * wn * (rd - v) + wn**2 * (r0 - psi)
        return self.dynamics.inverse(psi, v, acc)


class PDGravity(_ModelBased):
    """Law (6) with fixed gains plus the nominal model's gravity torque."""

    name = "pd_gravity"
    params = {
        "kp": Param(
            _kp0(),
            "K_p (peak command per rad); default that of pd_fixed",
            tune_scale=(0.25, 4.0, True),
        ),
        "kv": Param(
            _kv0(),
            "K_v (peak command per rad/s); default that of pd_fixed",
            tune_scale=(0.25, 4.0, True),
        ),
        "tachometer": Param(True, "velocity from the tachometer (else a filtered encoder)", "bool"),
        "t_filter": Param(0.005, "velocity filter time constant (s), without tachometer"),
    }

    def outfcn(self, t, x, psi, ref):
        v = self._v(x, psi)
        pd = self.per_channel("kp") * (ref[..., 0] - psi) - self.per_channel("kv") * v
        return pd + self.dynamics.gravity(psi)
