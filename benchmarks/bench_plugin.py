"""Cost of the servo-valve plugin: microseconds per physics step of the full arm.

Compares `rimp_arm.load_model()` (three `rimp.servo_valve` plugin actuators) with the same
scene (same bodies, payload weld, joint/slider-crank transmissions, gears, timestep and
integrator) in which each plugin actuator is replaced by MuJoCo's built-in `velocity`
actuator. Both start from the `home` keyframe and get the same command sequence
(valve current u in [-1, 1]; the velocity actuators get u times a nominal actuator speed).

Two timings per model, best of REPEATS runs of NSTEP steps each (repetitions interleaved
between the models), in this one process:
  * python loop: `mujoco.mj_step` called from Python with ctrl written each step;
  * rollout: the same steps inside `mujoco.rollout` (C loop; no Python overhead).

Run:  .venv/bin/python benchmarks/bench_plugin.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import platform
import shlex
import sys
import time

import mujoco
import numpy as np
from mujoco import rollout

import rimp_arm
from rimp_arm._plugin import PLUGIN_NAME
from rimp_arm.model import HOME_QPOS, JOINTS, compose

#: nominal actuator speed per unit valve current, for the velocity-actuator variant:
#: about K sqrt(p_s / 2) / A_A (actuator-length units: rad/s of the waist motor, m/s of the
#: cylinders); velocity gains kv (N s/m or N m s/rad at the actuator) for ~ms time constants
VELOCITY_SPEED = {"waist": 120.0, "shoulder": 0.19, "elbow": 0.3}
VELOCITY_KV = {"waist": 500.0, "shoulder": 2e7, "elbow": 1e7}
# transmission attributes copied from each plugin actuator
_TRANSMISSION = ("joint", "cranksite", "slidersite", "cranklength", "gear", "armature")


def velocity_model(hydraulic: mujoco.MjModel) -> mujoco.MjModel:
    """The arm with MuJoCo `velocity` actuators instead of the plugin, home keyframe copied."""
    root = compose()
    for act in list(root.actuator.all_children()):
        if getattr(act, "plugin", None) != PLUGIN_NAME:
            continue
        attrs = {k: getattr(act, k) for k in _TRANSMISSION if getattr(act, k, None) is not None}
        name = act.name
        act.remove()
        speed = VELOCITY_SPEED[name]
        root.actuator.add(
            "velocity",
            name=name,
            kv=VELOCITY_KV[name],
            ctrlrange=(-speed, speed),
            ctrllimited=True,
            **attrs,
        )
    for ext in list(root.extension.all_children()):
        # the valves' plugin and the pump supply they share (the default arm's)
        if getattr(ext, "plugin", None) in (PLUGIN_NAME, "rimp.supply"):
            ext.remove()
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())
    assert model.nplugin == 0 and model.na == 0
    assert model.nu == hydraulic.nu and model.nq == hydraulic.nq and model.nv == hydraulic.nv
    assert model.opt.timestep == hydraulic.opt.timestep
    assert model.opt.integrator == hydraulic.opt.integrator
    np.testing.assert_array_equal(model.actuator_trntype, hydraulic.actuator_trntype)
    np.testing.assert_array_equal(model.actuator_trnid, hydraulic.actuator_trnid)
    np.testing.assert_array_equal(model.actuator_gear, hydraulic.actuator_gear)
    np.testing.assert_array_equal(model.actuator_cranklength, hydraulic.actuator_cranklength)
    home_h, home_v = hydraulic.key("home").id, model.key("home").id
    model.key_qpos[home_v] = hydraulic.key_qpos[home_h]
    model.key_qvel[home_v] = 0.0
    model.key_ctrl[home_v] = 0.0
    return model


def valve_commands(nstep: int, seed: int = 1) -> np.ndarray:
    """(nstep, 3) valve currents: zero-mean sinusoids (so the arm swings about `home` without
    reaching its joint limits) plus random levels held 20-50 ms."""
    rng = np.random.default_rng(seed)
    t = np.arange(nstep) * 1e-3
    u = np.empty((nstep, 3))
    for j in range(3):
        holds = rng.integers(20, 51, size=nstep // 20 + 1)
        noise = np.repeat(rng.uniform(-0.05, 0.05, holds.size), holds)[:nstep]
        u[:, j] = 0.25 * np.sin(2 * np.pi * (0.5 + 0.2 * j) * t + rng.uniform(0, 2 * np.pi))
        u[:, j] += noise
    return np.clip(u, -1.0, 1.0)


def python_loop(model, data, ctrl) -> float:
    """Seconds for len(ctrl) mj_step calls from `home`, ctrl written from Python each step."""
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    c = data.ctrl
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for u in ctrl:
        c[:] = u
        step(model, data)
    return time.perf_counter() - t0


class RolloutRun:
    """The same steps inside mujoco.rollout (C loop, full-physics state recorded per step)."""

    def __init__(self, model, ctrl):
        self.model, self.ctrl = model, ctrl[None]
        self.data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, self.data, model.key("home").id)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state0 = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, self.data, self.state0, spec)
        self.state0 = self.state0[None]
        self.out = np.empty((1, len(ctrl), self.state0.size))

    def __call__(self, runner) -> float:
        t0 = time.perf_counter()
        runner.rollout(
            self.model, self.data, self.state0, self.ctrl, nstep=self.ctrl.shape[1], state=self.out
        )
        return time.perf_counter() - t0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)

    hydraulic = rimp_arm.load_model()
    velocity = velocity_model(hydraulic)
    u = valve_commands(args.steps)
    speed = np.array([VELOCITY_SPEED[n] for n in JOINTS])
    runs = {
        "plugin (rimp.servo_valve)": (hydraulic, np.ascontiguousarray(u)),
        "velocity (built-in)": (velocity, np.ascontiguousarray(u * speed)),
    }

    # repetitions interleaved between the models, so that load changes on the machine hit both
    best_loop = {label: np.inf for label in runs}
    best_roll = {label: np.inf for label in runs}
    datas = {label: mujoco.MjData(model) for label, (model, _) in runs.items()}
    rolls = {label: RolloutRun(model, ctrl) for label, (model, ctrl) in runs.items()}
    with rollout.Rollout(nthread=0) as runner:
        for _ in range(args.repeats):
            for label, (model, ctrl) in runs.items():
                best_loop[label] = min(best_loop[label], python_loop(model, datas[label], ctrl))
                best_roll[label] = min(best_roll[label], rolls[label](runner))
    rows = []
    for label in runs:
        data = datas[label]
        assert np.all(np.isfinite(data.qpos)), label
        arm_q = np.array([data.joint(j).qpos[0] for j in JOINTS])
        rows.append(
            (label, 1e6 * best_loop[label] / args.steps, 1e6 * best_roll[label] / args.steps, arm_q)
        )

    cmd = " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv])
    print(f"command: {cmd}")
    print(
        f"MuJoCo {mujoco.__version__}, Python {platform.python_version()}, "
        f"{platform.machine()}; {args.steps} steps x best of {args.repeats}, "
        f"timestep {hydraulic.opt.timestep} s, integrator "
        f"{mujoco.mjtIntegrator(hydraulic.opt.integrator).name}, start: keyframe home "
        f"{HOME_QPOS}"
    )
    base_loop, base_roll = rows[1][1], rows[1][2]
    print(
        f"{'model':<28}{'us/step loop':>14}{'ratio':>8}{'us/step rollout':>17}{'ratio':>8}"
        f"   final arm qpos (rad)"
    )
    for label, loop, roll, q in rows:
        print(
            f"{label:<28}{loop:>14.2f}{loop / base_loop:>8.2f}{roll:>17.2f}"
            f"{roll / base_roll:>8.2f}   {np.array2string(q, precision=3)}"
        )


if __name__ == "__main__":
    main()
