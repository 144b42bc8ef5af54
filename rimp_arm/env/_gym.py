"""Gymnasium wrapper of rimp_arm.env.Environment (imported only when gymnasium is used)."""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - the optional extra
    raise ImportError("rimp_arm.env.GymEnv needs gymnasium: pip install 'rimp-arm[gym]'") from exc


class RimpGymEnv(gym.Env):
    """See rimp_arm.env.GymEnv."""

    metadata = {"render_modes": []}

    def __init__(self, env: Any) -> None:
        self.env = env
        a = env.action_spec()
        self.action_space = spaces.Box(-1.0, 1.0, shape=a.shape, dtype=np.float64)
        o = env.observation_spec()
        inf = np.inf
        self.observation_space = spaces.Dict(
            {
                "encoder": spaces.Box(-inf, inf, shape=o["encoder"].shape, dtype=np.float64),
                "reference": spaces.Box(-inf, inf, shape=o["reference"].shape, dtype=np.float64),
                "time": spaces.Box(0.0, float(o["time"].maximum), shape=(1,), dtype=np.float64),
            }
        )

    @staticmethod
    def _obs(o) -> dict[str, np.ndarray]:
        return {
            "encoder": np.asarray(o["encoder"], dtype=np.float64),
            "reference": np.asarray(o["reference"], dtype=np.float64),
            "time": np.array([o["time"]], dtype=np.float64),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        ts = self.env.reset()
        return self._obs(ts.observation), {}

    def step(self, action):
        ts = self.env.step(np.asarray(action, dtype=np.float64))
        obs = self._obs(ts.observation)
        terminated = bool(ts.last() and ts.discount == 0.0)
        truncated = bool(ts.last() and not terminated)
        info = {"metrics": self.env.metrics()} if ts.last() else {}
        return obs, float(ts.reward), terminated, truncated, info

    def close(self) -> None:
        self.env.close()


def make_gym_env(env: Any) -> RimpGymEnv:
    return RimpGymEnv(env)
