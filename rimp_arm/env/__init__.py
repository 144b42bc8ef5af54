"""A dm_env environment on the testbed's own loop, for learned (per-joint) controllers, and
a Gymnasium wrapper (optional extra `rimp-arm[gym]`).

One `step` is one controller interval of the scenario (its [controller].period, 50 ms by
default): the action's valve currents are applied over it with the scenario's plant,
reference, events and metrics, exactly as `rimp-arm run` applies a law's (`Episode` is the
loop both use), so a paper law driven through the environment gives bit-identical metrics.

    env = rimp_arm.env.Environment("pressure_drop")
    ts = env.reset()
    while not ts.last():
        ts = env.step(policy(ts.observation))   # valve currents (3,) in [-1, 1]
    env.metrics()                                # as `rimp-arm run --metrics`

`reset(options={"plant.payload_mass": 60.0})` starts an episode with other plant parameters
(payload mass in kg; supply pressure in Pa on the hydraulic arms) on the same compiled model,
and `randomize={"plant.payload_mass": (10.0, 60.0)}` draws them per episode. Importing this
package registers a Gymnasium id per bundled scenario where Gymnasium is installed
(`ENV_IDS`: `gymnasium.make("rimp_arm/PressureDrop-v0")`, `gymnasium.make_vec(...)` for the
batched `VecEnv`); see `GymEnv` for the scaled observations and rewards.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rimp_arm.env._dm import (
    Environment,
    JointView,
    RewardFn,
    check_action,
    decentralised,
    plant_values,
    squared_error_reward,
)
from rimp_arm.env._registry import ENV_IDS, register_gymnasium

if TYPE_CHECKING:  # Gymnasium is an optional extra: imported where it is used
    from rimp_arm.env._gym import RimpGymEnv
    from rimp_arm.env._vec import RimpVecEnv


def GymEnv(scenario: str, **kwargs: Any) -> RimpGymEnv:  # noqa: N802 (a class factory, named as the class)
    """The Environment as a Gymnasium 1.x `gymnasium.Env` (optional extra: pip install
    'rimp-arm[gym]'); `rimp_arm.env._gym.RimpGymEnv`, what `gymnasium.make("rimp_arm/...")`
    makes. `reset(seed=..., options=...)` returns (observation, info); `step` returns
    (observation, reward, terminated, truncated, info): terminated on divergence or lost
    tracking, truncated at the scenario's duration; info["metrics"] at the end.

    By default (scaled=True) the observation is a flat float64 Box of order one and the
    reward in [0, 1] (`rimp_arm.env._scale` gives the scales and why); info["reward_raw"]
    and info["err_lsb"] are the raw figures, and scaled=False gives the dict observation
    (encoder, reference, time (1,), rad and s) and the raw reward (minus the squared errors
    in counts). render_mode="rgb_array": render() returns an (H, W, 3) uint8 frame
    (offscreen OpenGL). The seed drives `randomize=` only: the plant is deterministic."""
    from rimp_arm.env._gym import RimpGymEnv

    return RimpGymEnv(scenario, **kwargs)


def VecEnv(scenario: str, num_envs: int, **kwargs: Any) -> RimpVecEnv:  # noqa: N802
    """num_envs episodes of the scenario on one `mujoco.batch.Batch`, as a Gymnasium
    `gymnasium.vector.VectorEnv` (`rimp_arm.env._vec.RimpVecEnv`, what
    `gymnasium.make_vec("rimp_arm/...", num_envs)` makes): each sub-environment equals a
    GymEnv stepped with the same actions and seed; autoreset as Gymnasium 1.x documents
    (autoreset_mode="NextStep" by default, "SameStep", "Disabled")."""
    from rimp_arm.env._vec import RimpVecEnv

    return RimpVecEnv(scenario, num_envs=num_envs, **kwargs)


register_gymnasium()

__all__ = [
    "ENV_IDS",
    "Environment",
    "GymEnv",
    "JointView",
    "RewardFn",
    "VecEnv",
    "check_action",
    "decentralised",
    "plant_values",
    "squared_error_reward",
]
