"""The electric d-c motor arm (`models/electric_arm`, PUMA 560 joints 1-3 data) as a plant:
the paper's model (4) J(t) psi'' = u, psi the motor-shaft angle. The drive takes current
(torque): the laws of sections 2-3 command u as a torque, so the amplifier's current loop
(MuJoCo's `<dcmotor input="ff">` with back-EMF compensation up to its voltage rail) is the
actuator; their normalised output times the peak torque is ctrl. Events: payload drop and
pick-up; payload mass per simulation."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rimp_arm.plants.base import PAYLOAD_EVENTS, PayloadLimits, Plant, register
from rimp_arm.plants.electric.model import (
    ELECTRIC_PAYLOAD_HALF_SIZE_M,
    ELECTRIC_RATED_PAYLOAD_KG,
    load_model,
    rigid_payload_model,
)

#: the payload: up to 3 x the rated 2.5 kg; a released one starts within 1.2 m of the waist
PAYLOAD = PayloadLimits(ELECTRIC_RATED_PAYLOAD_KG, ELECTRIC_PAYLOAD_HALF_SIZE_M[2], 1.2, 1.5)


@register
class ElectricArm(Plant):
    name = "electric"
    joints = ("waist", "shoulder", "elbow")
    description = "IRb-60-class arm proxy: PUMA 560 joints 1-3, d-c motors through gears"
    events = PAYLOAD_EVENTS
    per_sim_params = ("payload_mass",)
    command = ("motor_torque", "commanded motor torque, normalised to the peak torque")
    force_doc = "mjData.actuator_force (motor torque at the motor shaft, N m)"
    joint_states_schema = "rimp.ElectricJointStates"
    torque_driven = True
    supports_lean = True
    # implicitfast stays: at the 40 V rail the motors' torque depends on their speed (back
    # EMF), which implicitfast integrates implicitly and Euler does not (below it the two
    # give the same bits; tests/test_lean.py, at the rail)
    lean_integrator = None

    @classmethod
    def check(cls, data: Mapping[str, Any], where: str) -> None:
        plant = data["plant"]
        PAYLOAD.check(plant, where)

    def build(self, **kwargs: Any):
        if kwargs.pop("supply_pressure", None) is not None:
            raise ValueError("supply_pressure: the electric arm has no hydraulic supply")
        if kwargs.pop("sizing", None) is not None:
            raise ValueError("sizing: the electric arm has no hydraulic actuators")
        return load_model(self.name, **kwargs)

    def rigid_model(self, payload_mass: float | None = None):
        kwargs = {} if payload_mass is None else {"payload_mass": payload_mass}
        return rigid_payload_model(**kwargs, variant=self.name)

    def psi_scale(self, model: Any) -> np.ndarray:
        # encoders on the motor shafts: psi = gear x joint angle
        return np.array([model.actuator(j).gear[0] for j in self.joints])

    def command_scale(self, model: Any) -> np.ndarray:
        # u = +-1 is the peak torque the amplifier is allowed (ctrlrange, N m)
        return np.array([model.actuator(j).ctrlrange[1] for j in self.joints])


@register
class FrictionlessElectricArm(ElectricArm):
    """The electric arm without its joints' Coulomb friction and its motors' viscous
    damping: the plant closest to the paper's model (4) J psi'' = u (gravity and coupling
    remain), for section 3's claim (a1)."""

    name = "electric_frictionless"
    description = "the electric arm without joint and motor friction (closest to model (4))"
