"""rimp_arm.env: dm_env's own conformance tests, Gymnasium's checker, and a paper law
driven through the environment giving the metrics of `rimp-arm run` bit for bit."""

import json
import unittest

import numpy as np
import pytest
from dm_env import test_utils

import rimp_arm
from rimp_arm.controllers import REGISTRY
from rimp_arm.env import Environment, GymEnv, JointView, decentralised
from rimp_arm.plants import get_plant

WALL = ("wall_time_s", "real_time_factor", "sim_seconds_per_wall_second")


class TestEnvironment(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return Environment("pressure_drop", scenario__duration=1.0, overrides={"events.0.t": 0.5})


class TestJointView(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return JointView(Environment("painting_line", scenario__duration=0.5))


class TestProfileActions(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return Environment("arc_welding_circle", action="profile", scenario__duration=0.5)


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    env = GymEnv("painting_line", scenario__duration=0.5)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    done, steps = False, 0
    while not done:
        obs, reward, terminated, truncated, info = env.step(np.zeros(3))
        steps += 1
        done = terminated or truncated
    assert truncated and not terminated and steps == 10
    assert "metrics" in info and info["metrics"]["sim_time_s"] == pytest.approx(0.5)


def _law_through_env(scenario, law, duration, action="hold"):
    """Drive the scenario's law through the env: the actions are computed outside."""
    preview = REGISTRY[law].preview
    env = Environment(
        scenario, action=action, label=law, preview=max(1, preview), scenario__duration=duration
    )
    scn = env.scn
    nominal = get_plant(scn["scenario"]["model"]).nominal(scn["plant"])  # as the runner does
    c = REGISTRY[law](scn["controller"]["period"], 3, 2 * np.pi / 2**12, nominal=nominal)
    c.reset(1)
    ts = env.reset()
    steps = 0
    while not ts.last():
        o = ts.observation
        u = c.step(o["encoder"][None], o["reference"][None, :, : 1 + c.preview], env.nstep)[0]
        ts = env.step(u[0] if action == "hold" else u)
        steps += 1
    return env, ts, steps


@pytest.mark.parametrize(
    ("scenario", "law", "action"),
    [
        ("pressure_drop", "sampled_proportional", "hold"),
        ("payload_drop", "fixed_p", "hold"),
        ("painting_line", "sampled_velocity_profile", "profile"),
    ],
)
def test_paper_law_through_env_equals_run(scenario, law, action):
    """Bit for bit: every metric (but wall-clock figures) of the law driven through the
    environment equals `rimp-arm run` of the same scenario with that law, and the episode
    ends at the duration with discount 1."""
    env, ts, steps = _law_through_env(scenario, law, 6.0, action)
    assert ts.last() and ts.discount == 1.0 and steps == 120
    run = rimp_arm.run(scenario, controller=law, scenario__duration=6.0)
    got = {k: v for k, v in env.metrics().items() if k not in WALL}
    want = {k: v for k, v in run.metrics.items() if k not in WALL}
    assert json.dumps(got, sort_keys=True) == json.dumps(want, sort_keys=True)
    np.testing.assert_array_equal(env.result.psi, run.psi)


def test_reward_is_minus_squared_counts_and_observation_is_the_sample():
    """Reward: -sum((r(t_{k+1}) - encoder)^2) in counts, hand-computed from the
    observation after the step; the observation's reference is r(t_k + i dt)."""
    env = Environment("painting_line", scenario__duration=0.3)
    ts = env.reset()
    assert ts.first() and ts.reward is None and ts.discount is None
    assert ts.observation["reference"].shape == (3, 2) and ts.observation["time"] == 0.0
    ts = env.step(np.array([0.05, -0.02, 0.01]))
    lsb = 2 * np.pi / 4096
    o = ts.observation
    assert o["time"] == pytest.approx(0.05)
    err = (o["reference"][:, 0] - o["encoder"]) / lsb
    assert ts.reward == pytest.approx(-np.sum(err**2), rel=1e-12, abs=1e-12)
    assert np.allclose(o["encoder"] / lsb, np.round(o["encoder"] / lsb))  # quantised


def test_divergence_ends_with_discount_zero():
    """A simulation that blows up ends the episode at once with discount 0."""
    env = Environment("painting_line", scenario__duration=2.0)
    ts = env.reset()
    env._episode.sim.batch.bind("qvel")[:] = 1e12  # a state MuJoCo rejects
    ts = env.step(np.zeros(3))
    assert ts.last() and ts.discount == 0.0
    assert env.metrics()["diverged"]


def test_decentralised_policy_is_per_joint():
    """decentralised(policy) applies one joint's law to each joint on its own row."""
    seen = []

    def law(encoder, reference, time, joint):
        seen.append(joint)
        return 0.8 * (reference[1] - encoder) / 0.05 * (1.0 + joint)

    env = JointView(Environment("painting_line", scenario__duration=0.2))
    ts = env.reset()
    act = decentralised(law)(ts.observation)
    o = ts.observation
    want = [0.8 * (o["reference"][j, 1] - o["encoder"][j, 0]) / 0.05 * (1 + j) for j in range(3)]
    np.testing.assert_allclose(act[:, 0], want)
    assert seen == [0, 1, 2] and act.shape == (3, 1)
    env.step(act)


def test_action_is_named_for_the_plants_command():
    """The action spec says what it drives: valve currents on the hydraulic arm, normalised
    motor torques on the electric one (the plant's `command`); JointView keeps the name."""
    hyd = Environment("painting_line", scenario__duration=1.0)
    ele = Environment("electric_painting_line", scenario__duration=1.0)
    assert hyd.action_spec().name == "valve_current"
    assert ele.action_spec().name == "motor_torque"
    assert JointView(ele).action_spec().name == "motor_torque"
