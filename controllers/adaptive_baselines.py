"""Two adaptive laws of the paper's time beside its own, for the electric arm (section 3),
both run "analog" at the physics rate (1 ms) on the `ContinuousController` base (forward
Euler), both with the reference preview r(t_k), r(t_k + dt), r(t_k + 2 dt) for r' and r''
(second-order one-sided differences, as `computed_torque`):

slotine_li   J.-J. E. Slotine and W. Li, "On the adaptive control of robot manipulators",
             Int. J. Robotics Research 6(3), 49-59, 1987; Slotine & Li, Applied Nonlinear
             Control, Prentice Hall 1991, section 9.2. CENTRALISED: the arm's rigid-body
             model (the engine's `attach`, `needs_model`), the payload's 10 inertial
             parameters adapted.
seraji       H. Seraji, "Decentralized adaptive control of manipulators: theory,
             simulation, and experimentation", IEEE Trans. Robotics and Automation 5(2),
             183-201, 1989. DECENTRALISED: each joint sees only its own encoder, tachometer
             and reference samples.

Units (SI): psi, r in rad of the motor shaft (psi = G q, G the gear), q in rad of the joint;
torques in N m at the joint; commands u normalised (1 = the motor's peak torque), as for
the paper's laws (controllers/mrac.py).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from .base import ContinuousController, Param
from .mrac import J_NOMINAL, _kp0, _kv0

#: Lambda of slotine_li (1/s): the error dynamics e' + Lambda e = s
LAMBDA_DEFAULT = 20.0
#: the range `rimp-arm tune` searches for a factor on an adaptation gain of Seraji's law
SCALE = (0.1, 10.0, True)
#: M_ii at `home` with the rated 2.5 kg payload (kg m^2, joint side, rotor inertia included)
#: = J_NOMINAL x peak torque (0.9 N m) x G^2 (the electric arm's model README)
_GEAR = (62.6111, 107.815, 53.7063)
M_NOMINAL = tuple(j * 0.9 * g**2 for j, g in zip(J_NOMINAL, _GEAR, strict=True))


def _rates(ref: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """r' and r'' at t_k from r(t_k), r(t_k + dt), r(t_k + 2 dt) (second-order one-sided
    differences, as `computed_torque`): (rad/s, rad/s^2)."""
    r0, r1, r2 = ref[..., 0], ref[..., 1], ref[..., 2]
    return (-3.0 * r0 + 4.0 * r1 - r2) / (2.0 * dt), (r0 - 2.0 * r1 + r2) / dt**2


class SlotineLi(ContinuousController):
    """Slotine-Li adaptive control (centralised): the payload's 10 parameters adapted.

    The law of Slotine & Li (1987) (its reference velocity, sliding variable, control law
    and gradient adaptation law; Applied Nonlinear Control 1991, section 9.2, the same four
    equations; the equation numbers were not checked here, so they are named, not numbered):

        (reference velocity)  q_r' = q_d' - Lambda e,    e = q - q_d   (q_r'' by its rate)
        (sliding variable)    s = q' - q_r' = e' + Lambda e
        (control law)         tau = M(q) q_r'' + C(q, q') q_r' + g(q) |theta_hat - K_D s
                                  = tau_arm(q, q', q_r', q_r'') + Y_p(..) theta_hat - K_D s
                                    [+ tau_f(q, q', q_r''), `friction`]
        (adaptation law)      theta_hat' = -Gamma Y_p^T s

    The Slotine-Li form M a + C(q, q') v + g with C from the Christoffel symbols (M' - 2C
    skew, which the proof needs) is exact from MuJoCo (`ArmDynamics.slotine_li`, the
    polarisation identity C(q, q') v = (h(q' + v) - h(q' - v)) / 4 of mj_rne). tau_arm is
    the arm without payload, known (rotor inertia G^2 J_m included); Y_p theta the payload's
    part, linear in its parameters theta = (m, m c, I_o) (kg, kg m, kg m^2, in the payload
    frame, I_o about its origin, the box centre: `ArmDynamics.PAYLOAD_PARAMS`). tau_f, our
    addition to the law as published (the arm's friction is known here): the viscous
    G^2 B q' and Coulomb `frictionloss` torques of the nominal model's inverse dynamics at
    (q, q', q_r'') (`ArmDynamics.friction`, what `computed_torque` compensates).
    Gamma = diag(gamma_m, gamma_h (x3), gamma_i (x6)); theta_hat(0) = 0 (the payload
    unknown) unless `start_nominal` (the rated 2.5 kg box).
    Units: q = psi / G (rad), q_d = r / G; Lambda in 1/s, K_D in N m s/rad at the joint;
    u = tau / G / peak torque (`ArmDynamics.to_command`).
    Internals: mass_hat (kg, in every column), moment_hat (m c, kg m: columns x, y, z of
    the payload frame), s (rad/s, per joint).
    """

    name = "slotine_li"
    needs_model = True
    preview = 2
    params: ClassVar[Mapping[str, Param]] = {
        "lam": Param(
            LAMBDA_DEFAULT,
            "Lambda of q_r' = q_d' - Lambda (q - q_d) (1/s)",
            tune=(2.0, 100.0, True),
        ),
        "kd": Param(
            [round(LAMBDA_DEFAULT * m, 1) for m in M_NOMINAL],
            "K_D (N m s/rad at the joint); default Lambda x M_ii at home, rated payload "
            "(error dynamics critically damped at Lambda)",
            tune_scale=(0.25, 4.0, True),
        ),
        "gamma_m": Param(
            20.0, "Gamma of the payload mass (kg^2/J); 0 = no adaptation", per_joint=False,
            positive=False, tune=(0.2, 2000.0, True),
        ),
        "gamma_h": Param(
            1.0, "Gamma of the first moment m c ((kg m)^2/J)", per_joint=False, positive=False,
            tune=(0.01, 100.0, True),
        ),
        "gamma_i": Param(
            0.01, "Gamma of the inertia about the payload origin ((kg m^2)^2/J)",
            per_joint=False, positive=False, tune=(1e-4, 1.0, True),
        ),
        "start_nominal": Param(
            False, "theta_hat(0) = the rated 2.5 kg box (else 0: payload unknown)", "bool"
        ),
        "friction": Param(
            True, "add the arm's known joint friction (viscous and Coulomb, the model's)", "bool"
        ),
        "tachometer": Param(True, "velocity from the tachometer (else a filtered encoder)", "bool"),
        "t_filter": Param(0.005, "velocity filter time constant (s), without tachometer"),
    }  # fmt: skip
    state_units = {"mass_hat": "kg", "moment_hat": "kg m", "s": "rad/s"}

    def __init__(self, period: float, njoint: int, lsb: float, **params: Any) -> None:
        super().__init__(period, njoint, lsb, **params)
        self.uses_velocity = bool(self.values["tachometer"])
        self.velocity: np.ndarray | None = None
        self.dynamics: Any = None
        self._cache: tuple | None = None

    # layout of x: (nsim, njoint + 10): the velocity filter (one per joint), theta_hat (10)
    def initial_state(self, psi: np.ndarray, ref: np.ndarray) -> np.ndarray:
        if self.dynamics is None:
            raise RuntimeError(f"{self.name}: a centralised law: attach(dynamics) first")
        x = np.zeros((psi.shape[0], self.njoint + 10))
        x[:, : self.njoint] = psi
        if self.values["start_nominal"]:
            x[:, self.njoint :] = self.dynamics.payload_params()
        return x

    def _dpsi(self, x: np.ndarray, psi: np.ndarray) -> np.ndarray:
        if self.uses_velocity:
            if self.velocity is None:
                raise RuntimeError(f"{self.name}: tachometer = true, but no velocity observed")
            return self.velocity
        return (psi - x[:, : self.njoint]) / self.values["t_filter"]

    def _terms(self, t: float, x: np.ndarray, psi: np.ndarray, ref: np.ndarray):
        """(tau (N m), Y_p, s) at (t, x), computed once per physics step."""
        if self._cache is not None and self._cache[0] == t and self._cache[1] is x:
            return self._cache[2:]
        dyn = self.dynamics
        rd, rdd = _rates(ref, self.period)
        q, dq = dyn.to_joint(psi), dyn.to_joint(self._dpsi(x, psi))
        qd, qd1, qd2 = dyn.to_joint(ref[..., 0]), dyn.to_joint(rd), dyn.to_joint(rdd)
        lam = self.per_channel("lam")
        e, ed = q - qd, dq - qd1
        qr1 = qd1 - lam * e  # q_r'
        qr2 = qd2 - lam * ed  # q_r''
        s = dq - qr1  # = e' + Lambda e
        tau_arm, y = dyn.slotine_li(q, dq, qr1, qr2)
        theta = x[:, self.njoint :]
        tau = tau_arm + np.einsum("...ij,...j->...i", y, theta) - self.per_channel("kd") * s
        if self.values["friction"]:  # the arm's known joint friction, as computed_torque's
            tau = tau + dyn.friction(q, dq, qr2)
        self._cache = (t, x, tau, y, s)
        return tau, y, s

    def outfcn(self, t, x, psi, ref):
        tau, _, _ = self._terms(t, x, psi, ref)
        return self.dynamics.to_command(tau)

    def updfcn(self, t, x, psi, ref):
        _, y, s = self._terms(t, x, psi, ref)
        v = self.values
        gamma = np.array([v["gamma_m"], *[v["gamma_h"]] * 3, *[v["gamma_i"]] * 6])
        dx = np.empty_like(x)
        dx[:, : self.njoint] = (psi - x[:, : self.njoint]) / v["t_filter"]
        dx[:, self.njoint :] = -gamma * np.einsum("...ij,...i->...j", y, s)  # -Gamma Y^T s
        return dx

    def state(self) -> dict[str, np.ndarray]:
        if self.x is None:
            return {}
        n = self.njoint
        out = {
            "mass_hat": np.repeat(self.x[:, n : n + 1], n, axis=1),
            "moment_hat": self.x[:, n + 1 : n + 4] if n == 3 else np.zeros((len(self.x), n)),
        }
        if self._cache is not None:
            out["s"] = self._cache[4]
        return out


# ----------------------------------------------------------------------------- Seraji

#: the gains Seraji's law adapts, in the order of x: f (u), k_p (u/rad), k_v (u s/rad),
#: and the feedforward gains on r (u/rad), r' (u s/rad), r'' (u s^2/rad)
SERAJI_GAINS = ("f", "kp", "kv", "kc", "kb", "ka")
_SERAJI_UNITS = ("1", "1/rad", "s/rad", "1/rad", "s/rad", "s^2/rad")


def _j(scale: float, digits: int = 6) -> list[float]:
    """scale x J_nominal per joint ((normalised) s^2/rad), rounded."""
    return [float(f"{scale * j:.{digits}g}") for j in J_NOMINAL]


class Seraji(ContinuousController):
    """Seraji's decentralised adaptive law (1989): PD + auxiliary signal + adaptive
    feedforward per joint, each gain adapted by a proportional-plus-integral rule.

    For joint i (subscript dropped), e = r - psi, e' = r' - psi' (rad, rad/s of psi):

        u(t)   = f(t) + k_p(t) e + k_v(t) e' + k_c(t) r + k_b(t) r' + k_a(t) r''
        rho    = w_p e + w_v e'                           (the weighted error)
        g(t)   = g(0) + mu_1 int_0^t rho phi_g dt + mu_2 rho phi_g,
                 (g, phi_g) in {(f, 1), (k_p, e), (k_v, e'), (k_c, r), (k_b, r'), (k_a, r'')}

    The integral parts are the states (forward Euler); the proportional parts act at once.
    Only the joint's own psi, tachometer psi' and reference samples enter: decentralised.
    Units: rho in rad (w_p = 1); u, f in peak command; the gains' units in `state_units`, the
    rules' mu in each Param's doc. A negative mu flips its rule (the tests' negative control).

    Source, and what was checked: Seraji (1989), the decentralised controller of each joint
    (the control law, the weighted error and the auxiliary-signal and gain adaptation laws,
    each gain P+I in the weighted error times that gain's signal). The search tools here
    found no copy of Seraji's text; of the work restating it they returned only the abstract
    and introduction of Bertino, Naseradinmousavi & Kelkar, "Analytical and experimental
    decentralized adaptive control of a high-degrees-of-freedom robot manipulator", ASME J.
    Dyn. Syst. Meas. Control 143(7) 071007, 2021 (a Baxter implementation of this scheme),
    not its equations. So the form above is the standard one as the later literature
    states it, written from memory, not checked against the paper; its equation numbers
    are not cited, and Seraji's letters for the rules (delta for f, alpha for k_p, beta for
    k_v, nu, gamma, lambda for the feedforward gains c, b, a on q_d, q_d', q_d'') likewise.
    Defaults (ours, per joint from J_nominal, the rated-payload rotor-side inertia in
    (normalised) s^2/rad): w_p = 1, w_v = 0.05 s; k_p(0), k_v(0) those of pd_fixed (20 rad/s,
    critically damped); the f rule alone then makes a PID with a triple pole at 20 rad/s
    (mu_1 = 8000 J, mu_2 = 400 J: k_i = 8000 J, k_p + 0.05 mu_1 + mu_2 = 1200 J, k_v +
    0.05 mu_2 = 60 J); the other rules' mu_1 were set by hand on electric_payload_pickup
    (not optimised), every mu_2 = 0.05 s x its mu_1.
    Internals: the six gains f, kp, kv, kc, kb, ka (`state_units`).
    """

    name = "seraji"
    preview = 2
    params: ClassVar[Mapping[str, Param]] = {
        "wp": Param(1.0, "w_p of the weighted error rho = w_p e + w_v e' (1)"),
        "wv": Param(0.05, "w_v of rho (s)", tune=(0.005, 0.5, True)),
        "f0": Param(0.0, "f(0), the auxiliary signal (peak command)", positive=False),
        "kp": Param(_kp0(), "k_p(0) (peak command per rad); default that of pd_fixed"),
        "kv": Param(_kv0(), "k_v(0) (peak command per rad/s); default that of pd_fixed"),
        "kc0": Param(0.0, "k_c(0), feedforward on r (peak command per rad)", positive=False),
        "kb0": Param(0.0, "k_b(0), feedforward on r' (per rad/s)", positive=False),
        "ka0": Param(0.0, "k_a(0), feedforward on r'' (per rad/s^2)", positive=False),
        "f_int": Param(_j(8000.0), "mu_1 of f (1/(rad s))", positive=False, tune_scale=SCALE),
        "f_prop": Param(_j(400.0), "mu_2 of f (1/rad)", positive=False, tune_scale=SCALE),
        "kp_int": Param(_j(1000.0), "mu_1 of k_p (1/(rad^3 s))", positive=False, tune_scale=SCALE),
        "kp_prop": Param(_j(50.0), "mu_2 of k_p (1/rad^3)", positive=False, tune_scale=SCALE),
        "kv_int": Param(_j(30.0), "mu_1 of k_v (s/rad^3)", positive=False, tune_scale=SCALE),
        "kv_prop": Param(_j(1.5), "mu_2 of k_v (s^2/rad^3)", positive=False, tune_scale=SCALE),
        "kc_int": Param(_j(1.0), "mu_1 of k_c (1/(rad^3 s))", positive=False),
        "kc_prop": Param(_j(0.05), "mu_2 of k_c (1/rad^3)", positive=False),
        "kb_int": Param(_j(3.0), "mu_1 of k_b (s/rad^3)", positive=False),
        "kb_prop": Param(_j(0.15), "mu_2 of k_b (s^2/rad^3)", positive=False),
        "ka_int": Param(_j(0.2), "mu_1 of k_a (s^3/rad^3)", positive=False),
        "ka_prop": Param(_j(0.01), "mu_2 of k_a (s^4/rad^3)", positive=False),
        "tachometer": Param(True, "velocity from the tachometer (else a filtered encoder)", "bool"),
        "t_filter": Param(0.005, "velocity filter time constant (s), without tachometer"),
    }
    state_units = dict(zip(SERAJI_GAINS, _SERAJI_UNITS, strict=True))
    nstate = len(SERAJI_GAINS) + 1  # the integral parts, the velocity filter

    def __init__(self, period: float, njoint: int, lsb: float, **params: Any) -> None:
        super().__init__(period, njoint, lsb, **params)
        self.uses_velocity = bool(self.values["tachometer"])
        self.velocity: np.ndarray | None = None
        self._gains: np.ndarray | None = None

    def initial_state(self, psi: np.ndarray, ref: np.ndarray) -> np.ndarray:
        x = np.zeros((*psi.shape, self.nstate))
        for k, g in enumerate(("f0", "kp", "kv", "kc0", "kb0", "ka0")):
            x[..., k] = self.per_channel(g)
        x[..., -1] = psi
        return x

    def _signals(self, x: np.ndarray, psi: np.ndarray, ref: np.ndarray):
        """(rho, phi (..., 6)): the weighted error and each gain's signal."""
        rd, rdd = _rates(ref, self.period)
        if self.uses_velocity:
            if self.velocity is None:
                raise RuntimeError(f"{self.name}: tachometer = true, but no velocity observed")
            v = self.velocity
        else:
            v = (psi - x[..., -1]) / self.values["t_filter"]
        e, ed = ref[..., 0] - psi, rd - v
        rho = self.per_channel("wp") * e + self.per_channel("wv") * ed
        phi = np.stack([np.ones_like(e), e, ed, ref[..., 0], rd, rdd], -1)
        return rho, phi

    def _mu(self, part: str) -> np.ndarray:
        return np.stack([self.per_channel(f"{g}_{part}") for g in SERAJI_GAINS], -1)

    def outfcn(self, t, x, psi, ref):
        rho, phi = self._signals(x, psi, ref)
        # g(t) = g(0) + mu_1 int rho phi dt (the state) + mu_2 rho phi
        gains = x[..., :6] + self._mu("prop") * rho[..., None] * phi
        self._gains = gains
        return (gains * phi).sum(-1)

    def updfcn(self, t, x, psi, ref):
        rho, phi = self._signals(x, psi, ref)
        dx = np.empty_like(x)
        dx[..., :6] = self._mu("int") * rho[..., None] * phi
        dx[..., -1] = (psi - x[..., -1]) / self.values["t_filter"]
        return dx

    def state(self) -> dict[str, np.ndarray]:
        if self._gains is None:
            return {}
        return {g: self._gains[..., k] for k, g in enumerate(SERAJI_GAINS)}
