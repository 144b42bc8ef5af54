"""What the viewers draw: the model's visible geoms per body, read from the compiled MjModel.

Viewer-neutral: `rerun_sink` and `mcap_sink` turn these into Rerun archetypes and
Foxglove scene primitives. Geoms in groups 0-2 are drawn (MuJoCo's viewer shows those by
default: here the visual geoms, the payload and the floor); the collision (3) and mass (5)
duplicates are not. Poses are in the body frame; quaternions are MuJoCo's (w, x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

#: geom groups drawn (MuJoCo's viewer default)
VISIBLE_GROUPS = (0, 1, 2)

PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
MESH = int(mujoco.mjtGeom.mjGEOM_MESH)

KIND = {
    PLANE: "plane",
    SPHERE: "sphere",
    CAPSULE: "capsule",
    ELLIPSOID: "ellipsoid",
    CYLINDER: "cylinder",
    BOX: "box",
    MESH: "mesh",
}


@dataclass(frozen=True)
class Shape:
    """One drawable geom.

    kind: "plane" | "sphere" | "capsule" | "ellipsoid" | "cylinder" | "box" | "mesh".
    size: MuJoCo's geom_size semantics, except that a plane carries its drawn half sizes
    (x, y) and a 1 mm half thickness, and a mesh carries (1, 1, 1).
    """

    name: str
    body: str  # "world" for world geoms
    kind: str
    pos: np.ndarray  # (3,) in the body frame (m)
    quat: np.ndarray  # (4,) w, x, y, z, body frame
    size: np.ndarray  # (3,)
    rgba: np.ndarray  # (4,) in [0, 1]
    vertices: np.ndarray | None = None  # mesh: (nv, 3) in the geom frame
    faces: np.ndarray | None = None  # mesh: (nf, 3) int32


@dataclass(frozen=True)
class Frames:
    """Bodies the viewers pose: those owning a drawn geom (body 0, the world, excluded).

    ids: body ids; names: their names; moving: True for bodies not welded to the world
    (they get a pose per physics step; the others one static pose)."""

    ids: np.ndarray
    names: tuple[str, ...]
    moving: np.ndarray


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, i: int, fallback: str) -> str:
    return mujoco.mj_id2name(model, kind, i) or f"{fallback}{i}"


def _texture_mean_rgb(model: mujoco.MjModel, tex: int) -> np.ndarray | None:
    """Mean colour of a texture (textured materials have a white rgba: the texture colours)."""
    nc = int(model.tex_nchannel[tex])
    adr = int(model.tex_adr[tex])
    n = int(model.tex_width[tex] * model.tex_height[tex] * nc)
    if nc < 3 or n == 0:
        return None
    data = np.asarray(model.tex_data[adr : adr + n]).reshape(-1, nc)[:, :3]
    return data.mean(axis=0) / 255.0


def _rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    mat = int(model.geom_matid[g])
    if mat < 0:
        return np.array(model.geom_rgba[g], dtype=float)
    rgba = np.array(model.mat_rgba[mat], dtype=float)
    texid = np.asarray(model.mat_texid[mat]).ravel()
    tex = next((int(t) for t in texid if t >= 0), -1)
    if tex >= 0:
        mean = _texture_mean_rgb(model, tex)
        if mean is not None:
            rgba[:3] = rgba[:3] * mean
    return rgba


def shapes(model: mujoco.MjModel) -> list[Shape]:
    """The drawn geoms of `model`, in geom order."""
    out = []
    plane_half = 1.5 * max(float(model.stat.extent), 1.0)
    for g in range(model.ngeom):
        gtype = int(model.geom_type[g])
        if int(model.geom_group[g]) not in VISIBLE_GROUPS or gtype not in KIND:
            continue
        rgba = _rgba(model, g)
        if rgba[3] <= 0:
            continue
        body = int(model.geom_bodyid[g])
        size = np.array(model.geom_size[g], dtype=float)
        pos = np.array(model.geom_pos[g], dtype=float)
        quat = np.array(model.geom_quat[g], dtype=float)
        vertices = faces = None
        if gtype == PLANE:
            # an infinite plane (size 0) is drawn as a square a few model extents wide
            hx = size[0] if size[0] > 0 else plane_half
            hy = size[1] if size[1] > 0 else plane_half
            size = np.array([hx, hy, 0.001])
            pos = pos + _rotate(quat, np.array([0.0, 0.0, -0.001]))  # top face at the plane
        elif gtype == MESH:
            mesh = int(model.geom_dataid[g])
            va, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            fa, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            vertices = np.array(model.mesh_vert[va : va + nv], dtype=np.float32)
            faces = np.array(model.mesh_face[fa : fa + nf], dtype=np.int32)
            size = np.ones(3)
        out.append(
            Shape(
                name=_name(model, mujoco.mjtObj.mjOBJ_GEOM, g, "geom"),
                body="world" if body == 0 else _name(model, mujoco.mjtObj.mjOBJ_BODY, body, "body"),
                kind=KIND[gtype],
                pos=pos,
                quat=quat,
                size=size,
                rgba=np.clip(rgba, 0.0, 1.0),
                vertices=vertices,
                faces=faces,
            )
        )
    return out


def frames(model: mujoco.MjModel) -> Frames:
    """Bodies to pose: every non-world body that owns a drawn geom."""
    drawn = {
        int(model.geom_bodyid[g])
        for g in range(model.ngeom)
        if int(model.geom_group[g]) in VISIBLE_GROUPS and int(model.geom_type[g]) in KIND
    }
    ids = np.array(sorted(b for b in drawn if b != 0), dtype=int)
    names = tuple(_name(model, mujoco.mjtObj.mjOBJ_BODY, int(b), "body") for b in ids)
    moving = np.array(
        [int(model.body_weldid[b]) != 0 or int(model.body_mocapid[b]) >= 0 for b in ids],
        dtype=bool,
    )
    return Frames(ids, names, moving)


def _rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, v, quat)
    return out


def rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v rotated by the MuJoCo quaternion (w, x, y, z)."""
    return _rotate(np.asarray(quat, dtype=float), np.asarray(v, dtype=float))


def xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo (w, x, y, z) -> (x, y, z, w) (Rerun, Foxglove), along the last axis."""
    q = np.asarray(quat_wxyz)
    return np.concatenate([q[..., 1:4], q[..., :1]], axis=-1)
