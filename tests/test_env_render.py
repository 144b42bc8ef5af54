"""render(): RGB frames through MuJoCo's renderer on a display-less OpenGL (EGL, else
OSMesa), the payload drawn where the arm holds it; where there is none, an error naming
what was tried and what to install (the frame tests skip, saying why)."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rimp_arm.env._render as render
from rimp_arm.env import GymEnv, VecEnv
from rimp_arm.model import payload_offset

SMALL = {"render_mode": "rgb_array", "render_height": 120, "render_width": 160}
DROP = {"scenario__duration": 2.0, "overrides": {"events.0.t": 0.5}}


def _render_or_skip(env):
    try:
        return env.render()
    except render.RenderUnavailable as exc:  # no OpenGL without a display on this machine
        pytest.skip(str(exc))


def _payload_drawn_at(env):
    """Where the last frame drew the payload's box (m, world): its geom in the scene."""
    r = env._renderer.renderer
    sim = env.env.sim
    gid = int(np.flatnonzero(sim.model.geom_bodyid == sim.payload)[0])
    for g in r.scene.geoms[: r.scene.ngeom]:
        if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid == gid:
            return np.array(g.pos)
    raise AssertionError("the payload is not in the scene")


def test_render_gives_the_state_as_an_rgb_frame():
    """An (H, W, 3) uint8 frame of the current state: the same state gives the same
    frame, a moved arm another; the held payload is drawn at the flange (its free body
    waits elsewhere while held rigidly), and after the drop it falls."""
    env = GymEnv("payload_drop", **SMALL, **DROP)
    env.reset(seed=0)
    f0 = _render_or_skip(env)
    assert f0.shape == (120, 160, 3) and f0.dtype == np.uint8 and f0.std() > 5
    assert np.array_equal(env.render(), f0)  # deterministic
    sim = env.env.sim
    d = sim.data(0)
    fore = d.body("forearm")
    flange = fore.xpos + fore.xmat.reshape(3, 3) @ payload_offset(sim.model)
    np.testing.assert_allclose(_payload_drawn_at(env), flange, atol=1e-9)
    assert sim.held[0]
    for _ in range(20):  # 1 s: through the drop at 0.5 s
        env.step(np.array([0.6, 0.6, -0.6]))
    f1 = env.render()
    assert (f1 != f0).any(axis=2).mean() > 0.01
    assert not sim.held[0]
    assert _payload_drawn_at(env)[2] < flange[2] - 0.3  # fallen, drawn where it is
    made = gym.make("rimp_arm/PayloadDrop-v0", **SMALL, **DROP)
    check_env(made.unwrapped)  # the render checks too (render_mode rgb_array)


def test_vec_env_renders_each_sub_env():
    vec = VecEnv("painting_line", 2, scenario__duration=1.0, **SMALL)
    vec.reset(seed=0)
    try:
        frames = vec.render()
    except render.RenderUnavailable as exc:
        pytest.skip(str(exc))
    assert len(frames) == 2 and all(f.shape == (120, 160, 3) for f in frames)
    assert np.array_equal(frames[0], frames[1])  # the same start state
    for _ in range(10):
        vec.step(np.array([[0.8, 0.8, 0.8], [-0.8, -0.8, -0.8]]))
    frames = vec.render()
    assert not np.array_equal(frames[0], frames[1])  # control: apart once driven apart


def test_no_gl_is_a_clear_error(monkeypatch):
    """Where no backend works, render() names each one tried, why it failed and what to
    install; a MUJOCO_GL that cannot render is named as such."""
    monkeypatch.setattr(
        render, "OFFSCREEN", (("egl", "rimp_arm_no_such_egl"), ("osmesa", "rimp_arm_no_osmesa"))
    )
    monkeypatch.setenv("MUJOCO_GL", "disable")  # rimp_arm.model's default: counts as unset
    env = GymEnv("painting_line", scenario__duration=0.5, **SMALL)
    env.reset(seed=0)
    with pytest.raises(render.RenderUnavailable) as exc:
        env.render()
    text = str(exc.value)
    assert "render() needs an OpenGL that works without a display" in text
    assert "MUJOCO_GL=egl: ModuleNotFoundError" in text and "MUJOCO_GL=osmesa:" in text
    assert "libegl-mesa0" in text and "libosmesa6" in text
    monkeypatch.setenv("MUJOCO_GL", "glfw")  # chosen, but mujoco was imported without it
    with pytest.raises(render.RenderUnavailable, match=r"MUJOCO_GL=glfw cannot render here"):
        env.render()


def test_render_without_a_mode_or_before_reset():
    env = GymEnv("painting_line", scenario__duration=0.5)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode='rgb_array'"):
        assert env.render() is None
    with pytest.raises(gym.error.ResetNeeded):
        GymEnv("painting_line", **SMALL).render()
