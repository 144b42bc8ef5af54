"""The two-link arm as a plant: everything the testbed needs to know about it, in one
module outside the package (the model folder `models/twolink` beside it). It subclasses
`rimp_arm.plants.base.Plant` and uses `rimp_arm.arm`'s helpers, nothing of the bundled
arms."""

from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from rimp_arm.arm import fill_home_keyframe, positive
from rimp_arm.plants.base import PAYLOAD_EVENTS, EventKey, EventType, PayloadLimits, Plant, register

SCENE_XML = Path(__file__).resolve().parent / "models" / "twolink" / "scene.xml"
HOME_QPOS = (0.3, -0.9)  # rad: shoulder, elbow
PAYLOAD = PayloadLimits(rated_kg=1.0, half_height_m=0.05, max_reach_m=1.0, max_height_m=1.5)


@functools.lru_cache(maxsize=8)
def _compiled(payload_mass: float | None) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    if payload_mass is not None:
        spec.geom("payload_box").mass = payload_mass
    model = spec.compile()
    fill_home_keyframe(model, HOME_QPOS)
    return model


def _weaken(sim, ev, ids) -> None:
    # a motor that loses part of its torque constant: its gear, per simulation
    gear = sim.batch.expand("actuator_gear")
    gear[np.asarray(ids), ev["joint"], 0] *= ev["scale"]


#: an event of this arm alone, declared here: its keys are checked by the scenario loader
#: and reported in the metrics and sweep columns as given
MOTOR_WEAK = EventType(
    "motor_weak",
    "motor `joint` (index) keeps `scale` x its torque",
    _weaken,
    lambda ev, t, sim, i: f"t = {t:.3f} s: motor {ev['joint']} at x{ev['scale']:g} torque",
    keys={
        "joint": EventKey(lambda v: v in (0, 1) and not isinstance(v, bool), "0 or 1"),
        "scale": EventKey(
            lambda v: isinstance(v, int | float) and not isinstance(v, bool) and 0 < v <= 1,
            "a factor in (0, 1]",
        ),
    },
    color="tab:orange",
)


@register
class TwoLinkArm(Plant):
    name = "twolink"
    description = "test arm: two links in a vertical plane, direct-drive motors"
    joints = ("shoulder", "elbow")
    events = {**PAYLOAD_EVENTS, "motor_weak": MOTOR_WEAK}
    command = ("joint_torque", "commanded joint torque, normalised to the peak torque")
    force_doc = "mjData.actuator_force (joint torque, N m)"
    joint_states_schema = "rimp.TwoLinkJointStates"

    @classmethod
    def check(cls, data, where: str) -> None:
        PAYLOAD.check(data["plant"], where)

    def build(self, **kwargs: Any) -> mujoco.MjModel:
        unknown = set(kwargs) - {"payload_mass"}
        if any(kwargs[k] is not None for k in unknown):
            raise ValueError(f"{sorted(unknown)}: the twolink arm takes payload_mass only")
        return copy.copy(_compiled(positive("payload_mass (kg)", kwargs.get("payload_mass"))))

    def command_scale(self, model: Any) -> np.ndarray:
        # u = +-1 is the motors' peak torque (ctrlrange, N m)
        return np.array([model.actuator(j).ctrlrange[1] for j in self.joints])
