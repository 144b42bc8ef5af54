"""The model-reference laws of the paper's sections 2-3, per joint (decentralised), run
"analog" at the physics rate on the `ContinuousController` base (forward Euler).

Joint model (4): J(t) psi'' = u. Control law (6):

(6)   u = K_p (r - psi) - K_v dpsi/dt = -K^T omega,   K = [K_p, K_v]^T,
      omega = [psi - r, dpsi/dt]^T

Reference model (7):  a y'' + b y' + y = r. With e = y - psi and xi = [e, e']^T the error
obeys (9) xi' = A_M xi + d omega^T (K/J - phi_0), phi_0 = [1/a, b/a]^T, d = [0, 1]^T,
A_M = [[0, 1], [-1/a, -b/a]]. The laws differ in how K is adjusted:

  pd_fixed            K' = 0 (law (6) with the initial gains)
  mrac_dubowsky       (12)-(13): gradient of f = (q0 e + q1 e')^2 / 2 with the sensitivity
                      functions u = de/da, w = de/db of the reference model
  mrac_sensitivity    (16) + (19): the sensitivity matrix A = dxi/dz, driven by omega
  mrac_lyapunov       (20)
  mrac_spr            (21): K' = -Gamma omega h^T xi, h with G(s) = h^T (sI - A_M)^-1 d SPR
  mrac_spr_integral   law (6) with integral feedback and the rule (21) on the augmented
                      error system (derived in `MracSPRIntegral`)

Units: psi, r, y in rad (of psi: the motor-shaft angle on the electric arm); u normalised
to the peak command (1 = the motor's peak torque), so J is in (normalised command) s^2/rad,
K_p in 1/rad, K_v in s/rad. Velocity dpsi/dt: a tachometer (`tachometer = true`, the
engine's `observe`) or the encoder reading through a first-order filter of time constant
`t_filter`.

Saturation (`anti_windup`, on by default; not in the paper, whose proofs assume an
unbounded u): the drive delivers sat(u) = u + du, |sat(u)| <= 1, so with J psi'' = sat(u)
the error system (9) becomes xi' = A_M xi + d (omega^T (K/J - phi_0) - du/J). Adapting on
this xi winds the gains up while the drive is at its limit: the error du/J is read as a
gain error (measured: (21) from K(0) = 0.5 K* drives the waist's K_p to 22.7 K*).
  "augmented"  the augmented error of Karason & Annaswamy (IEEE TAC 39(11), 1994, "Adaptive
               control in the presence of input constraints"): an auxiliary state
               xi_d' = A_M xi_d - d du / J_nom, and every rule adapts on eps = xi - xi_d,
               which obeys the unconstrained error system (9) when J_nom = J (their
               adapted 1/J is replaced by the nominal `j_nom`); the control (6) is unchanged
  "freeze"     conditional updating: K' = 0 while the drive is at its limit (Astrom &
               Wittenmark, Adaptive Control, 2nd ed. 1995, ch. 11, "Practical issues")
  "off"        the paper's rules as printed.
Robust modifications (Ioannou & Sun 1996, ch. 8), all off by default as in the paper:
sigma-modification K' -= sigma (K - K(0)); projection of each gain onto [0, max]
(`kp_max`, `kv_max`, `ki_max`; 0 = no bound); a dead zone (no adaptation while |e| <=
`dead_zone` rad).

Prefilter (`prefilter`, off by default as in the paper): model (7) lags r by about b r'
by design, so its output y (and psi with it) follows r - b r' + ..., not r. With the
prefilter the model and law (6) take r_m = r + b r' + a r'' instead of r (r', r'' from
the reference samples r(t_k + dt), r(t_k + 2 dt)), so that y = r exactly for a smooth r
(a y'' + b y' + y = a r'' + b r' + r); the integral law's integrators keep r. Every law
exposes the reference-model output as internal `y` and its gains `kp`, `kv` (and `ki`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.polynomial import polynomial as P

from .base import ContinuousController, Param, clip_command, reference_rates

#: reference model (7) defaults: natural frequency 20 rad/s, critically damped
A_DEFAULT_S2 = 1.0 / 20.0**2
B_DEFAULT_S = 2.0 / 20.0
#: J_i / peak torque at `home` with the rated 2.5 kg payload ((normalised) s^2/rad): the
#: electric arm's model README, "Rotor-side inertia"; K(0) = J phi_0 matches model (7)
J_NOMINAL = (1.78e-3, 6.50e-4, 6.36e-4)


def _kp0() -> list[float]:
    return [round(j / A_DEFAULT_S2, 4) for j in J_NOMINAL]


def _kv0() -> list[float]:
    return [round(j * B_DEFAULT_S / A_DEFAULT_S2, 5) for j in J_NOMINAL]


COMMON: dict[str, Param] = {
    "a": Param(A_DEFAULT_S2, "a of the reference model (7) a y'' + b y' + y = r (s^2)"),
    "b": Param(B_DEFAULT_S, "b of the reference model (7) (s)"),
    "kp": Param(_kp0(), "initial K_p of (6) (peak command per rad); default J_nominal / a"),
    "kv": Param(_kv0(), "initial K_v of (6) (peak command per rad/s); default J_nominal b / a"),
    "tachometer": Param(True, "velocity from the tachometer (else a filtered encoder)", "bool"),
    "t_filter": Param(0.005, "velocity filter time constant (s), without tachometer"),
    "sigma": Param(0.0, "sigma-modification K' -= sigma (K - K(0)) (1/s); 0 = off", positive=False),
    "kp_max": Param(0.0, "projection of K_p onto [0, kp_max]; 0 = off", positive=False),
    "kv_max": Param(0.0, "projection of K_v onto [0, kv_max]; 0 = off", positive=False),
    "dead_zone": Param(0.0, "no adaptation while |e| <= dead_zone (rad); 0 = off", positive=False),
    "anti_windup": Param(
        "freeze",
        "adaptation while the drive saturates: freeze (no update at the limit), augmented "
        "(Karason & Annaswamy 1994) or off (the paper's rules as printed)",
        "choice",
        per_joint=False,
        choices=("freeze", "augmented", "off"),
    ),
    "j_nom": Param(
        0.0,
        "nominal J of model (4) for anti_windup = augmented ((-) s^2/rad); 0 = K_p(0) a, "
        "the J the initial gains match",
        positive=False,
    ),
    "prefilter": Param(
        False, "model (7) and law (6) take r_m = r + b r' + a r'' (y follows r)", "bool"
    ),
}
#: the parameters of adaptation only (a law with fixed gains has none of them)
ADAPTATION_KEYS = ("sigma", "kp_max", "kv_max", "dead_zone", "anti_windup", "j_nom")


def law6(k: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(6): u = -K^T omega = K_p (r - psi) - K_v psi' [+ K_i int(r - psi)], (...,)."""
    return -(k * omega).sum(-1)


def lyapunov_p(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """P = P^T > 0 with A_M^T P + P A_M = -I for A_M of (9), in closed form: (..., 2, 2)."""
    alpha, beta = 1.0 / np.asarray(a, float), np.asarray(b, float) / np.asarray(a, float)
    p2 = 1.0 / (2.0 * alpha)
    p3 = (p2 + 0.5) / beta
    p1 = alpha * p3 + beta * p2
    return np.stack([np.stack([p1, p2], -1), np.stack([p2, p3], -1)], -2)


def is_spr(num: np.ndarray, den: np.ndarray) -> bool:
    """Whether G(s) = num(s)/den(s) (coefficients, highest power first) is strictly
    positive real: den Hurwitz, Re G(jw) > 0 for every real w, and for relative degree 1
    lim_{w->inf} w^2 Re G(jw) > 0 (Ioannou & Sun 1996, Lemma 3.5.4)."""
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    if num.size == 0 or den.size == 0:
        return False
    if den.size > 1 and np.any(np.roots(den).real >= 0.0):
        return False
    n, rel = len(den) - 1, len(den) - len(num)
    if rel not in (0, 1) or num[0] / den[0] <= 0.0:
        return False

    def at_jw(poly: np.ndarray, sign: float) -> np.ndarray:  # poly(sign j w), low to high in w
        return np.array([c * (sign * 1j) ** k for k, c in enumerate(poly[::-1])])

    # Re G(jw) |den(jw)|^2 = Re[num(jw) den(-jw)] = p(x), x = w^2 (its odd powers vanish)
    prod = P.polymul(at_jw(num, 1.0), at_jw(den, -1.0)).real
    k = n - rel  # the degree p must have: w^2 Re G -> p_k > 0 (rel 1), Re G(j inf) > 0 (rel 0)
    px = np.zeros(k + 1)
    even = prod[::2][: k + 1]
    px[: len(even)] = even
    scale = np.abs(px).max()
    if px[0] <= 1e-12 * scale or px[k] <= 1e-12 * scale:
        return False
    # p > 0 on x >= 0: p(0) > 0, p_k > 0 and p > 0 at every real critical point x >= 0 (a
    # root where p only touches 0 is a critical point, found reliably unlike a double root)
    if k >= 2:
        for xc in P.polyroots(P.polyder(px)):
            if abs(xc.imag) <= 1e-6 * (1.0 + abs(xc)) and xc.real >= 0.0:
                x = xc.real
                if P.polyval(x, px) <= 1e-12 * P.polyval(x, np.abs(px)):
                    return False
    return True


class ModelReferenceLaw(ContinuousController):
    """Law (6) with the reference model (7) and a gain adjustment `adapt` (K' of a
    subclass). State per joint: y, y', K, the velocity filter, the law's own states."""

    params: ClassVar[Mapping[str, Param]] = COMMON
    state_units = {"y": "rad", "kp": "1/rad", "kv": "s/rad"}
    integral: ClassVar[bool] = False
    nextra: ClassVar[int] = 0  # the law's own states

    def __init__(self, period: float, njoint: int, lsb: float, **params: Any) -> None:
        super().__init__(period, njoint, lsb, **params)
        self.uses_velocity = bool(self.values["tachometer"])
        self.velocity: np.ndarray | None = None
        nk = 3 if self.integral else 2
        self.nk = nk
        # layout: y, y', [sigma_y], K (nk), filtered psi, [sigma, int e], extra
        self.iy = 0
        self.isy = 2
        self.ik = 3 if self.integral else 2
        self.if_ = self.ik + nk
        self.isig = self.if_ + 1
        self.ix = self.isig + (2 if self.integral else 0)
        self.iaw = self.ix + self.nextra  # xi_d of anti_windup = "augmented" (nk)
        self.nstate = self.iaw + nk
        self.anti_windup = self.values.get("anti_windup", "off")
        # instance attribute: the engine gives this many reference samples beyond r(t_k)
        self.preview = 2 if self.values.get("prefilter", False) else 0

    @classmethod
    def start_values(cls, mismatch: float) -> dict[str, Any]:
        """Parameters that start the law at K(0) = mismatch x K* (the defaults are K* at
        `home`, J_nominal phi_0), and the augmented error's J at the plant's nominal: from
        K(0) = 0.5 K* the law's default K_p(0) a would be half the inertia."""
        keys = ("kp", "kv", "ki") if cls.integral else ("kp", "kv")
        out: dict[str, Any] = {k: [mismatch * v for v in cls.params[k].default] for k in keys}
        if "j_nom" in cls.params:
            out["j_nom"] = list(J_NOMINAL)
        return out

    # --- pieces ---------------------------------------------------------------

    def k0(self) -> np.ndarray:
        k = [self.per_channel("kp"), self.per_channel("kv")]
        if self.integral:
            k.append(self.per_channel("ki"))
        return np.stack(k, -1)

    def phi0(self) -> np.ndarray:
        a, b = self.per_channel("a"), self.per_channel("b")
        phi = [1.0 / a, b / a]
        if self.integral:
            phi.append(self.per_channel("a_i") / a)
        return np.stack(phi, -1)

    def _velocity(self, x: np.ndarray, psi: np.ndarray) -> np.ndarray:
        if self.uses_velocity:
            if self.velocity is None:
                raise RuntimeError(f"{self.name}: tachometer = true, but no velocity observed")
            return self.velocity
        return (psi - x[..., self.if_]) / self.values["t_filter"]

    def initial_state(self, psi: np.ndarray, ref: np.ndarray) -> np.ndarray:
        x = np.zeros((*psi.shape, self.nstate))
        x[..., self.iy] = psi  # the model starts where the joint is, at rest
        x[..., self.ik : self.ik + self.nk] = self.k0()
        x[..., self.if_] = psi
        return x

    def signals(self, x: np.ndarray, psi: np.ndarray, ref: np.ndarray) -> dict[str, np.ndarray]:
        """r, v, y, y', y'' of (7), e, e', omega (..., nk), xi (..., nk) at (x, psi)."""
        r = ref[..., 0]
        a, b = self.per_channel("a"), self.per_channel("b")
        rm = r
        if self.preview:  # the prefilter
            rd, rdd = reference_rates(ref, self.period)
            rm = r + b * rd + a * rdd
        v = self._velocity(x, psi)
        y, yd = x[..., self.iy], x[..., self.iy + 1]
        e, ed = y - psi, yd - v
        if self.integral:
            # model (7) with integral action: a y'' + b y' + y - a_i int(r - y) = r
            sigma_y, sigma, int_e = x[..., self.isy], x[..., self.isig], x[..., self.isig + 1]
            ydd = (rm - y - b * yd + self.per_channel("a_i") * sigma_y) / a
            omega = np.stack([psi - rm, v, -sigma], -1)
            xi = np.stack([int_e, e, ed], -1)
        else:
            ydd = (rm - y - b * yd) / a  # (7)
            omega = np.stack([psi - rm, v], -1)
            xi = np.stack([e, ed], -1)
        return {"r": r, "v": v, "y": y, "yd": yd, "ydd": ydd, "e": e, "ed": ed,
                "omega": omega, "xi": xi}  # fmt: skip

    def a_m(self, z: np.ndarray) -> np.ndarray:
        """A_M z for the error system (9) (or its integral form), z (..., nk)."""
        a, b = self.per_channel("a"), self.per_channel("b")
        last = -z[..., -2] / a - (b / a) * z[..., -1]
        if self.integral:
            last = last - (self.per_channel("a_i") / a) * z[..., 0]
        return np.concatenate([z[..., 1:], last[..., None]], -1)

    def _saturation(self, x, k, s):
        """(the signals the rule adapts on, saturated?, d xi_d/dt) under `anti_windup`."""
        u = law6(k, s["omega"])  # before the drive's limit
        du = clip_command(u) - u
        xi_d = x[..., self.iaw : self.iaw + self.nk]
        if self.anti_windup != "augmented":
            return s, du != 0.0, np.zeros_like(xi_d)
        j_nom = self.per_channel("j_nom")
        j_nom = np.where(j_nom > 0.0, j_nom, self.per_channel("kp") * self.per_channel("a"))
        dxi_d = self.a_m(xi_d)
        dxi_d[..., -1] -= du / j_nom
        eps = s["xi"] - xi_d
        return {**s, "xi": eps, "e": eps[..., -2], "ed": eps[..., -1]}, du != 0.0, dxi_d

    def adapt(self, x: np.ndarray, k: np.ndarray, s: Mapping[str, np.ndarray]) -> np.ndarray:
        """K' (..., nk); a law with extra states gives their derivatives in `extra_dot`."""
        return np.zeros_like(k)

    def extra_dot(self, x: np.ndarray, s: Mapping[str, np.ndarray]) -> np.ndarray | None:
        return None

    # --- NonlinearIOSystem ---------------------------------------------------------

    def updfcn(self, t, x, psi, ref):
        s = self.signals(x, psi, ref)
        k = x[..., self.ik : self.ik + self.nk]
        dx = np.zeros_like(x)
        dx[..., self.iy] = s["yd"]
        dx[..., self.iy + 1] = s["ydd"]
        sa, saturated, dxi_d = self._saturation(x, k, s)
        dk = self.adapt(x, k, sa)
        if self.anti_windup == "freeze":
            dk = np.where(saturated[..., None], 0.0, dk)
        if "sigma" in self.values and np.any(self.values["sigma"]):
            dk = dk - self.per_channel("sigma")[..., None] * (k - self.k0())
        if "dead_zone" in self.values and np.any(self.values["dead_zone"]):
            inside = np.abs(sa["e"]) <= self.per_channel("dead_zone")
            dk = np.where(inside[..., None], 0.0, dk)
        dx[..., self.ik : self.ik + self.nk] = dk
        dx[..., self.iaw : self.iaw + self.nk] = dxi_d
        dx[..., self.if_] = (psi - x[..., self.if_]) / self.values["t_filter"]
        if self.integral:
            dx[..., self.isy] = s["r"] - s["y"]
            dx[..., self.isig] = s["r"] - psi
            dx[..., self.isig + 1] = s["e"]
        extra = self.extra_dot(x, s)
        if extra is not None:
            dx[..., self.ix : self.iaw] = extra
        return dx

    def outfcn(self, t, x, psi, ref):
        return law6(x[..., self.ik : self.ik + self.nk], self.signals(x, psi, ref)["omega"])

    def project(self, x: np.ndarray) -> np.ndarray:
        keys = ["kp_max", "kv_max"] + (["ki_max"] if self.integral else [])
        for i, key in enumerate(keys):
            if key not in self.values or not np.any(self.values[key]):
                continue
            hi = self.per_channel(key)
            j = self.ik + i
            bounded = np.clip(x[..., j], 0.0, np.where(hi > 0, hi, np.inf))
            x[..., j] = np.where(hi > 0, bounded, x[..., j])
        return x

    def state(self) -> dict[str, np.ndarray]:
        if self.x is None:
            return {}
        out = {
            "y": self.x[..., self.iy],
            "kp": self.x[..., self.ik],
            "kv": self.x[..., self.ik + 1],
        }
        if self.integral:
            out["ki"] = self.x[..., self.ik + 2]
        return out


class PDFixed(ModelReferenceLaw):
    """Law (6) with fixed gains K(0); the reference model (7) runs alongside so that
    e = y - psi compares with the adaptive laws."""

    name = "pd_fixed"
    params = {k: v for k, v in COMMON.items() if k not in ADAPTATION_KEYS}

    def updfcn(self, t, x, psi, ref):
        dx = super().updfcn(t, x, psi, ref)
        dx[..., self.ik : self.ik + self.nk] = 0.0
        return dx


class MracDubowsky(ModelReferenceLaw):
    """(12)-(13), Dubowsky & DesForges (1979):

    (12)  K_p' = -(K_p / a) (q0 e + q1 e') (q0 u + q1 u')
          K_v' = [K_p (q0 w + q1 w') - (K_v / a) (q0 u + q1 u')] (q0 e + q1 e')
    (13)  a u'' + b u' + u = -y'',   a w'' + b w' + w = -y'

    u = de/da and w = de/db are driven by the reference model only: they do not see psi."""

    name = "mrac_dubowsky"
    params = {
        **COMMON,
        # larger q0 drive the elbow's K_p to 0 or the shoulder's to 1e9 on the bundled paths
        # (README, "Section 3"): (12) is a gradient rule without a stability proof
        "q0": Param(
            0.003,
            "q0 of the error function (10) f = (q0 e + q1 e')^2 / 2 (1/rad)",
            tune=(1e-4, 1.0, True),
        ),
        "q1": Param(0.0003, "q1 of (10) (s/rad)", tune=(1e-5, 0.1, True)),
    }
    nextra = 4  # u, u', w, w'

    def adapt(self, x, k, s):
        q0, q1, a = self.per_channel("q0"), self.per_channel("q1"), self.per_channel("a")
        u, ud, w, wd = (x[..., self.ix + i] for i in range(4))
        se = q0 * s["e"] + q1 * s["ed"]
        su = q0 * u + q1 * ud
        sw = q0 * w + q1 * wd
        kp, kv = k[..., 0], k[..., 1]
        return np.stack([-(kp / a) * se * su, (kp * sw - (kv / a) * su) * se], -1)

    def extra_dot(self, x, s):
        a, b = self.per_channel("a"), self.per_channel("b")
        u, ud, w, wd = (x[..., self.ix + i] for i in range(4))
        udd = (-s["ydd"] - b * ud - u) / a  # (13)
        wdd = (-s["yd"] - b * wd - w) / a
        return np.stack([ud, udd, wd, wdd], -1)


class MracSensitivity(ModelReferenceLaw):
    """(16) + (19):

    (16)  A' = A_M A + d omega^T          (A = dxi/dz, 2 x 2)
    (19)  K' = -c ||phi_0||^-2 (K^T phi_0) A^T P xi

    P = P^T > 0 solves A_M^T P + P A_M = -I (`lyapunov_p`). A starts at 0."""

    name = "mrac_sensitivity"
    params = {
        **COMMON,
        "c": Param(1000.0, "adaptation gain c > 0 of (17), (19)", tune=(10.0, 1e6, True)),
    }
    nextra = 4  # A row-major

    def _p(self) -> np.ndarray:
        return lyapunov_p(self.per_channel("a"), self.per_channel("b"))

    def adapt(self, x, k, s):
        phi = self.phi0()
        amat = x[..., self.ix : self.ix + 4].reshape(*x.shape[:-1], 2, 2)
        p_xi = np.einsum("...ij,...j->...i", self._p(), s["xi"])
        at_p_xi = np.einsum("...ji,...j->...i", amat, p_xi)
        scale = self.per_channel("c") * (k * phi).sum(-1) / (phi * phi).sum(-1)
        return -scale[..., None] * at_p_xi

    def extra_dot(self, x, s):
        a, b = self.per_channel("a"), self.per_channel("b")
        amat = x[..., self.ix : self.ix + 4].reshape(*x.shape[:-1], 2, 2)
        # A_M A: first row is A's second row; second row -A1/a - (b/a) A2
        da = np.empty_like(amat)
        da[..., 0, :] = amat[..., 1, :]
        da[..., 1, :] = -amat[..., 0, :] / a[..., None] - (b / a)[..., None] * amat[..., 1, :]
        da[..., 1, :] += s["omega"]  # + d omega^T
        return da.reshape(*x.shape[:-1], 4)


class MracLyapunov(ModelReferenceLaw):
    """(20):  K' = -c ||phi_0||^-2 (K^T phi_0) omega d^T P xi,   c > 1,

    from V = (xi^T P xi + z^T z)/2 under the same assumptions as (19); P as there."""

    name = "mrac_lyapunov"
    params = {
        **COMMON,
        "c": Param(1000.0, "adaptation gain c > 1 of (20)", tune=(1.01, 1e6, True)),
    }

    @classmethod
    def check(cls, params, njoint):
        c = np.atleast_1d(params.get("c", cls.params["c"].default))
        if np.any(c <= 1.0):
            return [f"c: (20) needs c > 1; allowed: numbers > 1, got {params.get('c')!r}"]
        return []

    def adapt(self, x, k, s):
        phi = self.phi0()
        p = lyapunov_p(self.per_channel("a"), self.per_channel("b"))
        dp_xi = np.einsum("...j,...j->...", p[..., 1, :], s["xi"])  # d^T P xi
        scale = self.per_channel("c") * (k * phi).sum(-1) / (phi * phi).sum(-1)
        return -(scale * dp_xi)[..., None] * s["omega"]


def spr_rule(gamma: np.ndarray, omega: np.ndarray, h_xi: np.ndarray) -> np.ndarray:
    """(21) K' = -Gamma omega h^T xi with Gamma = gamma I: gamma (...), omega (..., n),
    h_xi = h^T xi (...). Also the Lyapunov rule of Astrom & Wittenmark's Example 5.7
    (omega the regressor, h^T xi the model-following error), tests/test_mrac.py."""
    return -np.asarray(gamma)[..., None] * omega * np.asarray(h_xi)[..., None]


def spr_range(a: float, b: float) -> str:
    return f"h0 > 0, h1 > 0 and h0/h1 < b/a = {b / a:g} 1/s"


class MracSPR(ModelReferenceLaw):
    """(21):  K' = -Gamma omega h^T xi,   Gamma = gamma I,

    for J constant. With G(s) = h^T (sI - A_M)^-1 d = (h1 s + h0)/(s^2 + (b/a) s + 1/a)
    strictly positive real (iff h1 > 0 and 0 < h0/h1 < b/a: Re G(jw) has the sign of
    h0/a + w^2 (h1 b/a - h0)), the Kalman-Yakubovich lemma gives P with P d = h and
    V = (xi^T P xi + z^T J Gamma^-1 z)/2 proves xi -> 0. A non-SPR h is refused unless
    `allow_non_spr = true`."""

    name = "mrac_spr"
    params = {
        **COMMON,
        # the waist's K_p drifts up (to 50-200) and its error grows for gamma >= 0.3 on
        # electric_waist_swing (Coulomb friction: xi cannot reach 0)
        "gamma": Param(
            [0.1, 0.3, 0.3],
            "Gamma = gamma I of (21), adaptation gain (1/(rad^2 s) in the units of K)",
            tune=(1e-3, 100.0, True),
        ),
        "h0": Param(1.0, "h = [h0, h1] of (21): SPR iff h1 > 0 and 0 < h0/h1 < b/a"),
        "h1": Param(0.1, "h1 of (21) (s)"),
        "allow_non_spr": Param(
            False, "accept an h with G(s) not SPR (to show what goes wrong)", "bool"
        ),
    }

    @classmethod
    def _joint_value(cls, p: Mapping[str, Any], key: str, j: int) -> float:
        """Joint j's value of parameter key in a (validated) parameter table."""
        v = p.get(key, cls.params[key].default)
        return float(v[j] if isinstance(v, list) else v)

    @classmethod
    def _polys(cls, p: Mapping[str, Any], j: int) -> tuple[np.ndarray, np.ndarray, str]:
        def get(key):
            return cls._joint_value(p, key, j)

        a, b = get("a"), get("b")
        return np.array([get("h1"), get("h0")]), np.array([1.0, b / a, 1.0 / a]), spr_range(a, b)

    @classmethod
    def check(cls, params, njoint):
        if params.get("allow_non_spr", False):
            return []
        for j in range(njoint):
            num, den, allowed = cls._polys(params, j)
            if not is_spr(num, den):
                return [
                    f"h0, h1: G(s) = h^T (sI - A_M)^-1 d of (21) is not strictly positive real "
                    f"for joint {j} (h = [{num[1]:g}, {num[0]:g}]); allowed: {allowed}, or "
                    "allow_non_spr = true"
                ]
        return []

    def _h(self) -> np.ndarray:
        return np.stack([self.per_channel("h0"), self.per_channel("h1")], -1)

    def adapt(self, x, k, s):
        return spr_rule(self.per_channel("gamma"), s["omega"], (self._h() * s["xi"]).sum(-1))


class MracSPRIntegral(MracSPR):
    """Law (6) with integral feedback, its gains adjusted by (21) on the augmented error
    system (the paper: "the gain adjustment rules have to be accordingly changed").

    Law:    u = K_p (r - psi) - K_v psi' + K_i sigma,   sigma = int (r - psi) dt,
            i.e. u = -K^T omega with omega = [psi - r, psi', -sigma], K = [K_p, K_v, K_i].
    Model:  a y'' + b y' + y - a_i int (r - y) dt = r  (model (7) with integral action;
            a_i = 0 is (7)); its characteristic a s^3 + b s^2 + s + a_i is Hurwitz iff
            0 < a_i < b / a (Routh).
    Error:  with xi = [int e, e, e'] (e = y - psi),
            xi' = A_M xi + d omega^T (K/J - phi_0),  phi_0 = [1, b, a_i]/a, d = [0, 0, 1],
            A_M = [[0, 1, 0], [0, 0, 1], [-a_i/a, -1/a, -b/a]]
            (subtract J psi'' = -K^T omega from a y'' = -a phi_0^T omega_y and use
            omega_y - omega = [e, e', int e]).
    Rule:   K' = -gamma omega h^T xi, h = [h_i, h0, h1]: as (21), xi -> 0 for J constant if
            G(s) = (h1 s^2 + h0 s + h_i)/(s^3 + (b/a) s^2 + s/a + a_i/a) is SPR (checked
            numerically, `is_spr`)."""

    name = "mrac_spr_integral"
    state_units = {"y": "rad", "kp": "1/rad", "kv": "s/rad", "ki": "1/(rad s)"}
    params = {
        **MracSPR.params,
        "a_i": Param(5.0, "a_i of the integral reference model (1/s); needs a_i < b/a"),
        "ki": Param(
            [10 * k for k in _kp0()], "initial K_i (peak command per rad s)", positive=False
        ),
        "h_i": Param(1.0, "h_i of h = [h_i, h0, h1] (1/s)"),
        "h0": Param(1.0, "h0 of h = [h_i, h0, h1]"),
        "ki_max": Param(0.0, "projection of K_i onto [0, ki_max]; 0 = off", positive=False),
    }
    integral = True

    @classmethod
    def _polys(cls, p, j):
        def get(key):
            return cls._joint_value(p, key, j)

        a, b, ai = get("a"), get("b"), get("a_i")
        num = np.array([get("h1"), get("h0"), get("h_i")])
        den = np.array([1.0, b / a, 1.0 / a, ai / a])
        return num, den, "h_i, h0, h1 > 0 with G(s) SPR (is_spr), and a_i < b/a"

    @classmethod
    def check(cls, params, njoint):
        for j in range(njoint):
            num, den, _ = cls._polys(params, j)
            if np.any(np.roots(den).real >= 0):
                return [f"a_i: the integral reference model is not stable for joint {j}; "
                        f"allowed: 0 < a_i < b/a = {den[1]:g}"]  # fmt: skip
        return super().check(params, njoint)

    def _h(self) -> np.ndarray:
        return np.stack(
            [self.per_channel("h_i"), self.per_channel("h0"), self.per_channel("h1")], -1
        )
