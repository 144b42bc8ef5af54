"""The simulation engine: nsim simulations of one model on `mujoco.batch.Batch`.

Physics runs at the model's timestep (1 kHz); one controller interval is one
`Batch.rollout` with that interval's control profile. Events (a payload drop or pick-up, a
step of a drive parameter) happen at physics-step boundaries: the runner splits an interval
that contains one. The arm is whatever `rimp_arm.arm` describes; how its actuators hold it
at rest and which of their parameters differ per simulation, its `Drive` says. This module
never imports loggers; it hands records to the caller.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import mujoco
import numpy as np
from mujoco.batch import Batch, SimulationError

from rimp_arm.arm import (
    Drive,
    arm_joints,
    drive_for,
    flange_body,
    payload_grip,
    payload_offset,
    payload_weld,
    set_arm_pose,
)

#: what every rollout records, (nsim, nstep, ...) each: what the metrics need (joint angles,
#: the tool point); a sink asks for more with `fields` (the logs: velocities, drive states,
#: forces, body poses), and runs without one do not pay for them (about 0.4 us a step)
RECORD = ("qpos", "site_xpos")
#: a pick-up grips the payload only this close to the grip point (m)
GRIP_DISTANCE_M = 0.1
#: how the payload a run starts with on the flange is held. "rigid": its mass and inertia
#: become part of the forearm's (per simulation) and its free body waits, weightless, out
#: of reach of anything (a step within about 10% of a forearm that carried it rigidly: no
#: weld rows, no contacts) until it is dropped; "weld": the model's soft weld equality on
#: the free body (the reference the rigid hold is tested against, tests/test_hold.py). A
#: pick-up always grips with the weld: the floor carries part of the part while the
#: gripper closes.
HOLD_MODES = ("rigid", "weld")
#: where a held payload's free body waits in "rigid" mode (m, world)
PARK_M = (0.0, 0.0, 1000.0)


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v (..., 3) rotated by unit quaternions q (..., 4) (w, x, y, z)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a b of quaternions (..., 4) (w, x, y, z)."""
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    w = aw * bw - (av * bv).sum(-1, keepdims=True)
    return np.concatenate([w, aw * bv + bw * av + np.cross(av, bv)], axis=-1)


def _rotation(quat: np.ndarray) -> np.ndarray:
    r = np.empty(9)
    mujoco.mju_quat2Mat(r, np.asarray(quat, dtype=float))
    return r.reshape(3, 3)


def combined_inertial(
    bodies: Sequence[tuple[float, np.ndarray, np.ndarray, np.ndarray]],
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Mass (kg), centre of mass (m), principal-axes quaternion and principal inertias
    (kg m^2) of rigidly joined bodies, each (mass, com, iquat, inertia) in one frame (the
    parallel-axis theorem; what MuJoCo's body_mass, ipos, iquat, inertia hold)."""
    mass = sum(m for m, _, _, _ in bodies)
    com = sum(m * np.asarray(c, float) for m, c, _, _ in bodies) / mass
    tensor = np.zeros((3, 3))
    for m, c, q, inertia in bodies:
        r = _rotation(q)
        d = np.asarray(c, float) - com
        tensor += r @ np.diag(inertia) @ r.T + m * (d @ d * np.eye(3) - np.outer(d, d))
    principal, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:
        axes[:, 0] *= -1.0
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, axes.flatten())
    return mass, com, quat, principal


@dataclass(frozen=True)
class PlantParams:
    """Per-simulation plant parameters: payload mass (kg) and the drive's parameters
    (`Drive.params`, e.g. a valve's supply pressure in Pa), each (nsim,) or (nsim, n)."""

    payload_mass: np.ndarray  # (nsim,)
    drive: Mapping[str, np.ndarray] = field(default_factory=dict)


def steps_per_period(period: float, timestep: float, what: str = "period") -> int:
    """Whole number of physics steps in `period` (s); ValueError if it is not one."""
    n = period / timestep
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        raise ValueError(
            f"{what} {period!r} s is not a whole number of physics steps of {timestep!r} s"
        )
    return k


class HoldError(ValueError):
    """Simulation `sim` cannot be held at its start pose (`error`: the hold computation's)."""

    def __init__(self, sim: int, error: ValueError) -> None:
        super().__init__(f"simulation {sim}: {error}")
        self.sim, self.error = sim, error


class Simulator:
    """nsim simulations of `model` (an arm as `rimp_arm.arm` describes it).

    drive: how its actuators hold it and which of their parameters differ per simulation
    (default the registered drive that claims the model, `rimp_arm.arm.drive_for`).
    command_scale: ctrl = command_scale x the control given to `rollout` (per actuator),
    e.g. a motor's peak torque (N m) for laws whose output is normalised to [-1, 1]; None:
    ctrl is the control itself. hold: how a gripped payload is held,
    one of HOLD_MODES (default `Simulator.hold_mode`, "rigid")."""

    #: the hold mode of simulators made without `hold`
    hold_mode: ClassVar[str] = "rigid"

    def __init__(
        self,
        model: mujoco.MjModel,
        nsim: int = 1,
        nthread: int = 1,
        command_scale: np.ndarray | None = None,
        hold: str | None = None,
        drive: Drive | None = None,
    ) -> None:
        if nsim < 1:
            raise ValueError(f"nsim must be >= 1, got {nsim}")
        self.hold = Simulator.hold_mode if hold is None else hold
        if self.hold not in HOLD_MODES:
            raise ValueError(f"hold {self.hold!r}: allowed: {', '.join(HOLD_MODES)}")
        self.model = model
        self.nsim = int(nsim)
        self.batch = Batch(model, self.nsim, nthread=nthread)
        self.timestep = float(model.opt.timestep)
        self._find_arm(model)
        self._find_payload(model)
        self._find_drive(model, drive)
        self.command_scale = None if command_scale is None else np.asarray(command_scale, float)
        #: whether the batch holds per-simulation model fields (else get_model(i) is the
        #: model itself, and reset need not copy it)
        self._per_sim_model = False
        self._scratch = mujoco.MjData(model)
        self.step_count = 0

    def _find_arm(self, model: mujoco.MjModel) -> None:
        """The arm's joints and their addresses in qpos and qvel."""
        #: the arm's joints (rimp_arm.arm.arm_joints), the order of arm_qpos and arm_qvel
        self.joints = arm_joints(model)
        self.arm_qpos_adr = np.array([model.joint(j).qposadr[0] for j in self.joints])
        self.arm_dof_adr = np.array([model.joint(j).dofadr[0] for j in self.joints])
        a = self.arm_qpos_adr
        contiguous = np.array_equal(a, np.arange(a[0], a[0] + len(a)))
        self._arm_q = slice(int(a[0]), int(a[0]) + len(a)) if contiguous else a

    def _find_payload(self, model: mujoco.MjModel) -> None:
        """The payload, its weld to the flange and what holding it needs. A model compiled
        without a free payload (`rimp_arm.plants.lean`) has no weld: its payload is held
        rigidly for the whole run."""
        #: the payload's weld (None: the model has no free payload, `free_payload`)
        self.weld = payload_weld(model)
        self.free_payload = self.weld is not None
        if not self.free_payload and self.hold != "rigid":
            raise ValueError(
                f"hold {self.hold!r} needs the payload's free body and weld: this model was "
                "compiled without them (a lean model, [scenario] lean = true); allowed: hold "
                "'rigid', or a model compiled with every feature (lean = false)"
            )
        self.payload = model.body("payload").id
        self.forearm = flange_body(model)
        p = self.payload
        if np.any(model.body_ipos[p] != 0) or np.any(model.body_iquat[p] != (1, 0, 0, 0)):
            raise ValueError("the payload's frame must be its principal frame at its centre")
        f = self.forearm
        #: the forearm's own inertial (mass, ipos, iquat, inertia), without a held payload
        self._forearm_bare = tuple(
            np.array(a[f])
            for a in (model.body_mass, model.body_ipos, model.body_iquat, model.body_inertia)
        )
        if self.free_payload:
            qadr = model.joint("payload_free").qposadr[0]
            dadr = model.joint("payload_free").dofadr[0]
            self._payload_q, self._payload_v = slice(qadr, qadr + 7), slice(dadr, dadr + 6)
        #: per simulation: whether the payload is held ("rigid" mode), and its pose in the
        #: forearm frame while it is (position m, quaternion)
        self.held = np.zeros(self.nsim, dtype=bool)
        self._rel_pos = np.zeros((self.nsim, 3))
        self._rel_quat = np.tile([1.0, 0.0, 0.0, 0.0], (self.nsim, 1))
        if self.free_payload and self.hold == "rigid" and model.ngravcomp == 0:
            raise ValueError(
                "hold 'rigid' parks the held payload weightless (body_gravcomp): the model "
                "needs a body with gravcomp for MuJoCo to evaluate it (rimp_arm.model gives "
                "the payload a negligible one)"
            )
        self._inertia_per_kg = model.body_inertia[self.payload] / model.body_mass[self.payload]

    def _find_drive(self, model: mujoco.MjModel, drive: Drive | None) -> None:
        """The drive and its parameters: compiled, and each simulation's nominal."""
        self.drive = drive_for(model) if drive is None else drive
        self._slots = {p: self.drive.slots(model, p) for p in self.drive.params}
        fresh = mujoco.MjData(model)
        #: each drive parameter's compiled values, one per actuator that has it
        self.compiled = {p: getattr(fresh, f)[i].copy() for p, (f, i) in self._slots.items()}
        #: each simulation's nominal drive parameters, (nsim, n) each: the compiled ones
        #: unless reset() was given per-simulation values; events that scale one scale these
        self.nominal = {
            p: np.broadcast_to(v, (self.nsim, len(v))).copy() for p, v in self.compiled.items()
        }
        #: (simulation, one line) per thing that went wrong in a run (a refused pick-up, ...)
        self.problems: list[tuple[int, str]] = []
        #: simulation -> the MuJoCo error that stopped it (it keeps its state; the others run)
        self.errors: dict[int, str] = {}
        #: fields every rollout records (RECORD plus what sinks asked for)
        self.record: tuple[str, ...] = RECORD
        self._out: dict[int, dict[str, np.ndarray]] = {}
        self._records: dict[int, list] = {}
        self._qpos = self.batch.bind("qpos")  # a live view of the states
        self._ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)
        #: Batch.rollout's own validation costs ~15 us a call, as much as a 1 ms step: with
        #: the pinned mujoco==4.0.1 the engine calls its core directly, with buffers it
        #: allocated and checked once (tests/test_engine.py compares both paths)
        self.fast_rollout = hasattr(self.batch, "_b") and hasattr(self.batch, "_check")

    def record_also(self, fields: Sequence[str]) -> None:
        """Record these mjData fields too (e.g. "xpos", "xquat" for body poses)."""
        record = tuple(dict.fromkeys((*self.record, *fields)))
        for name in record:
            if not hasattr(self._scratch, name):
                raise ValueError(f"cannot record {name!r}: not an mjData field")
        if record != self.record:
            self.record = record
            self._out.clear()
            self._records.clear()

    # --- per-simulation parameters -------------------------------------------------

    def drive_param(self, param: str) -> np.ndarray:
        """Live values of a drive parameter (e.g. "supply_pressure", Pa), (nsim, n): a copy."""
        field_name, idx = self._slot(param)
        return self.batch.bind(field_name)[:, idx]

    def set_drive_param(self, param: str, values, ids: Sequence[int] | None = None) -> None:
        """Live values of a drive parameter for simulations ids (default all): scalar, (n,)
        one per simulation, or (n, k) one per actuator; from the next step. The drive
        checks them (ValueError naming what is allowed)."""
        field_name, idx = self._slot(param)
        sel = np.arange(self.nsim) if ids is None else np.asarray(ids, dtype=int)
        p = self.drive.check(self.model, param, values)
        if p.ndim == 1:
            p = p[:, None]
        state = self.batch.bind(field_name)
        state[np.ix_(sel, idx)] = np.broadcast_to(p, (len(sel), len(idx)))

    def _slot(self, param: str) -> tuple[str, np.ndarray]:
        if param not in self._slots:
            allowed = ", ".join(self._slots) or "none"
            raise KeyError(f"drive parameter {param!r}: the {self.drive.name} drive has {allowed}")
        return self._slots[param]

    def set_payload_mass(self, mass_kg) -> None:
        """Payload mass per simulation (kg), inertia scaled with it; runs set_const."""
        mass = np.broadcast_to(np.asarray(mass_kg, dtype=float), (self.nsim,))
        if np.any(~np.isfinite(mass)) or np.any(mass <= 0):
            raise ValueError(f"payload_mass must be > 0 kg, got {mass_kg!r}")
        self._per_sim_model = True
        self.batch.body("payload").mass = mass[:, None]
        self.batch.body("payload").inertia = mass[:, None] * self._inertia_per_kg
        if self.held.any():  # the forearm carries the new mass
            self._set_forearm(np.flatnonzero(self.held))
        self.batch.set_const()

    def payload_mass(self) -> np.ndarray:
        m = self.batch.expanded("body_mass")
        if m is None:
            return np.full(self.nsim, self.model.body_mass[self.payload])
        return m[:, self.payload].copy()

    def weld_active(self) -> np.ndarray:
        """Whether each simulation holds its payload (by the weld, or rigidly)."""
        if not self.free_payload:
            return self.held.copy()
        return self.held | (self.batch.bind("eq_active")[:, self.weld] != 0)

    def _need_free_payload(self, what: str) -> None:
        if not self.free_payload:
            raise ValueError(
                f"{what} needs the payload's free body: this model was compiled without it "
                "(a lean model of a run without payload events, [scenario] lean = true); "
                "allowed: a model compiled with every feature (lean = false)"
            )

    # --- holding the payload rigidly -------------------------------------------------

    def _set_forearm(self, ids: np.ndarray) -> None:
        """The forearm's inertial of simulations ids: its own plus, where held, the
        payload's at its grip pose (no set_const)."""
        mass, ipos = self.batch.expand("body_mass"), self.batch.expand("body_ipos")
        iquat, inertia = self.batch.expand("body_iquat"), self.batch.expand("body_inertia")
        # a free payload parked while held is weightless; a lean model's is never simulated
        gravcomp = self.batch.expand("body_gravcomp") if self.free_payload else None
        self._per_sim_model = True
        f, p = self.forearm, self.payload
        done: dict[tuple, tuple] = {}  # simulations with the same payload and grip: one sum
        for i in ids:
            key = (bool(self.held[i]), float(mass[i, p]), *self._rel_pos[i], *self._rel_quat[i])
            if key not in done:
                parts = [self._forearm_bare]
                if self.held[i]:
                    parts.append(
                        (mass[i, p], self._rel_pos[i], self._rel_quat[i], inertia[i, p].copy())
                    )
                done[key] = combined_inertial(parts)
            mass[i, f], ipos[i, f], iquat[i, f], inertia[i, f] = done[key]
            if gravcomp is not None:
                gravcomp[i, p] = 1.0 if self.held[i] else 0.0

    def _hold(self, ids: np.ndarray, rel_pos: np.ndarray, rel_quat: np.ndarray) -> None:
        """Hold the payload of simulations ids (at rest, at reset) rigidly at (rel_pos,
        rel_quat) in the forearm frame; its free body waits at PARK_M, weightless."""
        self.held[ids] = True
        self._rel_pos[ids], self._rel_quat[ids] = rel_pos, rel_quat
        self._set_forearm(ids)
        self.batch.set_const(ids)
        if not self.free_payload:
            return
        qpos, qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        qpos[np.ix_(ids, np.arange(7) + self._payload_q.start)] = (*PARK_M, 1.0, 0.0, 0.0, 0.0)
        qvel[np.ix_(ids, np.arange(6) + self._payload_v.start)] = 0.0
        self.batch.bind("eq_active")[ids, self.weld] = 0.0

    def _release(self, ids: np.ndarray) -> None:
        """Let go of a rigidly held payload: its free body takes the pose and velocity of
        the point of the forearm it was held at."""
        qpos, qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        f, res = self.forearm, np.zeros(6)
        for i in ids:
            model = self.batch.get_model(int(i))
            d = self.batch.get_data(int(i))
            mujoco.mj_forward(model, d)
            rot = d.xmat[f].reshape(3, 3)
            pos = d.xpos[f] + rot @ self._rel_pos[i]
            quat = _quat_mul(d.xquat[f], self._rel_quat[i])
            # the forearm's velocity at its frame origin (rot, lin), world orientation
            # (mjOBJ_XBODY: the frame; mjOBJ_BODY would give it at the centre of mass)
            mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_XBODY, f, res, 0)
            omega, lin = res[:3], res[3:] + np.cross(res[:3], pos - d.xpos[f])
            qpos[i, self._payload_q] = (*pos, *quat)
            qvel[i, self._payload_v] = (*lin, *(_rotation(quat).T @ omega))
            self.held[i] = False
        self._set_forearm(np.asarray(ids, dtype=int))
        self.batch.set_const(np.asarray(ids, dtype=int))

    def _fix_payload_records(self, out: dict[str, np.ndarray]) -> None:
        """Body poses of a held payload: the forearm's composed with the grip pose (its
        free body waits elsewhere in "rigid" mode)."""
        h, f, p = np.flatnonzero(self.held), self.forearm, self.payload
        xquat_f = out["xquat"][h, :, f] if "xquat" in out else None
        if "xpos" in out:
            if xquat_f is None:
                raise ValueError("recording xpos of a rigidly held payload needs xquat too")
            rel = np.broadcast_to(self._rel_pos[h][:, None], xquat_f[..., 1:].shape)
            out["xpos"][h, :, p] = out["xpos"][h, :, f] + _quat_rotate(xquat_f, rel)
        if xquat_f is not None:
            out["xquat"][h, :, p] = _quat_mul(xquat_f, self._rel_quat[h][:, None])

    def data(self, i: int) -> mujoco.MjData:
        """Simulation i's MjData with its derived fields computed (mj_forward), a held
        payload's body pose where it is held."""
        d = self.batch.get_data(i)
        mujoco.mj_forward(self.batch.get_model(i), d)
        if self.held[i]:
            f, p = self.forearm, self.payload
            d.xpos[p] = d.xpos[f] + d.xmat[f].reshape(3, 3) @ self._rel_pos[i]
            d.xquat[p] = _quat_mul(d.xquat[f], self._rel_quat[i])
            d.xmat[p] = _rotation(d.xquat[p]).flatten()
        return d

    # --- state -----------------------------------------------------------------------

    def reset(
        self, arm_qpos, params: PlantParams | None = None, payload_at: Sequence[float] | None = None
    ) -> None:
        """All simulations at rest at arm_qpos (rad) with the actuator states that hold the
        arm (per simulation, from its payload mass and drive parameters). The payload is held on the
        flange (rigidly or by the weld, per `hold`), or, with payload_at (m, world), released
        and resting there (for pick-up)."""
        self.batch.reset(keyframe=self.model.key("home").id)
        if self.held.any():  # the forearm's own inertial again
            was = np.flatnonzero(self.held)
            self.held[:] = False
            self._set_forearm(was)
            self.batch.set_const(was)
        if self.free_payload and self.batch.expanded("eq_data") is not None:
            # a pick-up's grip: the weld's again
            self.batch.expand("eq_data")[:, self.weld] = self.model.eq_data[self.weld]
        if payload_at is not None:
            self._need_free_payload("a released payload at reset (payload_at)")
        if params is not None:
            self.set_payload_mass(params.payload_mass)
            for p, v in params.drive.items():
                self.set_drive_param(p, v)
                self.nominal[p] = self.drive_param(p).copy()
        masses = self.payload_mass()
        live = {p: self.drive_param(p) for p in self._slots}
        qpos, act = self.batch.bind("qpos"), self.batch.bind("act")
        ctrl = self.batch.bind("ctrl")
        cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for i in range(self.nsim):
            values = {p: v[i] for p, v in live.items()}
            key = (float(masses[i]), *(float(x) for v in values.values() for x in v))
            if key not in cache:
                model = self._sim_model(i)
                d = self._scratch
                mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
                if payload_at is not None:
                    d.eq_active[self.weld] = 0
                    d.joint("payload_free").qpos = (*payload_at, 1.0, 0.0, 0.0, 0.0)
                set_arm_pose(model, d, arm_qpos, self.drive, hold=False)  # held just below
                d.act[:] = self.drive.rest_act(model, d, values)
                cache[key] = (d.qpos.copy(), d.act.copy(), self.drive.holding_ctrl(model, d))
            qpos[i], act[i], ctrl[i] = cache[key]
        if payload_at is not None:
            self.payload_drop()
        self.batch.bind("qvel")[:] = 0.0
        if payload_at is None and self.hold == "rigid":
            _, rel_pos, rel_quat = payload_grip(self.model)  # the weld's pose: the flange
            self._hold(np.arange(self.nsim), rel_pos, rel_quat)
        self.batch.forward()
        self.step_count = 0
        self.problems = []

    def reset_ids(
        self,
        ids: np.ndarray,
        arm_qpos: np.ndarray,
        values: Sequence[Mapping[str, float]],
        payload_at: Sequence[float] | None = None,
    ) -> None:
        """Simulations ids at rest at arm_qpos (rad), held there, the others running on
        untouched (what a fresh `reset` gives them: a vectorised environment resets each
        sub-environment when its episode ends). values[j]: simulation ids[j]'s parameters
        ({"payload_mass": kg, and drive parameters such as "supply_pressure": Pa}), {} for
        the compiled ones (as `Plant.reset` fills them in). HoldError if one cannot be
        held there."""
        ids = np.asarray(ids, dtype=int)
        model, b = self.model, self.batch
        if payload_at is not None:
            self._need_free_payload("a released payload at reset (payload_at)")
        b.reset(ids, keyframe=model.key("home").id)
        self._reset_fields(ids, values)
        self._reset_states(ids, arm_qpos, payload_at)
        if payload_at is not None:
            self.payload_drop(ids)
        b.bind("qvel")[ids] = 0.0
        if payload_at is None and self.hold == "rigid":
            _, rel_pos, rel_quat = payload_grip(model)  # the weld's pose: the flange
            self._hold(ids, rel_pos, rel_quat)
        b.forward(ids)
        done = set(ids.tolist())
        for i in done:
            self.errors.pop(i, None)
        self.problems = [(i, text) for i, text in self.problems if i not in done]

    def _reset_fields(self, ids: np.ndarray, values: Sequence[Mapping[str, float]]) -> None:
        """Simulations ids' model fields as compiled, then their given payload mass and
        drive parameters (`reset_ids`' values)."""
        model, b, p = self.model, self.batch, self.payload
        was = ids[self.held[ids]]
        if len(was):  # the forearm's own inertial again
            self.held[was] = False
            self._set_forearm(was)
        if b.expanded("body_gravcomp") is not None:  # the compiled value, as a fresh reset
            b.expand("body_gravcomp")[ids, p] = model.body_gravcomp[p]
        if self.free_payload and b.expanded("eq_data") is not None:  # a pick-up's grip again
            b.expand("eq_data")[ids, self.weld] = model.eq_data[self.weld]
        given = np.array([bool(v) for v in values])
        if given.any() or b.expanded("body_mass") is not None:
            # Plant.reset: any value given -> payload mass (and supply) set explicitly,
            # the compiled value for the one not given; none -> the compiled fields
            compiled_mass = float(model.body_mass[p])
            mass = np.array([v.get("payload_mass", compiled_mass) for v in values])
            self._per_sim_model = True
            bm, bi = b.expand("body_mass"), b.expand("body_inertia")
            bm[ids, p] = np.where(given, mass, compiled_mass)
            bi[ids, p] = np.where(
                given[:, None], mass[:, None] * self._inertia_per_kg, model.body_inertia[p]
            )
            b.set_const(ids)
        for param in self.drive.params:  # e.g. the hydraulic arm's supply pressure
            compiled = self.compiled[param][0]
            given_values = np.array([v.get(param, compiled) for v in values], dtype=float)
            sel = ids[given]
            if len(sel):
                self.set_drive_param(param, given_values[given], sel)
            self.nominal[param][ids] = self.drive_param(param)[ids]

    def _reset_states(
        self, ids: np.ndarray, arm_qpos: np.ndarray, payload_at: Sequence[float] | None
    ) -> None:
        """Simulations ids at rest at arm_qpos, held by their drive: qpos, act and ctrl,
        solved once per payload mass and drive parameters (HoldError if not possible)."""
        b = self.batch
        masses = self.payload_mass()
        live = {param: self.drive_param(param) for param in self.drive.params}
        qpos, act, ctrl = b.bind("qpos"), b.bind("act"), b.bind("ctrl")
        cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for i in ids:
            drive_values = {param: v[i] for param, v in live.items()}
            key = (float(masses[i]), *(float(x) for v in drive_values.values() for x in v))
            if key not in cache:
                m = self._sim_model(int(i))
                d = self._scratch
                mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
                if payload_at is not None:
                    d.eq_active[self.weld] = 0
                    d.joint("payload_free").qpos = (*payload_at, 1.0, 0.0, 0.0, 0.0)
                try:
                    set_arm_pose(m, d, arm_qpos, self.drive, hold=False)
                    d.act[:] = self.drive.rest_act(m, d, drive_values)
                except ValueError as exc:
                    raise HoldError(int(i), exc) from None
                cache[key] = (d.qpos.copy(), d.act.copy(), self.drive.holding_ctrl(m, d))
            qpos[i], act[i], ctrl[i] = cache[key]

    def _sim_model(self, i: int) -> mujoco.MjModel:
        """Simulation i's model for the hold computation (the batch's own where none
        differs)."""
        return self.batch.get_model(i) if self._per_sim_model else self.model

    def arm_qpos(self) -> np.ndarray:
        """Joint positions (rad), (nsim, njoint)."""
        return self._qpos[:, self._arm_q].copy()

    def arm_qvel(self) -> np.ndarray:
        """Joint velocities (rad/s), (nsim, njoint)."""
        return self.batch.bind("qvel")[:, self.arm_dof_adr]

    # --- stepping ----------------------------------------------------------------------

    def rollout(self, control: np.ndarray) -> dict[str, np.ndarray]:
        """Advance every simulation by control.shape[1] physics steps with the controls
        control (nsim, nstep, nu) (ctrl itself, or times `command_scale` if set). Returns
        the records of `self.record` (RECORD unless `record_also` added fields),
        (nsim, nstep, ...), in buffers reused by the next call of the same length (copy to
        keep)."""
        nstep = control.shape[1]
        if self.command_scale is not None:
            control = control * self.command_scale
        out = self._out.get(nstep)
        if out is None:
            out = {}
            for name in self.record:
                shape = getattr(self._scratch, name).shape
                out[name] = np.empty((self.nsim, nstep, *shape), dtype=np.float64)
            self._out[nstep] = out
            self._records[nstep] = [(name, 0, buf) for name, buf in out.items()]
        if (
            self.fast_rollout
            and control.dtype == np.float64
            and control.flags.c_contiguous
            and control.shape == (self.nsim, nstep, self.model.nu)
        ):
            b = self.batch
            try:
                b._check(
                    None, b._b.rollout(None, nstep, control, self._ctrl_spec, self._records[nstep])
                )
            except SimulationError as exc:  # theirs alone: the others ran to completion
                self._note_errors(exc)
        else:
            try:
                self.batch.rollout(nstep, control=control, record=self.record, out=out)
            except SimulationError as exc:
                self._note_errors(exc)
        if self.held.any() and ("xpos" in out or "xquat" in out):
            self._fix_payload_records(out)
        self.step_count += nstep
        return out

    def _note_errors(self, exc: SimulationError) -> None:
        for i in np.asarray(exc.ids).tolist():
            self.errors.setdefault(int(i), self.batch.error(int(i)) or "a MuJoCo error")

    def warnings(self) -> np.ndarray:
        """MuJoCo warning counts per simulation (mjData.warning[:].number summed)."""
        # batch.warning is (nsim, mjNWARNING, 2): mjWarningStat's (lastinfo, number)
        return np.asarray(self.batch.warning)[:, :, 1].sum(axis=1)

    # --- events ----------------------------------------------------------------------

    def payload_drop(self, ids: Sequence[int] | None = None) -> None:
        """Release the payload: the weld deactivates (or the rigid hold ends) and the
        payload falls."""
        self._need_free_payload("a payload drop")
        sel = np.arange(self.nsim) if ids is None else np.asarray(ids, dtype=int)
        if self.held[sel].any():
            self._release(sel[self.held[sel]])
        self.batch.bind("eq_active")[sel, self.weld] = 0.0

    def payload_pickup(
        self, ids: Sequence[int] | None = None, max_distance: float = GRIP_DISTANCE_M
    ) -> list[int]:
        """Grip the payload where it is: the weld activates with the current relative pose
        of payload and forearm, so nothing jumps (the gripper closes on the part). Only
        where the payload's centre is within max_distance (m) of the grip point (the
        welded payload's centre, `payload_offset` in the forearm frame); returns the
        simulations where it was too far (the grip is refused there, and noted in
        `problems`)."""
        self._need_free_payload("a payload pick-up")
        sel = np.arange(self.nsim) if ids is None else np.asarray(ids)
        eq_data = self.batch.expand("eq_data")
        fore = self.forearm
        offset = payload_offset(self.model)
        refused, gripped = [], []
        for i in sel:
            if self.held[i]:
                continue  # it is in the gripper already
            d = self.batch.get_data(int(i))
            mujoco.mj_kinematics(self.batch.get_model(int(i)), d)
            grip = d.xpos[fore] + d.xmat[fore].reshape(3, 3) @ offset
            dist = float(np.linalg.norm(d.xpos[self.payload] - grip))
            if dist > max_distance:
                refused.append(int(i))
                self.problems.append(
                    (
                        int(i),
                        f"pick-up at t = {self.step_count * self.timestep:g} s refused: the "
                        f"payload is {dist:.3f} m from the grip point (allowed {max_distance:g} m)",
                    )
                )
                continue
            gripped.append(int(i))
            rot = d.xmat[fore].reshape(3, 3)
            rel = rot.T @ (d.xpos[self.payload] - d.xpos[fore])
            q = np.empty(4)
            qinv = np.empty(4)
            mujoco.mju_negQuat(qinv, d.xquat[fore])
            mujoco.mju_mulQuat(q, qinv, d.xquat[self.payload])
            # weld eq_data: anchor (3), relpose pos (3) and quat (4), torquescale
            eq_data[i, self.weld, 3:6] = rel
            eq_data[i, self.weld, 6:10] = q
        if gripped:
            self.batch.bind("eq_active")[np.array(gripped), self.weld] = 1.0
        return refused
