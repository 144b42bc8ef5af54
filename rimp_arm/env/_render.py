"""RGB frames of a simulation through MuJoCo's renderer on an offscreen OpenGL context.

MuJoCo picks its OpenGL backend from MUJOCO_GL when `mujoco` is imported (GLFW, which needs
a display, when unset), and rimp_arm.model sets MUJOCO_GL=disable where it is unset (so that
dm_control does not probe for OpenGL). A training script rarely has a display, and has
imported mujoco long before it asks for a frame, so with MUJOCO_GL unset or "disable" the
frames come from the first display-less backend that works here: EGL, then OSMesa. Another
MUJOCO_GL (egl, osmesa, glfw, ...) is obeyed as it is.
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import os
from collections.abc import Iterator

import mujoco
import numpy as np

from rimp_arm.sim import Simulator

#: display-less backends tried in order when MUJOCO_GL is unset: (name, module)
OFFSCREEN = (("egl", "mujoco.egl"), ("osmesa", "mujoco.osmesa"))
#: MUJOCO_GL values that choose no backend (mujoco's own list)
UNCHOSEN = ("", "disable", "disabled", "off", "false", "0")
#: what to install where none works (Debian package names)
INSTALL_HINT = (
    "install Mesa's EGL (Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or "
    "OSMesa (libosmesa6), or set MUJOCO_GL to a backend that works here"
)


class RenderUnavailable(RuntimeError):
    """No OpenGL that renders without a display: the message names what was tried."""


@contextlib.contextmanager
def _context_class(cls: type) -> Iterator[None]:
    # mujoco.Renderer reads this module attribute when it makes its context
    from mujoco.rendering.classic import gl_context

    missing = object()
    old = getattr(gl_context, "GLContext", missing)
    gl_context.GLContext = cls
    try:
        yield
    finally:
        if old is missing:
            del gl_context.GLContext
        else:
            gl_context.GLContext = old


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> tuple[mujoco.Renderer, str]:
    """A mujoco.Renderer of (height, width) pixels and the name of its backend; raises
    RenderUnavailable naming each backend tried and why it failed."""
    model = copy.copy(model)  # its offscreen buffer sized for the frame, the caller's kept
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if requested not in UNCHOSEN:
        try:
            return mujoco.Renderer(model, height, width), requested
        except Exception as exc:  # each backend fails its own way
            raise RenderUnavailable(
                f"render(): MUJOCO_GL={requested} cannot render here ({_why(exc)}); unset it "
                f"to try {', '.join(n for n, _ in OFFSCREEN)}, or {INSTALL_HINT}"
            ) from None
    failed = []
    for name, module in OFFSCREEN:
        try:
            cls = importlib.import_module(module).GLContext
            with _context_class(cls):
                return mujoco.Renderer(model, height, width), name
        except Exception as exc:
            failed.append(f"MUJOCO_GL={name}: {_why(exc)}")
    raise RenderUnavailable(
        "render() needs an OpenGL that works without a display; none here ("
        + "; ".join(failed)
        + f"): {INSTALL_HINT}"
    )


def _why(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()


class FrameRenderer:
    """Frames (height, width, 3) uint8 of any simulation of a Simulator, from the model's
    default free camera (its <visual><global> azimuth and elevation)."""

    def __init__(self, sim: Simulator, height: int = 480, width: int = 640) -> None:
        for name, v in (("render_height", height), ("render_width", width)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 1 <= v <= 8192:
                raise ValueError(f"{name} {v!r}: allowed: an integer number of pixels in [1, 8192]")
        self.renderer, self.backend = make_renderer(sim.model, int(height), int(width))
        self.camera = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(sim.model, self.camera)
        self._payload_geoms = np.flatnonzero(sim.model.geom_bodyid == sim.payload)
        # a new context's first frame differs from the next ones of the same state (some
        # GL state is made on first use): made once here, every frame returned is stable
        self.frame(sim, 0)

    def frame(self, sim: Simulator, i: int) -> np.ndarray:
        d = sim.data(i)  # a held payload's body pose where it is held
        if sim.held[i]:  # ... and its geoms there too: the scene draws geoms
            p, m = sim.payload, sim.model
            rot = d.xmat[p].reshape(3, 3)
            for g in self._payload_geoms:
                d.geom_xpos[g] = d.xpos[p] + rot @ m.geom_pos[g]
                gmat = np.empty(9)
                mujoco.mju_quat2Mat(gmat, m.geom_quat[g])
                d.geom_xmat[g] = (rot @ gmat.reshape(3, 3)).ravel()
        self.renderer.update_scene(d, camera=self.camera)
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()
