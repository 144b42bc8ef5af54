"""The arm's rigid-body dynamics for centralised baselines (computed torque, gravity
compensation, Slotine-Li adaptive control): MuJoCo's inverse dynamics of a nominal model,
in the plant's psi coordinates and normalised commands, and (for Slotine-Li) the arm's
Christoffel-form torque and the payload's regressor in joint space (SI). Controllers never
import mujoco; the engine hands them this object (`Controller.attach`)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from rimp_arm.arm import arm_joints


class ArmDynamics:
    """Inverse dynamics of the electric arm with its nominal payload rigidly held
    (`rigid_payload_model`): the controller's model, not the simulated plant (whose payload
    may differ, be dropped or picked up)."""

    def __init__(self, model: Any, plant: Any, payload_mass: float | None = None) -> None:
        if not plant.torque_driven:
            raise ValueError(
                f"a computed-torque baseline needs the arm's rigid-body model; the {plant.name!r} "
                "plant has none (its actuators are not torque sources); allowed: a torque-driven "
                "model (Plant.torque_driven)"
            )
        self.model = plant.rigid_model(payload_mass)
        self.data = mujoco.MjData(self.model)
        self.scale = plant.psi_scale(model)  # psi per joint angle (the gears)
        self.peak = plant.command_scale(model)  # N m of the motor per unit command
        self.joints = arm_joints(self.model)
        self.dofs = np.array([self.model.joint(j).dofadr[0] for j in self.joints])
        self.qadr = np.array([self.model.joint(j).qposadr[0] for j in self.joints])

    def inverse(self, psi: np.ndarray, dpsi: np.ndarray, ddpsi: np.ndarray) -> np.ndarray:
        """Commands (..., 3) (normalised motor torques) that give the motor accelerations
        ddpsi at (psi, dpsi) (rad, rad/s, rad/s^2 of the motor shafts): M(q) q'' + c(q, q') +
        g(q) + viscous friction, by mj_inverse, over the gears and peak torques."""
        psi, dpsi, ddpsi = np.broadcast_arrays(psi, dpsi, ddpsi)
        out = np.empty(psi.shape)
        d, m = self.data, self.model
        for idx in np.ndindex(psi.shape[:-1]):
            d.qpos[self.qadr] = psi[idx] / self.scale
            d.qvel[self.dofs] = dpsi[idx] / self.scale
            d.qacc[self.dofs] = ddpsi[idx] / self.scale
            mujoco.mj_inverse(m, d)
            # joint torque -> motor torque (/ gear) -> normalised command (/ peak)
            out[idx] = d.qfrc_inverse[self.dofs] / self.scale / self.peak
        return out

    def gravity(self, psi: np.ndarray) -> np.ndarray:
        """Commands (..., 3) that hold the arm still at psi: g(q) over gears and peaks."""
        zero = np.zeros_like(psi)
        return self.inverse(psi, zero, zero)

    # --- the Slotine-Li form and the payload's regressor (joint space, SI) ---------------
    #
    # Slotine & Li (1987); Applied Nonlinear Control (1991), section 9.2 (the dynamics and
    # their linear parametrisation; equation numbers not checked here):
    # tau = M(q) a + C(q, q') v + g(q) with C built from the Christoffel symbols, so that
    # M' - 2C is skew (for any v, a: the law evaluates it at v = q_r', a = q_r'').
    # MuJoCo's mj_rne gives h(x) = C(q, x) x + g(q) (acc = 0), a quadratic form in x plus
    # gravity; the Christoffel symbols c_ijk = c_ikj make C(q, x) y bilinear
    # and symmetric in (x, y), so C(q, q') v = (h(q' + v) - h(q' - v)) / 4 (gravity cancels).
    # The payload enters linearly through its spatial inertia (mjData.cinert, 10 numbers per
    # body: rotational inertia about the tree's centre of mass (xx, yy, zz, xy, xz, yz), mass
    # x offset of its own centre of mass, mass), and mj_rne is linear in each body's cinert.

    #: the payload's 10 inertial parameters theta, in the payload body's frame about its
    #: origin (the box centre): mass (kg), first moment m c (kg m), inertia (kg m^2)
    PAYLOAD_PARAMS = ("m", "mcx", "mcy", "mcz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
    _SYM = (np.array([0, 1, 2, 0, 0, 1]), np.array([0, 1, 2, 1, 2, 2]))  # cinert's order

    def _regressor_setup(self) -> None:
        if getattr(self, "_rd", None) is not None:
            return
        m = self.model
        joints = arm_joints(m)
        if m.nv != len(joints):
            raise ValueError("the regressor needs a model whose only dofs are the arm's joints")
        self._rd = mujoco.MjData(m)
        self.payload = m.body("payload").id
        self._root = int(m.body_rootid[self.payload])
        gear = np.array([m.actuator(j).gear[0] for j in joints])
        acts = [m.actuator(j).id for j in joints]
        #: rotor inertia reflected to the joints, G^2 J_m (kg m^2): in mj_fullM, not mj_rne
        self.rotor_inertia = m.actuator_armature[acts] * gear**2 + m.dof_armature[self.dofs]
        # the unit spatial inertias of the payload, every other body without any
        self._unit = np.zeros((10, m.nbody, 10))
        self._unit[np.arange(10), self.payload, np.arange(10)] = 1.0
        self._cin = self._rd.cinert  # a view of the C array, written before each mj_rne
        self._arm_table = np.empty_like(self._cin)
        self._out = np.empty((2, 11, m.nv))

    def payload_params(self, model: Any | None = None) -> np.ndarray:
        """theta (10,) of `PAYLOAD_PARAMS` of the body "payload" of `model` (default this
        object's nominal model, e.g. `rigid_payload_model(4.0)` for a 4 kg part): mass,
        m c (c its centre of mass in its frame) and the inertia about its frame's origin."""
        m = self.model if model is None else model
        p = m.body("payload").id
        mass, c = float(m.body_mass[p]), np.array(m.body_ipos[p])
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.body_iquat[p])
        rot = rot.reshape(3, 3)
        about_com = rot @ np.diag(m.body_inertia[p]) @ rot.T
        inertia = about_com + mass * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axes
        return np.concatenate([[mass], mass * c, inertia[self._SYM]])

    def _cinert_map(self, d: Any) -> np.ndarray:
        """T (10, 10): the payload's cinert row (MuJoCo's layout, world axes, about the
        subtree centre of mass c of its tree) = T theta. For theta = (m, h, I_o) with R, o
        the payload frame's orientation and origin and a = o - c: cinert's mass x offset
        = m a + R h, and its inertia I_c = R I_o R^T + 2 (R h . a) 1 - a (R h)^T - (R h) a^T
        + m (|a|^2 1 - a a^T) (the parallel-axis theorem from o to c)."""
        p = self.payload
        rot = d.xmat[p].reshape(3, 3)
        a = d.xpos[p] - d.subtree_com[self._root]
        i, j = self._SYM
        t = np.zeros((10, 10))
        sym_a = -np.outer(a, a)  # m column: |a|^2 1 - a a^T
        sym_a[np.diag_indices(3)] += a @ a
        t[:6, 0] = sym_a[i, j]
        t[6:9, 0] = a
        t[9, 0] = 1.0
        # h_k columns (R[:, k] in world axes): 2 (r_k . a) 1 - a r_k^T - r_k a^T
        cross = -(a[i, None] * rot[j] + rot[i] * a[j, None])  # (6, 3)
        cross[:3] += 2.0 * (a @ rot)
        t[:6, 1:4] = cross
        t[6:9, 1:4] = rot
        # I_o's entries (a, b) (the same index pairs) as symmetric units: R e_a e_b^T R^T
        # (+ its transpose when a != b), entry (i, j): R_ia R_jb (+ R_ib R_ja)
        ri, rj = rot[i], rot[j]
        t[:6, 4:] = ri[:, i] * rj[:, j] + (i != j) * (ri[:, j] * rj[:, i])
        return t

    def _sl_one(self, q, dq, v, a, full: bool):
        """(M a + C(q, q') v + g of the arm, Y_p (3, 10)) at one point: two mj_rne passes
        per spatial-inertia table, 2 h(x1, a / 2) - h(x2, 0) with x1 = (q' + v) / sqrt(8),
        x2 = (q' - v) / 2 (= M a + [Q(q' + v) - Q(q' - v)] / 4 + g, Q the velocity
        quadratic form). full: the nominal payload in the arm's table (no regressor)."""
        m, d = self.model, self._rd
        d.qpos[self.qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        cin, arm, out = self._cin, self._arm_table, self._out
        np.copyto(arm, cin)
        if not full:
            arm[self.payload] = 0.0
        n = 1 if full else 11
        for k, (vel, acc, flg) in enumerate(
            (((dq + v) / np.sqrt(8.0), a / 2.0, 1), ((dq - v) / 2.0, None, 0))
        ):
            d.qvel[self.dofs] = vel
            if acc is not None:
                d.qacc[self.dofs] = acc
            mujoco.mj_comVel(m, d)
            np.copyto(cin, arm)
            mujoco.mj_rne(m, d, flg, out[k, 0])
            for u in range(1, n):
                np.copyto(cin, self._unit[u - 1])
                mujoco.mj_rne(m, d, flg, out[k, u])
        res = (2.0 * out[0, :n] - out[1, :n])[:, self.dofs]
        tau = res[0] + self.rotor_inertia * a
        if full:
            return tau, None
        return tau, res[1:].T @ self._cinert_map(d)

    def slotine_li(self, q, dq, v, a) -> tuple[np.ndarray, np.ndarray]:
        """The arm's Slotine-Li torque and the payload's regressor, joint space, SI.

        q, dq (rad, rad/s): the joint state; v, a (rad/s, rad/s^2): the reference velocity
        and acceleration q_r', q_r'' (all (..., 3)). Returns tau_arm (..., 3) (N m) =
        M_arm(q) a + C_arm(q, q') v + g_arm(q) of the arm without payload (the rotor inertia
        G^2 J_m included, friction not), and Y_p (..., 3, 10) with Y_p theta the payload's
        M_p(q) a + C_p(q, q') v + g_p(q) for its parameters theta (`PAYLOAD_PARAMS`)."""
        self._regressor_setup()
        q, dq, v, a = np.broadcast_arrays(*(np.asarray(x, float) for x in (q, dq, v, a)))
        tau = np.empty(q.shape)
        y = np.empty((*q.shape, 10))
        for idx in np.ndindex(q.shape[:-1]):
            tau[idx], y[idx] = self._sl_one(q[idx], dq[idx], v[idx], a[idx], False)
        return tau, y

    def slotine_li_nominal(self, q, dq, v, a) -> np.ndarray:
        """M a + C(q, q') v + g (N m) of the nominal model (its payload included), (..., 3)."""
        self._regressor_setup()
        q, dq, v, a = np.broadcast_arrays(*(np.asarray(x, float) for x in (q, dq, v, a)))
        tau = np.empty(q.shape)
        for idx in np.ndindex(q.shape[:-1]):
            tau[idx] = self._sl_one(q[idx], dq[idx], v[idx], a[idx], True)[0]
        return tau

    def coriolis(self, q, dq, v) -> np.ndarray:
        """C(q, q') v (N m) of the nominal model by the polarisation identity
        (h(q' + v) - h(q' - v)) / 4, h(x) = mj_rne(q, x, acc = 0) = C(q, x) x + g(q)."""
        self._regressor_setup()
        m, d = self.model, self._rd
        q, dq, v = np.broadcast_arrays(*(np.asarray(x, float) for x in (q, dq, v)))
        out = np.empty(q.shape)
        h = np.empty((2, m.nv))
        for idx in np.ndindex(q.shape[:-1]):
            d.qpos[self.qadr] = q[idx]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            for k, x in enumerate((dq[idx] + v[idx], dq[idx] - v[idx])):
                d.qvel[self.dofs] = x
                mujoco.mj_comVel(m, d)
                mujoco.mj_rne(m, d, 0, h[k])
            out[idx] = (h[0, self.dofs] - h[1, self.dofs]) / 4.0
        return out

    def to_joint(self, psi: np.ndarray) -> np.ndarray:
        """Joint angles (or rates) from motor-shaft ones: psi / G (rad, rad/s)."""
        return psi / self.scale

    def to_command(self, tau: np.ndarray) -> np.ndarray:
        """Normalised commands from joint torques (N m): tau / G / peak motor torque."""
        return tau / self.scale / self.peak

    def friction(self, q, dq, acc) -> np.ndarray:
        """The joint friction (N m) the nominal model's inverse dynamics adds at (q, q', q'')
        (rad, rad/s, rad/s^2; (..., 3)): -(qfrc_passive + qfrc_constraint) of mj_inverse,
        the viscous G^2 B q' and the Coulomb `frictionloss` (as `computed_torque` has them)."""
        q, dq, acc = np.broadcast_arrays(*(np.asarray(x, float) for x in (q, dq, acc)))
        out = np.empty(q.shape)
        d, m = self.data, self.model
        for idx in np.ndindex(q.shape[:-1]):
            d.qpos[self.qadr] = q[idx]
            d.qvel[self.dofs] = dq[idx]
            d.qacc[self.dofs] = acc[idx]
            mujoco.mj_inverse(m, d)
            out[idx] = -(d.qfrc_passive[self.dofs] + d.qfrc_constraint[self.dofs])
        return out
