"""The learning environment's figures: steps per second of the native vectorised env
(N = 1, 16, 64 sub-environments on one mujoco.batch.Batch) against N single GymEnvs stepped
in a loop, reset times, the reward scale, Gymnasium's check_env on every registered id, and
a rendered frame.

    python benchmarks/bench_vec_env.py           # about 2 minutes on 2 cores
    python benchmarks/bench_vec_env.py --quick   # fewer steps, N = 1 and 16

A "step" is one sub-environment's controller interval: 50 physics steps on the hydraulic
arm (pressure_drop, 50 ms), 1 on the electric one (electric_painting_line, 1 ms). Actions
are uniform in [-0.3, 0.3]; episodes that end are reset as they would be in training
(included in the time). Figures vary by about +-20% on this shared machine.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings

import numpy as np

import rimp_arm.env as renv
from rimp_arm.controllers import REGISTRY


def vec_rate(scenario: str, n: int, steps: int, repeat: int) -> float:
    """Sub-environment steps per wall second of VecEnv(n), the best of `repeat` runs (the
    least disturbed by the machine's other users)."""
    vec = renv.VecEnv(scenario, n)
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(steps, n, 3))
    vec.step(actions[0])  # the first step's buffers
    best = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        for k in range(1, steps):
            vec.step(actions[k])
        best = max(best, n * (steps - 1) / (time.perf_counter() - t0))
    return best


def singles_rate(scenario: str, n: int, steps: int, repeat: int) -> float:
    """Steps per wall second of n GymEnvs, each stepped in turn (reset when it ends), the
    best of `repeat` runs."""
    envs = [renv.GymEnv(scenario) for _ in range(n)]
    for i, env in enumerate(envs):
        env.reset(seed=i)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(steps, n, 3))
    for i, env in enumerate(envs):
        env.step(actions[0, i])
    best = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        for k in range(1, steps):
            for i, env in enumerate(envs):
                _, _, terminated, truncated, _ = env.step(actions[k, i])
                if terminated or truncated:
                    env.reset()
        best = max(best, n * (steps - 1) / (time.perf_counter() - t0))
    return best


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def reset_times(repeat: int) -> None:
    rng = np.random.default_rng(1)
    env = renv.Environment("pressure_drop")
    env.reset()
    plain = median_time(env.reset, repeat)

    def payload():
        env.reset(options={"plant.payload_mass": float(rng.uniform(10, 60))})

    with_payload = median_time(payload, repeat)

    def new_env():  # what a new payload cost before: a new env, its model compiled
        renv.Environment("pressure_drop", plant__payload_mass=float(rng.uniform(10, 60))).reset()

    compiled = median_time(new_env, max(3, repeat // 3))
    vec = renv.VecEnv("pressure_drop", 16)
    vec.reset(seed=0)
    mask = np.zeros(16, dtype=bool)
    mask[3] = True

    def one_sub_env():
        vec.reset(options={"reset_mask": mask, "plant.payload_mass": float(rng.uniform(10, 60))})

    sub = median_time(one_sub_env, repeat)
    print("\nreset times (pressure_drop, median):")
    print(f"  Environment.reset()                                  {1e3 * plain:7.1f} ms")
    print(f"  reset(options={{'plant.payload_mass': random}})        {1e3 * with_payload:7.1f} ms")
    print(f"  a new Environment with a new payload (compiles)      {1e3 * compiled:7.1f} ms")
    print(f"  VecEnv(16): one sub-environment, random payload      {1e3 * sub:7.1f} ms")


def episode_figures(env, policy, seed: int) -> tuple[int, bool, float, float]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    steps, ret, raw = 0, 0.0, 0.0
    while True:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        steps, ret, raw = steps + 1, ret + r, raw + info["reward_raw"]
        if terminated or truncated:
            return steps, terminated, ret, raw


def reward_figures(seeds: int) -> None:
    print("\nreward scale (scaled: per step in [0, 1]; raw: minus squared counts):")
    print("  scenario                policy            steps  end   scaled/step  return"
          "   raw return   raw/step")  # fmt: skip
    rows = []
    for scenario in ("pressure_drop", "electric_painting_line"):
        env = renv.GymEnv(scenario)
        for seed in range(seeds):
            rows.append(
                (scenario, "uniform [-1, 1]", env, lambda o, e=env: e.action_space.sample(), seed)
            )
    env = renv.GymEnv("pressure_drop")
    lsb = 2 * math.pi / 4096
    law = REGISTRY["sampled_proportional"](0.05, 3, lsb, nominal=env.env.plant.nominal({}))

    def paper(obs):  # the scaled observation back in rad: encoder, r(t_k + dt)
        enc = obs[:3] * math.pi
        ref = enc[:, None] + obs[3:9].reshape(3, 2) * math.pi / 4
        return law.step(enc[None], ref[None], env.env.nstep)[0, 0]

    law.reset(1)
    rows.append(("pressure_drop", "case (ii) law", env, paper, 0))
    for scenario, name, e, policy, seed in rows:
        steps, term, ret, raw = episode_figures(e, policy, seed)
        end = "term" if term else "trunc"
        print(
            f"  {scenario:23s} {name:16s} {steps:6d}  {end:5s} {ret / steps:11.3f} {ret:8.1f}"
            f" {raw:12.4g} {raw / steps:10.4g}"
        )


def check_all_ids() -> None:
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    ok = []
    for gym_id in renv.ENV_IDS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make(gym_id)
            check_env(env.unwrapped, skip_render_check=True)
        ok.append(gym_id)
        env.close()
    print(f"\ngymnasium.make + check_env: passed for all {len(ok)} ids: " + ", ".join(ok))


def render_figure() -> None:
    from rimp_arm.env._render import RenderUnavailable

    env = renv.GymEnv("pressure_drop", render_mode="rgb_array")
    env.reset(seed=0)
    try:
        t0 = time.perf_counter()
        frame = env.render()
        first = time.perf_counter() - t0
    except RenderUnavailable as exc:
        print(f"\nrender(): unavailable here: {exc}")
        return
    per = median_time(env.render, 5)
    print(
        f"\nrender(): {frame.shape} {frame.dtype} via MUJOCO_GL={env._renderer.backend} "
        f"(MUJOCO_GL in the environment: {os.environ.get('MUJOCO_GL')!r}); first frame "
        f"{first:.2f} s (context made), then {1e3 * per:.0f} ms a frame"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, N = 1 and 16")
    args = parser.parse_args()
    sizes = (1, 16) if args.quick else (1, 16, 64)
    # steps per run: the vectorised env's, and the singles' (fewer with more envs: each
    # run is a few seconds); hydraulic steps are 50 physics steps, electric ones 1
    plan = {"pressure_drop": (40, 1200), "electric_painting_line": (400, 12000)}
    repeat = 1 if args.quick else 2
    print(f"command: python benchmarks/bench_vec_env.py{' --quick' if args.quick else ''}")
    print(f"cpus: {os.cpu_count()}; VecEnv threads: min(N, cpus); single envs: 1 thread each")
    print(f"best of {repeat} run(s) each")
    print("\nsteps/s (sub-environment steps per wall second):")
    print("  scenario                     N   VecEnv   N GymEnvs in a loop   speed-up")
    for scenario, (steps, budget) in plan.items():
        for n in sizes:
            v = vec_rate(scenario, n, steps, repeat)
            s = singles_rate(scenario, n, max(10, min(steps, budget // n)), repeat)
            print(f"  {scenario:24s} {n:4d} {v:8.0f} {s:21.0f} {v / s:9.2f}x")
    reset_times(5 if args.quick else 15)
    reward_figures(1 if args.quick else 3)
    check_all_ids()
    render_figure()


if __name__ == "__main__":
    main()
