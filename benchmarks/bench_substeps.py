"""Convergence study of the plugin's pressure sub-steps per 1 ms physics step: the error
against the independent scipy Radau reference of tests/test_plugin_reference.py (the rig
and the tolerance of that test: 1% of the supply pressure), the arm's 50 ms joint
displacements against 64 sub-steps, and the cost per physics step of the full arm.

    python benchmarks/bench_substeps.py
"""

import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_plugin_reference import (  # noqa: E402
    command_sequence,
    compile_rig,
    errors,
    reference_solution,
    run_plugin,
)

import rimp_arm  # noqa: E402
from rimp_arm.model import compose  # noqa: E402

SUBSTEPS = (1, 2, 4, 8, 16, 64)


def arm(substeps: int) -> mujoco.MjModel:
    root = compose()
    for act in root.find_all("actuator"):
        act.add("config", key="substeps", value=str(substeps))
    m = mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())
    rimp_arm.model._fill_home_keyframe(m)
    return m


def displacements(m: mujoco.MjModel, u: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    hold = d.ctrl.copy()
    out = []
    for k in range(len(u)):
        d.ctrl[:] = hold + u[k]
        mujoco.mj_step(m, d)
        if (k + 1) % 50 == 0:
            out.append(d.qpos[:3].copy())
    return np.diff(np.array(out), axis=0)


def main() -> None:
    rimp_arm.load_plugin()
    u_rig = command_sequence()
    ref = reference_solution(u_rig)
    rng = np.random.default_rng(0)
    u_arm = np.repeat(rng.uniform(-0.3, 0.3, (40, 3)), 50, axis=0)  # 2 s, 50 ms holds
    base = displacements(arm(64), u_arm)
    print("command: python benchmarks/bench_substeps.py")
    print(
        "substeps  rig max err p_A / p_B / force (% of p_s; test tolerance 1%)  "
        "arm 50 ms displacement err (% of max)  us/step (arm)"
    )
    for n in SUBSTEPS:
        e = errors(*run_plugin(compile_rig(substeps=n), u_rig)[:2], ref)
        m = arm(n)
        disp = displacements(m, u_arm)
        derr = 100 * np.max(np.abs(disp - base)) / np.max(np.abs(base))
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        t0 = time.perf_counter()
        for _ in range(5000):
            mujoco.mj_step(m, d)
        us = (time.perf_counter() - t0) / 5000 * 1e6
        print(
            f"{n:8d}  {100 * e['p_A']:6.3f} / {100 * e['p_B']:6.3f} / {100 * e['force']:6.3f}"
            f"{'':30s}{derr:8.3f}{'':30s}{us:6.2f}"
        )


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    main()
