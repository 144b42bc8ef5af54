"""Case (iii) of section 4: the table law (25) with the one-entry update (26).

(25) u(t + tau) = u^(l)(t)  if  l dpsi <= r(t + dt) - psi(t) < (l + 1) dpsi,  0 < tau <= dt
(26) u^(l)(t + dt) = u^(l) + alpha u^(l) sgn(r(t) - psi(t))
         if  l dpsi <= r(t) - psi(t - dt) < (l + 1) dpsi,  else unchanged

dpsi is one encoder LSB. The table covers commanded displacements of -L..L LSB
(`range_lsb` = L; bins l = -L .. L-1, both directions). Entries start from a nominal gain:
u^(l) = K_p0 (l + 1/2) dpsi / dt, i.e. law (24) evaluated at the bin centre. Outside the
table the command extrapolates the outermost entry proportionally,
u = u^(edge) d / d_edge (d_edge its bin centre), and nothing is updated: the joint is then
moving faster than the table was sized for, which the metrics flag as saturation.

Only the entry used in the last interval is updated, once per sample: the rule is slow,
as the paper says. The sign of (26) has the same problem as (23) for negative
displacements (there u^(l) < 0, and as printed a lagging joint shrinks |u^(l)|); the default
multiplies by sgn of the displacement, `literal_sign = true` gives the printed form.
Errors are judged in whole encoder counts (`deadband_lsb`, as in (23)).
"""

from __future__ import annotations

import numpy as np

from .base import Controller, Param, hold, sgn
from .sampled_proportional import GAIN_SCALE, NOMINAL_KP


class SampledTable(Controller):
    """Case (iii): table of control values (25) with update (26)."""

    name = "sampled_table"
    preview = 1
    state_units = {"kp": "unit current per rad/s", "table_change": "mean |u/u0 - 1|"}
    params = {
        "kp": Param(
            NOMINAL_KP,
            "nominal gain K_p0 initialising the table (current per rad/s); default the "
            "plant's nominal 1/g",
            nominal=("kp", 1.0),
            tune_scale=GAIN_SCALE,
        ),
        "alpha": Param(
            0.1, "update step alpha of (26) (dimensionless, > 0)", tune=(0.01, 1.0, True)
        ),
        "range_lsb": Param(
            64.0,
            "table covers |r(t+dt) - psi(t)| < range_lsb LSB (a whole number, 1..4096)",
            per_joint=False,
            hi=4096,
            integer=True,
        ),
        "literal_sign": Param(False, "use sgn eps as printed in (26)", kind="bool"),
        "deadband_lsb": Param(
            0.5, "no update while |eps| < deadband (encoder LSBs)", positive=False
        ),
        "entry_min_ratio": Param(0.2, "entries stay within this fraction of their initial value"),
        "entry_max_ratio": Param(5.0, "entries stay within this multiple of their initial value"),
    }

    def reset(self, nsim: int) -> None:
        super().reset(nsim)
        self.nbin = int(round(self.values["range_lsb"]))
        if self.nbin < 1:
            raise ValueError("range_lsb must be >= 1")
        centres = (np.arange(-self.nbin, self.nbin) + 0.5) * self.lsb  # (2L,)
        kp0 = np.broadcast_to(self.values["kp"], (self.njoint,))
        # table[s, j, b]: entry u^(l) of bin b = l + L
        self.table0 = kp0[:, None] * centres[None, :] / self.period
        self.table = np.broadcast_to(self.table0, (nsim, self.njoint, 2 * self.nbin)).copy()
        self.last_bin = np.full((nsim, self.njoint), -1)  # -1: outside the table / none yet
        self.last_d = np.zeros((nsim, self.njoint))

    def bin_of(self, d: np.ndarray) -> np.ndarray:
        """Table index b = l + L of displacements d (rad); -1 outside the table."""
        ell = np.floor(d / self.lsb).astype(int)
        b = ell + self.nbin
        return np.where((b >= 0) & (b < 2 * self.nbin), b, -1)

    def _update(self, eps: np.ndarray) -> None:
        # eq. (26): only the entry used over the last interval
        band = self.per_channel("deadband_lsb") * self.lsb
        s = np.where(np.abs(eps) < band, 0.0, sgn(eps))
        if not self.values["literal_sign"]:
            s = s * sgn(self.last_d)
        ii, jj = np.nonzero(self.last_bin >= 0)
        bb = self.last_bin[ii, jj]
        alpha = self.per_channel("alpha")[ii, jj]
        u = self.table[ii, jj, bb]
        new = u + alpha * u * s[ii, jj]
        base = self.table0[jj, bb]
        lo = np.minimum(
            base * self.per_channel("entry_min_ratio")[ii, jj],
            base * self.per_channel("entry_max_ratio")[ii, jj],
        )
        hi = np.maximum(
            base * self.per_channel("entry_min_ratio")[ii, jj],
            base * self.per_channel("entry_max_ratio")[ii, jj],
        )
        self.table[ii, jj, bb] = np.clip(new, lo, hi)

    def command(self, d: np.ndarray) -> np.ndarray:
        """Valve current (25) for commanded displacements d (rad), (nsim, njoint)."""
        b = self.bin_of(d)
        inside = b >= 0
        u = np.take_along_axis(self.table, np.where(inside, b, 0)[..., None], axis=2)[..., 0]
        # outside: proportional extrapolation of the outermost entry
        edge = np.where(d >= 0, 2 * self.nbin - 1, 0)
        u_edge = np.take_along_axis(self.table, edge[..., None], axis=2)[..., 0]
        d_edge = (edge - self.nbin + 0.5) * self.lsb
        return np.where(inside, u, u_edge * d / d_edge)

    def _law(self, psi: np.ndarray, ref: np.ndarray, nstep: int) -> np.ndarray:
        self._update(ref[..., 0] - psi)
        d = ref[..., 1] - psi
        u = self.command(d)
        self.last_bin = self.bin_of(d)
        self.last_d = d
        return hold(u, nstep)

    def state(self) -> dict[str, np.ndarray]:
        """Effective gain of the entry in use (u^(l) dt / bin centre, current per rad/s)
        and how far the table has moved from its initial values (mean |ratio - 1|)."""
        b = np.maximum(self.last_bin, 0)
        u = np.take_along_axis(self.table, b[..., None], axis=2)[..., 0]
        centre = (b - self.nbin + 0.5) * self.lsb
        kp_eff = np.where(self.last_bin >= 0, u * self.period / centre, np.nan)
        change = np.abs(self.table / self.table0[None] - 1.0).mean(axis=2)
        return {"kp": kp_eff, "table_change": change}
