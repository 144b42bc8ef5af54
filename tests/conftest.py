import mujoco
import numpy as np
import pytest

import rimp_arm


@pytest.fixture(scope="session")
def arm_model() -> mujoco.MjModel:
    return rimp_arm.load_model()


def step_response(model, joint: int, current: float, nstep: int = 200, data=None):
    """Joint velocity (rad/s) after each step of a valve-current step from `home`, added to
    the holding currents of the keyframe (which keep the arm at rest)."""
    d = mujoco.MjData(model) if data is None else data
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    hold = d.ctrl.copy()
    qvel = np.empty(nstep)
    act = np.empty((nstep, model.na))
    for k in range(nstep):
        d.ctrl[:] = hold
        d.ctrl[joint] = hold[joint] + current
        mujoco.mj_step(model, d)
        qvel[k] = d.qvel[joint]
        act[k] = d.act
    return qvel, act, d


def ctrl_c_when(argv, ready, *, delay: float = 0.0, timeout: float = 120.0, **popen):
    """Start argv in its own process group, wait until ready() (at most `timeout` s, failing
    with the process's output if it ends first), then send SIGINT to the whole group, as a
    terminal's Ctrl-C does, `delay` s later. Returns (the process, stdout, stderr): its
    returncode and pid (the group's id); the group is killed if it outlives the interrupt
    by a minute."""
    import os
    import signal
    import subprocess
    import time

    run = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        **popen,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + timeout
        while not ready():
            assert time.monotonic() < deadline and run.poll() is None, run.communicate()
            time.sleep(0.02)
        time.sleep(delay)
        os.killpg(run.pid, signal.SIGINT)
        out, err = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    return run, out, err
