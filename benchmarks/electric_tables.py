"""The electric arm README's derived tables, computed from the compiled models.

    python benchmarks/electric_tables.py     # every table (a few seconds)

Printed as Markdown, to paste into models/electric_arm/README.md;
tests/test_electric_readme.py checks the README's figures against the same functions.

- Rotor-side inertia J_i = M_ii / G_i^2 (kg m^2): min and max along every bundled electric
  scenario's reference path (sampled every 10 ms, built the way the runner builds it), with
  the payload rigidly part of the forearm (`rigid_payload_model`). M comes from mj_fullM
  after mj_forward, so its diagonal includes the reflected rotor inertia G_i^2 Jm (the
  actuator `armature`).
- Holding torques: the static (gravity) joint torque from mj_inverse at zero velocity and
  acceleration (constraints, i.e. the Coulomb friction, disabled), as a fraction of the
  peak joint torque G_i * 0.9 N m, at `home` and the worst along the bundled paths.
- Peak motor speeds G_i |dq_i/dt| along the bundled paths.
"""

from __future__ import annotations

import copy
import functools

import mujoco
import numpy as np

import rimp_arm
from rimp_arm.engine.runner import build_reference, load_for_run
from rimp_arm.model import ELECTRIC_RATED_PAYLOAD_KG, HOME_QPOS, JOINTS, rigid_payload_model
from rimp_arm.reference import ArmGeometry

SCENARIOS = (
    "electric_painting_line",
    "electric_welding_circle",
    "electric_payload_pickup",
    "electric_payload_drop",
    "electric_waist_swing",
)
#: payload masses (kg) of the tables: "empty" (MuJoCo needs a mass > 0: 1 g), rated, 4 kg
PAYLOADS = (1e-3, ELECTRIC_RATED_PAYLOAD_KG, 4.0)
#: reference sampling period (s)
DT = 0.01
#: J_i is printed in units of 1e-4 kg m^2 with this many decimals
J_UNIT = 1e-4
J_DECIMALS = 2
#: holding fractions are printed in % with this many decimals
HOLD_DECIMALS = 1


def payload_label(kg: float) -> str:
    return "empty" if kg < 0.01 else f"{kg:g} kg"


@functools.cache
def reference_paths() -> dict[str, np.ndarray]:
    """Joint angles (n, 3) of every bundled electric scenario's reference, every DT seconds
    over its duration, built as the runner builds them."""
    geometry = ArmGeometry.from_model(rimp_arm.load_model("electric"))
    out = {}
    for name in SCENARIOS:
        scn = load_for_run(name, {}, None)
        ref = build_reference(scn, geometry)
        n = int(round(scn["scenario"]["duration"] / DT))
        out[name] = np.asarray(ref(DT * np.arange(n + 1)), dtype=float)
    return out


def gears(model: mujoco.MjModel) -> np.ndarray:
    return np.asarray(model.actuator_gear[:, 0], dtype=float)


def rotor_inertia(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """J_i = M_ii / G_i^2 (kg m^2), (n, 3), at every row of qpos (rad) of a rigid model."""
    data = mujoco.MjData(model)
    full = np.zeros((model.nv, model.nv))
    g2 = gears(model) ** 2
    out = np.empty((len(qpos), model.nv))
    for k, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        out[k] = np.diag(full) / g2
    return out


@functools.cache
def rotor_inertia_ranges() -> dict[tuple[str, float], np.ndarray]:
    """{(scenario, payload kg): (3, 2) array of [min, max] J_i (kg m^2) per joint}."""
    out = {}
    for kg in PAYLOADS:
        model = rigid_payload_model(kg)
        for name, q in reference_paths().items():
            j = rotor_inertia(model, q)
            out[name, kg] = np.stack([j.min(axis=0), j.max(axis=0)], axis=1)
    return out


def static_torque(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """Joint torques (N m), (n, 3), that hold a rigid model at rest at every row of qpos:
    mj_inverse at zero velocity and acceleration, constraints (Coulomb friction) disabled."""
    model = copy.copy(model)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    data = mujoco.MjData(model)
    out = np.empty((len(qpos), model.nv))
    for k, q in enumerate(qpos):
        data.qpos[:] = q
        data.qvel[:] = 0.0
        data.qacc[:] = 0.0
        mujoco.mj_inverse(model, data)
        out[k] = data.qfrc_inverse
    return out


def peak_torque(model: mujoco.MjModel) -> np.ndarray:
    """Peak motor torque (N m): the upper end of ctrlrange (ctrl is the motor torque)."""
    return np.asarray(model.actuator_ctrlrange[:, 1], dtype=float)


@functools.cache
def holding_fractions() -> dict[float, dict[str, object]]:
    """{payload kg: {"home": (3,) fraction of peak, "worst": (3,) max |fraction| on the
    bundled paths, "worst_at": (3,) scenario of that maximum}}: static torque / G / 0.9."""
    out: dict[float, dict[str, object]] = {}
    for kg in PAYLOADS:
        model = rigid_payload_model(kg)
        scale = gears(model) * peak_torque(model)
        home = static_torque(model, np.array([HOME_QPOS]))[0] / scale
        worst = np.zeros(3)
        worst_at = [""] * 3
        for name, q in reference_paths().items():
            frac = np.abs(static_torque(model, q) / scale).max(axis=0)
            for i in range(3):
                if frac[i] > worst[i]:
                    worst[i], worst_at[i] = frac[i], name
        out[kg] = {"home": home, "worst": worst, "worst_at": tuple(worst_at)}
    return out


@functools.cache
def peak_motor_speeds() -> dict[str, np.ndarray]:
    """{scenario: (3,) peak |G_i dq_i/dt| (rad/s) of the motor shafts along the reference}."""
    g = gears(rimp_arm.load_model("electric"))
    return {
        name: (np.abs(np.gradient(q, DT, axis=0)) * g).max(axis=0)
        for name, q in reference_paths().items()
    }


def _j(x: float) -> str:
    return f"{x / J_UNIT:.{J_DECIMALS}f}"


def rotor_inertia_table() -> list[str]:
    head = " | ".join(f"{j} J_{i + 1} (10⁻⁴ kg m²)" for i, j in enumerate(JOINTS))
    rows = [
        f"| scenario | payload | {head} |",
        "|---|---|---|---|---|",
    ]
    ranges = rotor_inertia_ranges()
    for name in SCENARIOS:
        for kg in PAYLOADS:
            r = ranges[name, kg]
            cells = [f"`{name}`", payload_label(kg)]
            cells += [f"{_j(lo)}–{_j(hi)}" for lo, hi in r]  # en dash: not a minus
            rows.append("| " + " | ".join(cells) + " |")
    return rows


def holding_table() -> list[str]:
    rows = [
        "| payload | waist at `home` | shoulder at `home` | elbow at `home` | shoulder worst "
        "on the paths | elbow worst on the paths |",
        "|---|---|---|---|---|---|",
    ]
    for kg in PAYLOADS:
        h = holding_fractions()[kg]
        cells = [payload_label(kg)]
        cells += [f"{100 * x:.{HOLD_DECIMALS}f}%" for x in h["home"]]
        for i in (1, 2):
            cells.append(f"{100 * h['worst'][i]:.{HOLD_DECIMALS}f}% (`{h['worst_at'][i]}`)")
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def motor_speed_table() -> list[str]:
    rows = [
        "| scenario | " + " | ".join(f"{j} (rad/s)" for j in JOINTS) + " |",
        "|---|---|---|---|",
    ]
    for name, v in peak_motor_speeds().items():
        rows.append(f"| `{name}` | " + " | ".join(f"{x:.1f}" for x in v) + " |")
    return rows


def main() -> None:
    print("\n".join(rotor_inertia_table()), end="\n\n")
    print("\n".join(holding_table()), end="\n\n")
    print("\n".join(motor_speed_table()))


if __name__ == "__main__":
    main()
