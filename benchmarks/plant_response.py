"""Current-to-velocity step responses of each joint from `home`: velocity gain (model (5)),
the fitted "time constant" J/g of model (3), and the 63% rise time.

    python benchmarks/plant_response.py
"""

import mujoco
import numpy as np

import rimp_arm
from rimp_arm.identify import fit_conceptual_model, rise_time_63


def main() -> None:
    m = rimp_arm.load_model()
    print(
        f"{'joint':9s} {'current':>7s} {'v_ss rad/s':>10s} {'gain':>6s} {'J/g ms':>7s} "
        f"{'t63 ms':>6s} {'peak/v_ss':>9s}"
    )
    for j, name in enumerate(rimp_arm.JOINTS):
        for u in (0.1, 0.3, -0.3):
            d = mujoco.MjData(m)
            mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
            v = np.empty(250)
            for k in range(250):
                d.ctrl[:] = 0
                d.ctrl[j] = u
                mujoco.mj_step(m, d)
                v[k] = d.qvel[j]
            vss = v[-100:].mean()
            fit = fit_conceptual_model(np.full(250, u)[:200], v[:200], m.opt.timestep)
            t63 = rise_time_63(v, m.opt.timestep, vss)
            peak = (v.max() if u > 0 else v.min()) / vss
            print(
                f"{name:9s} {u:+7.1f} {vss:+10.4f} {vss / u:6.3f} {fit.tau_s * 1e3:7.2f} "
                f"{t63 * 1e3:6.0f} {peak:9.2f}"
            )


if __name__ == "__main__":
    main()
