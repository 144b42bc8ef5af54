"""Per-step cost of the lean arm model against a probe arm with the same joint friction.

Issue 30's target: a run's model costs at most 1.3x per step what a probe arm with the same
joint friction costs, measured in the same run. Four models, built in this one process:

  full            `rimp_arm.load_model()`: the default rimp1000 arm with every feature (the
                  parked free payload body and its weld, the payload/forearm exclusion,
                  MuJoCo's all-pairs contact filter, implicitfast, three `rimp.servo_valve`
                  plugin actuators with 3 states each);
  lean            `rimp_arm.load_model(features=Features(free_payload=False,
                  contacts="pairs", integrator="euler"))`: a run's model (payload a mocap
                  body, the forearm/floor contact an explicit pair, Euler). Its payload is
                  folded into the forearm's inertial as a run's rigid hold does
                  (`rimp_arm.sim.combined_inertial`, then mj_setConst), so that the home
                  keyframe's pressures hold the arm;
  probe           the same arm from the same `compose()` PyMJCF tree (bodies, masses,
                  inertias, joints, ranges, damping, geoms of models/rimp1000), with each
                  plugin actuator replaced by a built-in `motor` on its joint (joint
                  transmission, gear 1; the waist's reflected armature, the plugin's
                  armature x gear^2, carried over as the motor's armature, so the mass
                  matrix is the full arm's), ctrlrange +-3x the largest holding torque; no
                  payload body, no equality, no exclusion, no keyframe, contacts disabled
                  (option flag contact="disable"), joint frictionloss 0, Euler;
  probe_friction  the probe with the rimp1000 file's joint frictionloss (read from `full`).

Each is timed with `mujoco.rollout.rollout` (the C loop, no Python per step, one MjData,
persistent_pool=False: single-threaded) over --steps steps from the arm at home: the `home`
keyframe for the rimp models, qpos HOME_QPOS at rest for the probes. Commands are smooth
and small (per joint sinusoids of 0.5, 0.7, 0.9 Hz): the hydraulic models get the
keyframe's valve currents + 0.02 sin; a probe gets gravity compensation (qfrc_bias of its
current state mapped through the actuator moments) + a weak pull to home (300 N m/rad) +
5% of the largest holding torque times sin, computed in a Python pre-pass of the same steps
and recorded, then replayed open loop by the rollout (MuJoCo being deterministic, the
replay is the recorded trajectory: the arm stays near home; the home torque alone would
not hold it, the upper arm's raised pose being an unstable equilibrium of a constant
torque, and the shoulder would drift to its limit). The table's last column checks that
every model stays near home (no joint limit rows). CPU time (time.process_time) and wall
time, --repeats repetitions interleaved between the models (after one warm-up each),
medians in microseconds per step.

Then, where the lean model's step goes: MuJoCo's profiler (mjData.timer, filled when a
clock is installed as mjcb_time; here GLFW's native glfwGetTime on GLFW's null platform,
so no Python runs inside a step) over --steps mj_step calls from a Python loop, per-step
averages of each mjtTimer stage (of 3 interleaved passes, per model the one with the least
step time), lean beside probe_friction (and full). The profiler's own clock reads are
included in its figures; the rollout timings above run without it.

Run:  .venv/bin/python benchmarks/bench_lean.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import platform
import statistics
import sys
import time

import mujoco
import numpy as np
from mujoco import rollout

import rimp_arm
from rimp_arm._plugin import PLUGIN_NAME
from rimp_arm.arm import arm_dofs, payload_grip
from rimp_arm.plants.hydraulic.model import HOME_QPOS, JOINTS, compose
from rimp_arm.plants.lean import Features
from rimp_arm.sim import combined_inertial

LEAN = Features(free_payload=False, contacts="pairs", integrator="euler")
#: per-joint frequencies of the command sinusoids (Hz), joint order of JOINTS
FREQ_HZ = np.array([0.5, 0.7, 0.9])
VALVE_AMPLITUDE = 0.02  # valve current (normalised, ctrlrange -1..1)
PROBE_AMPLITUDE = 0.05  # of the largest holding torque
PROBE_KP = 300.0  # N m/rad, the probes' recorded pull towards home
BASELINE = "probe_friction"
TARGET = 1.3
PROFILE_PASSES = 3
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
ARM_BODIES = ("turret", "upper_arm", "forearm")

# mjtTimer stages in pipeline order, with their depth (nesting) for the table
TIMER_STAGES = (
    ("mjTIMER_STEP", 0),
    ("mjTIMER_FORWARD", 1),
    ("mjTIMER_POSITION", 2),
    ("mjTIMER_POS_KINEMATICS", 3),
    ("mjTIMER_POS_INERTIA", 3),
    ("mjTIMER_POS_COLLISION", 3),
    ("mjTIMER_COL_BROAD", 4),
    ("mjTIMER_COL_NARROW", 4),
    ("mjTIMER_POS_MAKE", 3),
    ("mjTIMER_POS_PROJECT", 3),
    ("mjTIMER_VELOCITY", 2),
    ("mjTIMER_ACTUATION", 2),
    ("mjTIMER_CONSTRAINT", 2),
    ("mjTIMER_ADVANCE", 1),
)


# --- the models ------------------------------------------------------------------------


def lean_model() -> mujoco.MjModel:
    """The lean arm with its payload folded into the forearm (a run's rigid hold)."""
    model = rimp_arm.load_model(features=LEAN)
    f, rel_pos, rel_quat = payload_grip(model)
    p = model.body("payload").id
    forearm = (
        float(model.body_mass[f]),
        model.body_ipos[f].copy(),
        model.body_iquat[f].copy(),
        model.body_inertia[f].copy(),
    )
    payload = (float(model.body_mass[p]), rel_pos, rel_quat, model.body_inertia[p].copy())
    mass, ipos, iquat, inertia = combined_inertial([forearm, payload])
    model.body_mass[f], model.body_ipos[f] = mass, ipos
    model.body_iquat[f], model.body_inertia[f] = iquat, inertia
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def probe_model(full: mujoco.MjModel, friction: bool) -> mujoco.MjModel:
    """The rimp1000 arm with built-in motors on its joints and nothing else (see above);
    friction: the joints' frictionloss of `full` (else 0)."""
    root = compose()
    for act in list(root.actuator.all_children()):
        if getattr(act, "plugin", None) != PLUGIN_NAME:
            continue
        name = act.name
        if name not in JOINTS:
            raise ValueError(f"plugin actuator {name!r} is not named like an arm joint")
        armature = getattr(act, "armature", None) or 0.0
        if armature and act.joint is None:
            raise ValueError(f"actuator {name!r}: armature on a non-joint transmission")
        gear = act.gear[0] if act.gear is not None else 1.0
        act.remove()
        # reflected inertia armature x gear^2 on the joint, as the plugin actuator gives
        root.actuator.add(
            "motor", name=name, joint=name, gear=(1, 0, 0, 0, 0, 0), armature=armature * gear**2
        )
    for ext in list(root.extension.all_children()):
        if getattr(ext, "plugin", None) == PLUGIN_NAME:
            ext.remove()
    root.find("body", "payload").remove()
    for el in [*root.equality.all_children(), *root.contact.all_children()]:
        el.remove()
    for key in list(root.keyframe.all_children()):
        key.remove()
    root.option.integrator = "Euler"
    root.option.flag.contact = "disable"
    frictionloss = full.dof_frictionloss[arm_dofs(full)]
    for name, fl in zip(JOINTS, frictionloss, strict=True):
        root.find("joint", name).frictionloss = float(fl) if friction else 0.0
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())
    hold = probe_hold(model)
    limit = 3.0 * np.abs(hold).max()
    model.actuator_ctrllimited[:] = 1
    model.actuator_ctrlrange[:] = (-limit, limit)
    return model


def probe_home(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    mujoco.mj_resetData(model, data)
    for name, q in zip(JOINTS, HOME_QPOS, strict=True):
        data.joint(name).qpos = q
    mujoco.mj_forward(model, data)


def probe_hold(model: mujoco.MjModel) -> np.ndarray:
    """ctrl that holds the probe at home: moment^T ctrl = qfrc_bias (qvel = 0)."""
    data = mujoco.MjData(model)
    probe_home(model, data)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(
        moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
    )
    return np.linalg.solve(moment.T, data.qfrc_bias)


def start_state(model: mujoco.MjModel, data: mujoco.MjData, probe: bool) -> np.ndarray:
    """The full physics state at home (leaves `data` there)."""
    if probe:
        probe_home(model, data)
    else:
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        mujoco.mj_forward(model, data)
    state = np.empty(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(model, data, state, STATE)
    return state


def commands(model: mujoco.MjModel, state0: np.ndarray, nstep: int, probe: bool) -> np.ndarray:
    """(nstep, nu) smooth small commands about the holding control (for a probe: recorded
    from a Python pre-pass from state0, see the module docstring)."""
    t = np.arange(nstep)[:, None] * model.opt.timestep
    wave = np.sin(2 * np.pi * FREQ_HZ * t + np.array([0.0, 1.0, 2.0]))
    if not probe:
        return np.ascontiguousarray(model.key("home").ctrl + VALVE_AMPLITUDE * wave)
    hold = probe_hold(model)
    wave *= PROBE_AMPLITUDE * np.abs(hold).max()
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, state0, STATE)
    mujoco.mj_forward(model, data)
    dofs = arm_dofs(model)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(
        moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
    )
    to_ctrl = np.linalg.inv(moment[:, dofs].T)  # joint torques -> ctrl (constant: joints)
    home, lo, hi = np.array(HOME_QPOS), *model.actuator_ctrlrange.T
    ctrl = np.empty((nstep, model.nu))
    for k in range(nstep):
        # gravity and Coriolis of the current state (the mj_forward after each step)
        torque = data.qfrc_bias[dofs] + PROBE_KP * (home - data.qpos[dofs])
        ctrl[k] = np.clip(to_ctrl @ torque + wave[k], lo, hi)
        data.ctrl[:] = ctrl[k]
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)  # qfrc_bias of the new state
    return ctrl


def build(nstep: int) -> dict[str, dict]:
    full = rimp_arm.load_model()
    models = {
        "full": (full, False),
        "lean": (lean_model(), False),
        "probe": (probe_model(full, friction=False), True),
        "probe_friction": (probe_model(full, friction=True), True),
    }
    runs = {}
    for label, (model, probe) in models.items():
        data = mujoco.MjData(model)
        state0 = start_state(model, data, probe)
        ctrl = commands(model, state0, nstep, probe)
        runs[label] = {
            "model": model,
            "data": data,
            "state0": state0[None],
            "ctrl": ctrl[None],
            "out": np.empty((1, nstep, state0.size)),
        }
    return runs


def describe(label: str, model: mujoco.MjModel) -> str:
    integrator = mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_")
    contact = "off" if model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT else "on"
    fl = model.dof_frictionloss[arm_dofs(model)]
    return (
        f"  {label:<15} nq {model.nq:>2} nv {model.nv} nu {model.nu} na {model.na} "
        f"nbody {model.nbody} ngeom {model.ngeom:>2} npair {model.npair} neq {model.neq} "
        f"nexclude {model.nexclude} nplugin {model.nplugin} {integrator:<12} contact "
        f"{contact:<3} frictionloss {np.array2string(fl, precision=3)}"
    )


def probe_check(full: mujoco.MjModel, probe: mujoco.MjModel) -> str:
    """How the probe's arm compares with the full model's: bodies, joints, mass matrix."""
    same_bodies = all(
        np.array_equal(getattr(full, f)[full.body(b).id], getattr(probe, f)[probe.body(b).id])
        for b in ARM_BODIES
        for f in ("body_mass", "body_inertia", "body_ipos", "body_pos")
    )
    fd, pd = arm_dofs(full), arm_dofs(probe)
    same_joints = all(
        np.array_equal(full.joint(j).range, probe.joint(j).range) for j in JOINTS
    ) and np.array_equal(full.dof_damping[fd], probe.dof_damping[pd])

    def mass_matrix(model, probe_side):
        data = mujoco.MjData(model)
        if probe_side:
            probe_home(model, data)
        else:
            mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
            mujoco.mj_forward(model, data)
        m = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, m)
        dofs = arm_dofs(model)
        return m[np.ix_(dofs, dofs)]

    mf, mp = mass_matrix(full, False), mass_matrix(probe, True)
    rel = np.abs(mf - mp).max() / np.abs(mf).max()
    return (
        f"probe vs full arm: bodies (mass, inertia, pos) {'equal' if same_bodies else 'DIFFER'}, "
        f"joint ranges and damping {'equal' if same_joints else 'DIFFER'}, mass matrix at home "
        f"(armature included) max rel diff {rel:.1e}"
    )


# --- timing ----------------------------------------------------------------------------


def time_rollout(run: dict) -> tuple[float, float]:
    """(CPU s, wall s) of one rollout of the run's steps."""
    c0, w0 = time.process_time(), time.perf_counter()
    rollout.rollout(
        run["model"],
        run["data"],
        run["state0"],
        run["ctrl"],
        state=run["out"],
        persistent_pool=False,
    )
    return time.process_time() - c0, time.perf_counter() - w0


def max_drift(run: dict) -> float:
    """Largest |arm q - home| (rad) over the rollout's steps (its state output)."""
    model = run["model"]
    # full physics state: time, then qpos
    qadr = np.array([model.joint(j).qposadr[0] for j in JOINTS])
    q = run["out"][0][:, 1 + qadr]
    if not np.all(np.isfinite(q)):
        return float("nan")
    return float(np.abs(q - np.array(HOME_QPOS)).max())


# --- MuJoCo's profiler -----------------------------------------------------------------


def native_clock():
    """A C function returning seconds (GLFW's glfwGetTime, null platform: no display
    needed), for mjcb_time; None and a reason if unavailable."""
    try:
        import glfw
        import glfw.library

        glfw.init_hint(glfw.PLATFORM, glfw.PLATFORM_NULL)
        if not glfw.init():
            return None, "glfw.init() failed on the null platform"
        lib = ctypes.CDLL(glfw.library.glfw._name)
        clock = lib.glfwGetTime
        clock.restype, clock.argtypes = ctypes.c_double, []
        return clock, ""
    except Exception as exc:  # no glfw, an old GLFW without the null platform, ...
        return None, f"{type(exc).__name__}: {exc}"


def profile(run: dict, nstep: int) -> np.ndarray:
    """Per-step duration (s) of each mjtTimer (mjNTIMER,), nstep mj_step from home."""
    model, data = run["model"], mujoco.MjData(run["model"])
    mujoco.mj_setState(model, data, run["state0"][0], STATE)
    mujoco.mj_forward(model, data)
    for i in range(mujoco.mjtTimer.mjNTIMER):
        data.timer[i].duration, data.timer[i].number = 0.0, 0
    ctrl, step, c = run["ctrl"][0], mujoco.mj_step, data.ctrl
    for u in ctrl:
        c[:] = u
        step(model, data)
    steps = data.timer[mujoco.mjtTimer.mjTIMER_STEP].number
    out = np.array([data.timer[i].duration for i in range(mujoco.mjtTimer.mjNTIMER)])
    return out / max(steps, 1)


def print_profile(runs: dict, nstep: int) -> None:
    labels = ["lean", BASELINE, "full"]
    clock, why = native_clock()
    if clock is None:
        print(f"\nMuJoCo profiler skipped: no native clock for mjcb_time ({why})")
        return
    mujoco.set_mjcb_time(clock)
    try:
        passes = {label: [] for label in labels}
        for _ in range(PROFILE_PASSES):  # interleaved, like the timings
            for label in labels:
                passes[label].append(profile(runs[label], nstep))
        # per model the least disturbed pass (least step time): its stages add up
        step = int(mujoco.mjtTimer.mjTIMER_STEP)
        per_step = {label: min(passes[label], key=lambda p: p[step]) for label in labels}
    finally:
        mujoco.set_mjcb_time(None)
        import glfw

        glfw.terminate()
    if not any(per_step[label].any() for label in labels):
        print("\nMuJoCo profiler: every mjData.timer reads 0 (not filled by this build): skipped")
        return
    names = [n for n, _ in TIMER_STAGES if hasattr(mujoco.mjtTimer, n)]
    print(
        f"\nwhere a step goes (MuJoCo profiler, mjData.timer, {nstep} mj_step from a Python "
        f"loop, best of {PROFILE_PASSES} passes; us per step, the profiler's clock reads "
        f"included)"
    )
    head = "".join(f"{label:>16}" for label in labels)
    print(f"{'stage':<30}{head}{'lean - ' + BASELINE:>24}")
    us = {label: 1e6 * per_step[label] for label in labels}

    def row(name: str, values: dict) -> None:
        cols = "".join(f"{values[label]:>16.3f}" for label in labels)
        print(f"{name:<30}{cols}{values['lean'] - values[BASELINE]:>24.3f}")

    depth = dict(TIMER_STAGES)
    for name in names:
        i = int(getattr(mujoco.mjtTimer, name))
        label = "  " * depth[name] + name.removeprefix("mjTIMER_").lower()
        row(label, {k: v[i] for k, v in us.items()})
    t = mujoco.mjtTimer

    def rest(parent, children):
        return {k: v[parent] - sum(v[c] for c in children) for k, v in us.items()}

    row(
        "  (step, untimed)",
        rest(t.mjTIMER_STEP, [t.mjTIMER_FORWARD, t.mjTIMER_ADVANCE]),
    )
    row(
        "    (forward, untimed)",
        rest(
            t.mjTIMER_FORWARD,
            [t.mjTIMER_POSITION, t.mjTIMER_VELOCITY, t.mjTIMER_ACTUATION, t.mjTIMER_CONSTRAINT],
        ),
    )
    print(
        "actuation: the servo-valve plugin's compute (forces from the chamber pressures);\n"
        "advance: its state update (plugin advance: spool and pressures) and the integrator;\n"
        "(forward, untimed): mj_fwdAcceleration, sensors, energy"
    )


# --- main ------------------------------------------------------------------------------


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(
                (ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu
            )
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        load = "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "load average unknown"
    return (
        f"machine: {platform.platform()}, {platform.machine()}, {cpu}, cpu count "
        f"{os.cpu_count()} ({usable} usable), {load}; Python {platform.python_version()}, "
        f"MuJoCo {mujoco.__version__}, numpy {np.__version__}"
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    nstep = args.steps

    runs = build(nstep)
    print(f"command: {' '.join([sys.executable, *sys.argv])}")
    print(machine())
    print(
        f"{nstep} steps x {args.repeats} repeats (interleaved), timestep "
        f"{runs['full']['model'].opt.timestep} s, mujoco.rollout.rollout single-threaded, "
        f"start at home {HOME_QPOS}"
    )
    for label, run in runs.items():
        print(describe(label, run["model"]))
    print(probe_check(runs["full"]["model"], runs["probe"]["model"]))

    for run in runs.values():  # warm-up: caches, page faults of the output buffers
        time_rollout(run)
    cpu = {label: [] for label in runs}
    wall = {label: [] for label in runs}
    for _ in range(args.repeats):
        for label, run in runs.items():
            c, w = time_rollout(run)
            cpu[label].append(c)
            wall[label].append(w)
    med_cpu = {k: 1e6 * statistics.median(v) / nstep for k, v in cpu.items()}
    med_wall = {k: 1e6 * statistics.median(v) / nstep for k, v in wall.items()}

    print(
        f"\n{'model':<16}{'CPU us/step':>12}{'wall us/step':>14}"
        f"{'CPU / ' + BASELINE:>24}{'wall / ' + BASELINE:>25}{'max |q - home| (rad)':>23}"
    )
    for label, run in runs.items():
        print(
            f"{label:<16}{med_cpu[label]:>12.3f}{med_wall[label]:>14.3f}"
            f"{med_cpu[label] / med_cpu[BASELINE]:>24.2f}"
            f"{med_wall[label] / med_wall[BASELINE]:>25.2f}{max_drift(run):>23.4f}"
        )
    print(
        f"lean / full: CPU {med_cpu['lean'] / med_cpu['full']:.2f}, "
        f"wall {med_wall['lean'] / med_wall['full']:.2f}"
    )
    ratio = med_cpu["lean"] / med_cpu[BASELINE]
    verdict = "met" if ratio <= TARGET else "not met"
    print(
        f"lean / {BASELINE}: {ratio:.2f} (target <= {TARGET}: {verdict}; CPU medians; wall "
        f"{med_wall['lean'] / med_wall[BASELINE]:.2f})"
    )

    print_profile(runs, nstep)


if __name__ == "__main__":
    main()
