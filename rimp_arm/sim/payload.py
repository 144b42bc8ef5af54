"""The Simulator's payload: held on the flange (rigidly, its mass and inertia part of the
forearm's per simulation, or by the model's weld), released, gripped where it lies, its
mass per simulation, and its body pose in records while it is held. A model compiled
without a free payload (`rimp_arm.plants.lean`) has no weld: its payload is held rigidly for
the whole run, and what would release it refuses."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from rimp_arm.arm import flange_body, payload_offset, payload_weld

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


class PayloadHold:
    """The Simulator's part that holds, releases and grips the payload (a mixin: it uses
    the Simulator's model, batch, nsim and hold)."""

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
