"""The arm's rigid-body dynamics for centralised baselines (computed torque, gravity
compensation): MuJoCo's inverse dynamics of a nominal model, in the plant's psi
coordinates and normalised commands. Controllers never import mujoco; the engine hands
them this object (`Controller.attach`)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from rimp_arm.model import JOINTS, rigid_payload_model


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
        kwargs = {} if payload_mass is None else {"payload_mass": payload_mass}
        self.model = rigid_payload_model(**kwargs)
        self.data = mujoco.MjData(self.model)
        self.scale = plant.psi_scale(model)  # psi per joint angle (the gears)
        self.peak = plant.command_scale(model)  # N m of the motor per unit command
        self.dofs = np.array([self.model.joint(j).dofadr[0] for j in JOINTS])
        self.qadr = np.array([self.model.joint(j).qposadr[0] for j in JOINTS])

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
