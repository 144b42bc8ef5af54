"""Reference paths r(t) in joint space: joint-space splines, and Cartesian straight lines
and circles of the tool point mapped through the arm's inverse kinematics (the closed form
of a waist-shoulder-elbow chain, `ArmGeometry`; another arm gets joint-space paths, its
tool point by MuJoCo's forward kinematics, `ChainKinematics`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from scipy.interpolate import CubicSpline

from rimp_arm.arm import arm_joints


class UnreachableError(ValueError):
    """A Cartesian point the arm cannot reach within its joint limits."""


@dataclass(frozen=True)
class ArmGeometry:
    """Lengths (m) of the arm's kinematic chain, read from the compiled model."""

    shoulder_height: float  # world z of the shoulder axis
    shoulder_offset: float  # radial offset of the shoulder axis from the waist axis
    upper_arm: float  # shoulder axis to elbow axis
    forearm: float  # elbow axis to the tool site
    lower: np.ndarray  # joint lower limits (rad)
    upper: np.ndarray  # joint upper limits (rad)
    joints: tuple[str, ...] = ("waist", "shoulder", "elbow")

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> ArmGeometry | ChainKinematics:
        """The closed-form geometry of a waist-shoulder-elbow arm, or MuJoCo's kinematics
        of any other (joint-space references only)."""
        joints = arm_joints(model)
        names = ("turret", "upper_arm", "forearm")
        if len(joints) != 3 or any(
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) < 0 for n in names
        ):
            return ChainKinematics(model)
        turret = model.body("turret").pos
        shoulder = model.body("upper_arm").pos
        elbow = model.body("forearm").pos
        tool = model.site("tool").pos
        if (
            abs(shoulder[1]) > 1e-12
            or abs(elbow[1]) + abs(elbow[2]) + abs(tool[1]) + abs(tool[2]) > 1e-12
        ):
            raise ValueError("ArmGeometry expects a planar shoulder-elbow chain along x")
        rng = np.array([model.joint(j).range for j in joints])
        return cls(
            joints=joints,
            shoulder_height=float(turret[2] + shoulder[2]),
            shoulder_offset=float(shoulder[0]),
            upper_arm=float(elbow[0]),
            forearm=float(tool[0]),
            lower=rng[:, 0],
            upper=rng[:, 1],
        )

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Tool point (m, world) of joint positions q (..., 3)."""
        q = np.asarray(q, dtype=float)
        w, s, e = q[..., 0], q[..., 1], q[..., 2]
        rho = self.shoulder_offset + self.upper_arm * np.cos(s) + self.forearm * np.cos(s + e)
        z = self.shoulder_height + self.upper_arm * np.sin(s) + self.forearm * np.sin(s + e)
        return np.stack([rho * np.cos(w), rho * np.sin(w), z], axis=-1)

    def inverse(self, p: np.ndarray) -> np.ndarray:
        """Joint positions (rad) putting the tool at p (..., 3), elbow below the line from
        shoulder to tool (elbow < 0, as at `home`). Raises UnreachableError."""
        p = np.asarray(p, dtype=float)
        w = np.arctan2(p[..., 1], p[..., 0])
        rho = np.hypot(p[..., 0], p[..., 1]) - self.shoulder_offset
        h = p[..., 2] - self.shoulder_height
        a, b = self.upper_arm, self.forearm
        c = (rho**2 + h**2 - a**2 - b**2) / (2 * a * b)
        bad = ~(np.abs(c) <= 1.0)
        e = -np.arccos(np.clip(c, -1.0, 1.0))
        s = np.arctan2(h, rho) - np.arctan2(b * np.sin(e), a + b * np.cos(e))
        q = np.stack([w, s, e], axis=-1)
        outside = bad | np.any((q < self.lower) | (q > self.upper), axis=-1)
        if np.any(outside):
            idx = np.argwhere(np.atleast_1d(outside))[0][0]
            point = np.atleast_2d(p)[idx]
            qq = np.atleast_2d(q)[idx]
            why = (
                "beyond the arm's reach"
                if np.atleast_1d(bad)[idx]
                else "outside the joint limits "
                + ", ".join(
                    f"{j} {v:+.3f} not in [{lo:+.2f}, {hi:+.2f}]"
                    for j, v, lo, hi in zip(self.joints, qq, self.lower, self.upper, strict=True)
                    if not lo <= v <= hi
                )
            )
            raise UnreachableError(
                f"point ({point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f}) m is unreachable: {why}"
            )
        return q


class ChainKinematics:
    """Forward kinematics of any arm by MuJoCo (the site `tool`); no inverse kinematics, so
    only joint-space references."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.joints = arm_joints(model)
        rng = np.array([model.joint(j).range for j in self.joints])
        self.lower, self.upper = rng[:, 0], rng[:, 1]
        self._qadr = np.array([model.joint(j).qposadr[0] for j in self.joints])
        self._site = model.site("tool").id
        self._data = mujoco.MjData(model)

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Tool point (m, world) of joint positions q (..., njoint)."""
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, q.shape[-1])
        out = np.empty((len(flat), 3))
        d = self._data
        for k, qk in enumerate(flat):
            d.qpos[self._qadr] = qk
            mujoco.mj_kinematics(self.model, d)
            out[k] = d.site_xpos[self._site]
        return out.reshape(*q.shape[:-1], 3)

    def inverse(self, p: np.ndarray) -> np.ndarray:
        raise UnreachableError(
            f"Cartesian references need a waist-shoulder-elbow arm; this one has joints "
            f"{', '.join(self.joints)}: allowed: a joint_spline reference"
        )


class Reference:
    """A joint-space reference r(t) (rad), sampled on demand; holds its last value after
    the end of the path. `tool(t)` gives the tool-point reference (m)."""

    def __init__(
        self,
        t_knots: np.ndarray,
        q_knots: np.ndarray,
        geometry: ArmGeometry | ChainKinematics,
        tool_knots: np.ndarray | None = None,
        kind: str = "joint_spline",
    ) -> None:
        self.kind = kind
        self.geometry = geometry
        self.t_end = float(t_knots[-1])
        self._q = CubicSpline(t_knots, q_knots, axis=0, bc_type="clamped")
        self._tool = (
            None
            if tool_knots is None
            else CubicSpline(t_knots, tool_knots, axis=0, bc_type="clamped")
        )

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """r(t): (..., njoint) joint positions (rad)."""
        return self._q(np.clip(t, 0.0, self.t_end))

    def tool(self, t: np.ndarray) -> np.ndarray:
        """Tool-point reference (m): the Cartesian path, or FK of a joint-space path."""
        t = np.clip(t, 0.0, self.t_end)
        if self._tool is None:
            return self.geometry.forward(self._q(t))
        return self._tool(t)


def _smooth_progress(t: np.ndarray, duration: float) -> np.ndarray:
    """Quintic 0 -> 1 progress with zero velocity and acceleration at both ends."""
    s = np.clip(t / duration, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def joint_spline(times, waypoints, geometry: ArmGeometry | ChainKinematics) -> Reference:
    """Cubic spline through joint waypoints (rad) at times (s), zero velocity at the ends."""
    t = np.asarray(times, dtype=float)
    q = np.asarray(waypoints, dtype=float)
    if t.ndim != 1 or q.shape != (len(t), len(geometry.joints)):
        raise ValueError(f"waypoints must be a list of [{', '.join(geometry.joints)}] per time")
    if len(t) < 2 or np.any(np.diff(t) <= 0) or t[0] != 0:
        raise ValueError("times must start at 0 and increase")
    out = (q < geometry.lower) | (q > geometry.upper)
    if np.any(out):
        k, j = (int(x) for x in np.argwhere(out)[0])
        raise UnreachableError(
            f"waypoint {k}: {geometry.joints[j]} = {q[k, j]:g} rad is outside its limits "
            f"[{geometry.lower[j]:g}, {geometry.upper[j]:g}]"
        )
    return Reference(t, q, geometry)


def _cartesian(
    points_fn, duration: float, geometry: ArmGeometry, kind: str, progress: bool = True
) -> Reference:
    # knots every 5 ms: the spline through IK samples is accurate far below one LSB
    n = max(int(np.ceil(duration / 0.005)), 2) + 1
    t = np.linspace(0.0, duration, n)
    p = points_fn(_smooth_progress(t, duration) if progress else t / duration)
    q = geometry.inverse(p)
    q[:, 0] = np.unwrap(q[:, 0])
    return Reference(t, q, geometry, tool_knots=p, kind=kind)


def cartesian_line(start, end, speed: float, geometry: ArmGeometry, legs: int = 1) -> Reference:
    """Straight tool-point line from start to end (m) at peak speed `speed` (m/s), each leg
    with a quintic (smooth) start and stop, so the mean speed is speed / 1.875. legs > 1
    goes back and forth (a painting stroke and its return)."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(b - a))
    if length <= 0:
        raise ValueError("line start and end coincide")
    leg = 1.875 * length / speed  # peak of the quintic profile is 1.875 x mean

    def pts(s_total):
        # s_total runs 0..1 over all legs; each leg gets its own smooth profile
        x = s_total * legs
        k = np.minimum(np.floor(x), legs - 1)
        s = _smooth_progress(x - k, 1.0)
        s = np.where(k % 2 == 0, s, 1.0 - s)
        return a + s[:, None] * (b - a)

    return _cartesian(pts, leg * legs, geometry, "cartesian_line", progress=False)


def cartesian_circle(
    center, radius: float, normal, speed: float, geometry: ArmGeometry, turns: float = 1.0
) -> Reference:
    """Tool-point circle (m) about center in the plane of `normal`, peak speed ~ speed (m/s).
    Starts at the point of the circle nearest the arm's base direction."""
    c = np.asarray(center, float)
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    e1 = np.cross(n, [0.0, 0.0, 1.0])
    if np.linalg.norm(e1) < 1e-9:
        e1 = np.cross(n, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    length = 2 * np.pi * radius * turns
    duration = 1.875 * length / speed

    def pts(s):
        ang = 2 * np.pi * turns * s
        return c + radius * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)

    return _cartesian(pts, duration, geometry, "cartesian_circle")


@dataclass(frozen=True)
class ReferenceType:
    """A reference type of [reference] `type`: its keys (checked by the scenario schema) and
    how to build it from the validated table."""

    name: str
    doc: str
    required: tuple[str, ...]
    optional: tuple[str, ...]
    build: Callable[[Mapping[str, Any], ArmGeometry], Reference]


#: [reference] type -> definition; the scenario loader and the runner read this
REFERENCE_TYPES: dict[str, ReferenceType] = {
    "joint_spline": ReferenceType(
        "joint_spline",
        "cubic spline through joint waypoints at given times",
        ("times", "waypoints"),
        (),
        lambda r, g: joint_spline(r["times"], r["waypoints"], g),
    ),
    "cartesian_line": ReferenceType(
        "cartesian_line",
        "straight tool-point line, quintic speed profile per leg",
        ("start", "end", "speed"),
        ("legs",),
        lambda r, g: cartesian_line(r["start"], r["end"], r["speed"], g, r["legs"]),
    ),
    "cartesian_circle": ReferenceType(
        "cartesian_circle",
        "tool-point circle in the plane of `normal`",
        ("center", "radius", "speed"),
        ("normal", "turns"),
        lambda r, g: cartesian_circle(
            r["center"], r["radius"], r["normal"], r["speed"], g, r["turns"]
        ),
    ),
}
