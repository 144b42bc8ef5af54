"""The cost of holding the payload: the engine's rigid hold (its mass and inertia part of
the forearm, its free body parked) against the model's soft weld and against an arm built
with the payload as a geom of the forearm (no free joint, no weld: the floor of what
holding can cost).

    python benchmarks/bench_hold.py [--mass KG] [--steps N]

Each starts from the same held state at `home` and replays the same valve currents (the
holding currents plus a 0.1 sinusoid per joint); best of 5 raw `Batch.rollout`s recording
what the engine records (rimp_arm.sim.RECORD).
"""

import argparse
import time

import mujoco
import numpy as np
from mujoco.batch import Batch

import rimp_arm
from rimp_arm.model import HOME_QPOS, PAYLOAD_HALF_SIZE_M, PAYLOAD_OFFSET_M, compose
from rimp_arm.sim import RECORD, Simulator


def payload_in_forearm(mass: float) -> mujoco.MjModel:
    """The hydraulic arm with the payload a box geom of the forearm."""
    rimp_arm.load_plugin()
    root = compose("rimp1000", payload_mass=mass)
    root.find("body", "payload").remove()
    root.find("equality", "payload_weld").remove()
    root.find("contact", "payload_forearm").remove()
    for key in root.keyframe.find_all("key"):
        key.remove()
    fore = root.find("body", "forearm")
    fore.add("geom", name="payload_box", type="box", size=PAYLOAD_HALF_SIZE_M, mass=mass,
             pos=PAYLOAD_OFFSET_M, contype=0, conaffinity=0)  # fmt: skip
    return mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())


def best_rollout(batch: Batch, state: dict, control: np.ndarray, reps: int = 5) -> float:
    best = np.inf
    for _ in range(reps):
        for name, value in state.items():
            batch.bind(name)[:] = value
        t0 = time.perf_counter()
        batch.rollout(control.shape[1], control=control, record=RECORD)
        best = min(best, time.perf_counter() - t0)
    return best / control.shape[1] * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mass", type=float, default=rimp_arm.model.RATED_PAYLOAD_KG)
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    model = rimp_arm.load_model(payload_mass=args.mass)
    t = np.arange(args.steps) * model.opt.timestep
    wobble = 0.1 * np.stack(
        [np.sin(2 * np.pi * f * t + p) for f, p in ((0.5, 0), (0.7, 1), (0.9, 2))], -1
    )
    rows = []
    for hold in ("weld", "rigid"):
        sim = Simulator(model, 1, hold=hold)
        sim.reset(HOME_QPOS)
        ctrl = np.ascontiguousarray((sim.batch.bind("ctrl")[0] + wobble)[None])
        state = {n: sim.batch.bind(n).copy() for n in ("qpos", "qvel", "act", "eq_active")}
        rows.append(
            (f"{hold} hold (Simulator hold={hold!r})", best_rollout(sim.batch, state, ctrl))
        )
        if hold == "rigid":
            arm_act, arm_q = state["act"], sim.arm_qpos()
    floor = payload_in_forearm(args.mass)
    batch = Batch(floor, 1, nthread=1)
    q = np.zeros((1, floor.nq))
    q[0, [floor.joint(j).qposadr[0] for j in rimp_arm.JOINTS]] = arm_q[0]
    ctrl = np.ascontiguousarray(
        (batch.bind("ctrl")[0] * 0 + sim.batch.bind("ctrl")[0] + wobble)[None]
    )
    rows.append(
        (
            "payload as a forearm geom (floor)",
            best_rollout(batch, {"qpos": q, "act": arm_act}, ctrl),
        )
    )
    print(
        "command: python benchmarks/bench_hold.py"
        + (f" --mass {args.mass:g}" if args.mass != 60 else "")
    )
    print(f"MuJoCo {mujoco.__version__}; {args.mass:g} kg payload at `home`, {args.steps} steps")
    floor_us = rows[-1][1]
    for label, us in rows:
        print(f"  {label:38s} {us:6.2f} us/step  {us / floor_us:5.2f}x the floor")


if __name__ == "__main__":
    main()
