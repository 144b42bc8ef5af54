"""What every arm model of the testbed has, whatever drives it: the conventions the
simulator, the references and the metrics rely on, read from the compiled model.

An arm model (a plant's MJCF or MjSpec, composed by its plant package) has
- its arm joints: every hinge or slide joint, in model order (the payload's free joint is
  not one), one actuator per joint named like it;
- a payload: the body `payload` with the free joint `payload_free`, held on the flange by
  the weld equality `payload_weld` (body1 is the flange body) and a keyframe `home` (a
  model compiled for a run that never releases it has neither: a mocap body and the
  custom fields of `rimp_arm.plants.lean`, read through `payload_grip`);
- a site `tool` on the flange body (the tool point the metrics follow).

How the actuators hold the arm still (their state and control at rest) and which of their
parameters may differ per simulation is the drive's business: a plant registers a `Drive`
for its models (`register_drive`); a model no drive claims is driven by torque sources
without state (`Drive` itself).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import ClassVar

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")  # dm_control must not probe for OpenGL
import mujoco  # noqa: E402

MODELS_DIR = Path(__file__).resolve().parent / "models"
if not (MODELS_DIR / "rimp1000").is_dir():  # running from a source tree (editable install)
    MODELS_DIR = Path(__file__).resolve().parent.parent / "models"

#: The payload's compiled gravcomp: a billionth of its weight, so that MuJoCo evaluates
#: gravity compensation (rimp_arm.sim parks a rigidly held payload weightless with it)
PARKED_GRAVCOMP = 1e-9
_ARM_JOINT_TYPES = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


def positive(name: str, value: float | None) -> float | None:
    """value as a float if it is a finite number > 0 (None stays None); else ValueError."""
    if value is None:
        return None
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        hint = ""
        if name.startswith("payload_mass"):
            hint = " (no payload: 0.001, the 1 g an empty gripper is modelled with)"
        raise ValueError(f"{name} must be a positive number{hint}, got {value!r}")
    return value


def arm_joints(model: mujoco.MjModel) -> tuple[str, ...]:
    """The arm's joint names in model order: its hinge and slide joints."""
    return tuple(
        model.joint(i).name for i in range(model.njnt) if int(model.jnt_type[i]) in _ARM_JOINT_TYPES
    )


def arm_dofs(model: mujoco.MjModel) -> np.ndarray:
    """The arm joints' dof addresses."""
    return np.array([model.joint(j).dofadr[0] for j in arm_joints(model)], dtype=int)


#: the custom fields where a model without a payload weld names the payload's grip: the
#: flange body's name (text) and the payload's pose in the flange frame (numeric: pos (m),
#: quat), what the weld's body1 and relpose say in a model that has it
FLANGE_TEXT = "payload_flange"
GRIP_NUMERIC = "payload_grip"


def model_text(model: mujoco.MjModel, name: str) -> str | None:
    """A custom text field's value (None if the model has no text of that name)."""
    for i in range(model.ntext):
        if model.names[int(model.name_textadr[i]) :].split(b"\0", 1)[0].decode() == name:
            adr, size = int(model.text_adr[i]), int(model.text_size[i])
            return bytes(model.text_data[adr : adr + size]).split(b"\0", 1)[0].decode()
    return None


def payload_weld(model: mujoco.MjModel) -> int | None:
    """Id of the payload's weld equality; None in a model compiled without a free payload
    (`rimp_arm.plants.lean`), whose payload is held on the flange for the whole run."""
    # by id, not model.equality(name): a lookup that fails raises, at ~0.1 ms a call
    weld = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, "payload_weld")
    return None if weld < 0 else weld


def payload_grip(model: mujoco.MjModel) -> tuple[int, np.ndarray, np.ndarray]:
    """(flange body id, payload centre (m), payload quaternion) in the flange frame: the
    weld's body1 and compiled relpose, or a lean model's custom fields that hold them."""
    weld = payload_weld(model)
    if weld is not None:
        pose = model.eq_data[weld]
        return int(model.eq_obj1id[weld]), np.array(pose[3:6]), np.array(pose[6:10])
    flange = model_text(model, FLANGE_TEXT)
    if flange is None:
        raise ValueError("the arm model has neither a payload weld nor a payload grip")
    pose = model.numeric(GRIP_NUMERIC).data
    return model.body(flange).id, np.array(pose[0:3]), np.array(pose[3:7])


def flange_body(model: mujoco.MjModel) -> int:
    """Id of the body the payload is welded to (the weld's body1)."""
    return payload_grip(model)[0]


def payload_offset(model: mujoco.MjModel) -> np.ndarray:
    """The welded payload's centre in the flange frame (m): the weld's compiled relpose."""
    return payload_grip(model)[1]


def static_actuator_forces(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Actuator forces (N, or N m at a motor shaft) that hold the arm at rest at data.qpos,
    the welded payload's weight included: moment^T F = qfrc_bias(qvel = 0) on the arm's
    dofs (one actuator per joint). Runs the position and velocity stages."""
    qvel = data.qvel.copy()
    data.qvel[:] = 0.0
    mujoco.mj_fwdPosition(model, data)
    mujoco.mj_fwdVelocity(model, data)
    bias = data.qfrc_bias.copy()
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(
        moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
    )
    data.qvel[:] = qvel
    dofs = arm_dofs(model)
    bias_arm = bias[dofs].copy()
    weld = payload_weld(model)
    if weld is None or data.eq_active[weld]:  # held: welded, or a lean model's for good
        # the weld carries the payload's weight: it acts through the flange's Jacobian at
        # the payload's centre of mass (the constraint-free equivalent of the weld force)
        pid = model.body("payload").id
        f, offset, _ = payload_grip(model)
        if weld is None:  # where the free body would be, on the flange
            point = data.xpos[f] + data.xmat[f].reshape(3, 3) @ offset
        else:
            point = data.xipos[pid]
        jac = np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jac, None, point, f)
        bias_arm += jac[:, dofs].T @ (-model.body_mass[pid] * model.opt.gravity)
    return np.linalg.solve(moment[:, dofs].T, bias_arm)


class Drive:
    """How an arm's actuators hold it at rest, and which of their parameters may differ
    per simulation. This base: torque sources without state (the control that holds a pose
    is the static torque, `static_actuator_forces`). A plant whose actuators carry state
    (a valve's spool and chamber pressures) subclasses it and registers it."""

    name: ClassVar[str] = "torque"
    #: per-simulation parameters of the drive (beyond the payload mass), each a slice of an
    #: mjData field (`slots`), e.g. a valve's live supply pressure in plugin_state
    params: ClassVar[tuple[str, ...]] = ()

    def matches(self, model: mujoco.MjModel) -> bool:
        """Whether this drive drives `model`'s actuators."""
        return True

    def slots(self, model: mujoco.MjModel, param: str) -> tuple[str, np.ndarray]:
        """(mjData field, indices into it) where `param`'s live values are, one per actuator
        that has it."""
        raise KeyError(f"drive {self.name!r} has no parameter {param!r}")

    def check(self, model: mujoco.MjModel, param: str, values) -> np.ndarray:
        """values as an array if `param` may take them; else ValueError naming what is
        allowed."""
        raise KeyError(f"drive {self.name!r} has no parameter {param!r}")

    def rest_act(
        self, model: mujoco.MjModel, data: mujoco.MjData, values: Mapping[str, np.ndarray]
    ) -> np.ndarray:
        """mjData.act that holds the arm at rest at data.qpos, with the drive parameters
        `values` (param -> per-actuator values; the compiled ones where not given)."""
        return np.zeros(model.na)

    def holding_ctrl(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """ctrl (nu,) that keeps the arm at rest at data.qpos with data.act."""
        return static_actuator_forces(model, data)


#: the drives plants registered, the most specific first; `Drive()` claims the rest
DRIVES: list[Drive] = []


def register_drive(cls: type[Drive]) -> type[Drive]:
    """Class decorator: drive_for will offer models to an instance of cls first."""
    DRIVES.insert(0, cls())
    return cls


def drive_for(model: mujoco.MjModel) -> Drive:
    """The drive of `model`: the first registered one that claims it, else `Drive()`."""
    for drive in DRIVES:
        if drive.matches(model):
            return drive
    return Drive()


def set_arm_pose(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    arm_qpos,
    drive: Drive | None = None,
    hold: bool = True,
) -> None:
    """Put the arm at arm_qpos (rad, `arm_joints` order) at rest, the payload on the flange
    if welded, and (hold) set the actuator states and controls that hold it there (the
    drive's `rest_act` and `holding_ctrl` at the compiled drive parameters; a caller with
    other parameters sets them itself). Runs mj_forward."""
    drive = drive_for(model) if drive is None else drive
    arm_qpos = np.asarray(arm_qpos, dtype=float)
    for name, q in zip(arm_joints(model), arm_qpos, strict=True):
        data.joint(name).qpos = q
    data.qvel[:] = 0.0
    mujoco.mj_kinematics(model, data)
    weld = payload_weld(model)
    if weld is not None and data.eq_active[weld]:
        f = flange_body(model)
        pos = data.xpos[f] + data.xmat[f].reshape(3, 3) @ payload_offset(model)
        data.joint("payload_free").qpos = np.concatenate([pos, data.xquat[f]])
    if hold:
        data.act[:] = drive.rest_act(model, data, {})
        data.ctrl[:] = drive.holding_ctrl(model, data)
    mujoco.mj_forward(model, data)


def holding_ctrl(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """ctrl (nu,) that keeps the arm at rest at data.qpos with data.act (its drive's)."""
    return drive_for(model).holding_ctrl(model, data)


def fill_home_keyframe(model: mujoco.MjModel, home_qpos: Sequence[float]) -> None:
    """Write the keyframe `home`: the arm held at rest at home_qpos (rad), payload welded."""
    data = mujoco.MjData(model)
    key = model.key("home").id
    set_arm_pose(model, data, home_qpos)
    model.key_qpos[key] = data.qpos
    model.key_act[key] = data.act
    model.key_ctrl[key] = data.ctrl


def set_payload_mass(model: mujoco.MjModel, mass_kg: float) -> None:
    """Change the payload's mass (kg) in place, scaling its inertia, then mj_setConst.

    In a Batch: `batch.body('payload').mass = m; batch.body('payload').inertia = ...;
    batch.set_const()` gives each simulation its own payload (see rimp_arm.sim).
    """
    positive("payload_mass (kg)", mass_kg)
    pid = model.body("payload").id
    scale = mass_kg / model.body_mass[pid]
    model.body_mass[pid] = mass_kg
    model.body_inertia[pid] *= scale
    mujoco.mj_setConst(model, mujoco.MjData(model))
