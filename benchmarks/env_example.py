"""A random policy and a paper law (case (ii), law (24) + (23)) through rimp_arm.env, side
by side on the same scenario, and the environment's steps per second against
`rimp-arm run` of that scenario.

    python benchmarks/env_example.py [SCENARIO]
"""

import sys
import time

import numpy as np

import rimp_arm
from rimp_arm.env import Environment, JointView, decentralised


def episode(env, policy):
    ts = env.reset()
    steps = 0
    t0 = time.perf_counter()
    while not ts.last():
        ts = env.step(policy(ts.observation))
        steps += 1
    return steps, time.perf_counter() - t0


def main() -> None:
    scenario = sys.argv[1] if len(sys.argv) > 1 else "pressure_drop"
    rng = np.random.default_rng(0)

    # random valve currents, through the per-joint view: one law for every joint
    env = JointView(Environment(scenario, label="random"))
    random_law = decentralised(lambda enc, ref, t, joint: rng.uniform(-0.05, 0.05))
    n_rand, wall_rand = episode(env, random_law)
    m_rand = env.metrics()

    # the paper's case (ii), computed outside the environment
    env2 = Environment(scenario, label="sampled_proportional")
    # built as `rimp-arm run --controller` builds it: the plant's nominal gains, the
    # scenario's period and encoder (a law built from REGISTRY alone has a plant-free default)
    law = env2.law("sampled_proportional")
    law.reset(1)

    def paper(obs):
        return law.step(obs["encoder"][None], obs["reference"][None], env2.nstep)[0, 0]

    n_law, wall_law = episode(env2, paper)
    m_law = env2.metrics()

    t0 = time.perf_counter()
    run = rimp_arm.run(scenario, controller="sampled_proportional")
    wall_run = time.perf_counter() - t0

    print(f"command: python benchmarks/env_example.py {scenario}")
    for name, m in (
        ("random", m_rand),
        ("case (ii) via env", m_law),
        ("rimp-arm run", run.metrics),
    ):
        w = " / ".join(f"{100 * m['joints'][j]['within_1lsb']:.1f}" for j in rimp_arm.JOINTS)
        print(f"  {name:18s} within 1 LSB (waist/shoulder/elbow) {w} %")
    same = all(
        m_law["joints"][j] == run.metrics["joints"][j] for j in rimp_arm.JOINTS
    ) and np.array_equal(env2.result.psi, run.psi)
    print(f"  case (ii) through the env equals rimp-arm run: {same}")
    print(
        f"  env steps/s: {n_law / wall_law:.0f} (law), {n_rand / wall_rand:.0f} (random, "
        f"joint view); rimp-arm run: {len(run.t) / wall_run:.0f} intervals/s "
        f"(compile and setup included; env reset excluded)"
    )


if __name__ == "__main__":
    main()
