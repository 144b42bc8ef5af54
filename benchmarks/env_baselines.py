"""The environment's baselines (issue 31, item 6): the mean reward per step of the zero
action, random actions and the paper's laws through the Gymnasium environment, so that a
learned policy has numbers to beat.

    python benchmarks/env_baselines.py [ENV_ID ...]   # default rimp_arm/PressureDrop-v0

The reward is the environment's default (scaled: 1 at zero error, falling with the error in
encoder counts, `rimp_arm.env._scale`). Random: uniform in [-1, 1] and in [-0.05, 0.05]
(seed 0). The paper's laws are the residual mode's zero action (`action="residual"`, with
`residual_law` (ii) (24)+(23) or the fixed (24)), built as `rimp-arm run` builds them; the
shipped learned laws of the environment's arm likewise (`residual_law="learned:NAME"`).
"""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np

import rimp_arm.env  # noqa: F401  (registers the ids)
from rimp_arm.errors import ScenarioError


def episode(env, policy) -> tuple[float, int]:
    obs, _ = env.reset(seed=0)
    total, n, done = 0.0, 0, False
    while not done:
        obs, r, term, trunc, _ = env.step(policy(obs))
        total, n, done = total + r, n + 1, term or trunc
    return total / n, n


def baselines(env_id: str) -> list[tuple[str, float, int]]:
    rng = np.random.default_rng(0)
    out = []
    env = gym.make(env_id)
    out.append(("zero action", *episode(env, lambda o: np.zeros(3))))
    out.append(("random, uniform [-1, 1]", *episode(env, lambda o: rng.uniform(-1, 1, 3))))
    out.append(
        ("random, uniform [-0.05, 0.05]", *episode(env, lambda o: rng.uniform(-0.05, 0.05, 3)))
    )
    from rimp_arm.config.learned import shipped

    learned = [(f"learned:{n} (`rimp-arm train`)", f"learned:{n}") for n in shipped()]
    for name, law in (
        ("paper's law (ii), (24)+(23)", "sampled_proportional"),
        ("fixed (24)", "fixed_p"),
        *learned,
    ):
        try:
            res = gym.make(env_id, action="residual", residual_law=law)
        except ScenarioError:  # a learned law of another arm
            continue
        out.append(
            (f"{name}: the residual mode's zero action", *episode(res, lambda o: np.zeros(3)))
        )
    return out


def main() -> None:
    ids = sys.argv[1:] or ["rimp_arm/PressureDrop-v0"]
    print(f"command: python benchmarks/env_baselines.py {' '.join(ids)}")
    print("| environment | policy | mean reward per step | steps |\n|---|---|---|---|")
    for env_id in ids:
        for name, mean, n in baselines(env_id):
            print(f"| `{env_id}` | {name} | {mean:.3f} | {n} |")


if __name__ == "__main__":
    main()
