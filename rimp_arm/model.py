"""The plant: composes the RIMP-1000-class arm with PyMJCF and compiles it.

The static files (`models/rimp1000/rimp1000.xml`, `scene.xml`) open in any MuJoCo viewer.
Variants are composed here with `dm_control.mjcf`: the payload (a free body welded to the
forearm by the equality `payload_weld`) and, later, the electric drive.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")  # dm_control must not probe for OpenGL
import mujoco  # noqa: E402
from dm_control import mjcf  # noqa: E402

from rimp_arm._plugin import PLUGIN_NAME, load_plugin  # noqa: E402

MODELS_DIR = Path(__file__).resolve().parent / "models"
if not (MODELS_DIR / "rimp1000").is_dir():  # running from a source tree (editable install)
    MODELS_DIR = Path(__file__).resolve().parent.parent / "models"

SCENE_XML = MODELS_DIR / "rimp1000" / "scene.xml"
VARIANTS = ("hydraulic",)
JOINTS = ("waist", "shoulder", "elbow")

#: Arm pose of the `home` keyframe (rad), joint order of JOINTS.
HOME_QPOS = (0.0, 0.3, -0.9)
#: Payload defaults: a 0.2 m steel-box fixture, mass in kg (model README).
PAYLOAD_MASS_KG = 20.0
PAYLOAD_HALF_SIZE_M = (0.1, 0.1, 0.1)
#: Payload centre in the forearm frame: 0.1 m beyond the tool flange (site `tool`).
PAYLOAD_OFFSET_M = (0.94, 0.0, 0.0)


@dataclass(frozen=True)
class ValveParams:
    """Config of one servo-valve plugin instance, as compiled (SI units)."""

    actuator: str
    actuator_type: str
    area_a: float
    area_b: float
    supply_pressure: float
    tank_pressure: float
    relief_pressure: float


def _positive(name: str, value: float | None) -> float | None:
    if value is None:
        return None
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return value


def compose(
    variant: str = "hydraulic",
    *,
    supply_pressure: float | None = None,
    payload_mass: float | None = None,
) -> mjcf.RootElement:
    """The scene with the payload on the flange, as a PyMJCF tree (not compiled)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown model variant {variant!r}; allowed: {', '.join(VARIANTS)}")
    supply_pressure = _positive("supply_pressure (Pa)", supply_pressure)
    payload_mass = _positive("payload_mass (kg)", payload_mass)
    root = mjcf.from_path(str(SCENE_XML))

    if supply_pressure is not None:
        for act in root.find_all("actuator"):
            if getattr(act, "plugin", None) == PLUGIN_NAME:
                _set_config(act, "supply_pressure", f"{supply_pressure:.17g}")

    mass = PAYLOAD_MASS_KG if payload_mass is None else payload_mass
    payload = root.worldbody.add("body", name="payload", pos=_payload_pos_qpos0())
    payload.add("freejoint", name="payload_free")
    payload.add(
        "geom",
        name="payload_box",
        type="box",
        size=PAYLOAD_HALF_SIZE_M,
        mass=mass,
        rgba=(0.3, 0.6, 0.9, 1),
        contype=1,
        conaffinity=1,
    )
    root.equality.add(
        "weld",
        name="payload_weld",
        body1="forearm",
        body2="payload",
        relpose=(*PAYLOAD_OFFSET_M, 1, 0, 0, 0),
        solref=(0.002, 1),
    )
    root.contact.add("exclude", name="payload_forearm", body1="forearm", body2="payload")
    # filled in after compilation, when the flange pose and hold pressures are known
    root.keyframe.add("key", name="home")
    return root


def _set_config(actuator: mjcf.Element, key: str, value: str) -> None:
    for cfg in actuator.get_children("config"):
        if cfg.key == key:
            cfg.value = value
            return
    actuator.add("config", key=key, value=value)


def _payload_pos_qpos0() -> tuple[float, float, float]:
    # forearm origin at qpos0: turret 0.6 + shoulder (0.15, 0.45) + upper arm 0.9 along x
    return (0.15 + 0.9 + PAYLOAD_OFFSET_M[0], 0.0, 0.6 + 0.45)


def load_model(
    variant: str = "hydraulic",
    *,
    supply_pressure: float | None = None,
    payload_mass: float | None = None,
) -> mujoco.MjModel:
    """Compile the arm with the plugin loaded.

    Args:
      variant: "hydraulic" (servo-valve driven joints).
      supply_pressure: nominal supply pressure p_s of every valve (Pa); default from the MJCF.
      payload_mass: payload mass (kg); default PAYLOAD_MASS_KG.

    Returns:
      The model; keyframe `home` holds the arm at HOME_QPOS with the payload welded on and
      chamber pressures that balance gravity (see `hold_pressures`).
    """
    load_plugin()
    root = compose(variant, supply_pressure=supply_pressure, payload_mass=payload_mass)
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())
    _fill_home_keyframe(model)
    return model


def _fill_home_keyframe(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    key = model.key("home").id
    set_arm_pose(model, data, HOME_QPOS)
    model.key_qpos[key] = data.qpos
    model.key_act[key] = data.act
    model.key_ctrl[key] = 0.0


def set_arm_pose(model: mujoco.MjModel, data: mujoco.MjData, arm_qpos) -> None:
    """Put the arm at arm_qpos (rad) at rest, the payload on the flange if welded, and set
    chamber pressures that hold it there (`hold_pressures`). Runs mj_forward."""
    arm_qpos = np.asarray(arm_qpos, dtype=float)
    for name, q in zip(JOINTS, arm_qpos, strict=True):
        data.joint(name).qpos = q
    data.qvel[:] = 0.0
    mujoco.mj_kinematics(model, data)
    weld = model.equality("payload_weld").id
    if data.eq_active[weld]:
        fore = data.body("forearm")
        pos = fore.xpos + fore.xmat.reshape(3, 3) @ np.asarray(PAYLOAD_OFFSET_M)
        data.joint("payload_free").qpos = np.concatenate([pos, fore.xquat])
    data.act[:] = hold_pressures(model, data)
    mujoco.mj_forward(model, data)


def valve_params(model: mujoco.MjModel) -> list[ValveParams]:
    """The compiled config of every servo-valve actuator, in actuator order."""
    out = []
    for i in range(model.nu):
        inst = model.actuator_plugin[i]
        if inst < 0:
            continue

        adr = model.plugin_attradr[inst]
        end = model.plugin_attradr[inst + 1] if inst + 1 < model.nplugin else len(model.plugin_attr)
        # attributes are stored in the plugin's declaration order, NUL-separated
        raw = bytes(model.plugin_attr[adr:end]).split(b"\0")
        values = {k: v.decode() for k, v in zip(_ATTRIBUTES, raw, strict=False) if v}

        def cfg(key: str, default: str | None = None, values: dict = values) -> str:
            if key not in values and default is None:
                raise KeyError(key)
            return values.get(key, default)  # type: ignore[return-value]

        supply = float(cfg("supply_pressure", "14e6"))
        area_a = float(cfg("area_a"))
        out.append(
            ValveParams(
                actuator=model.actuator(i).name,
                actuator_type=cfg("actuator_type", "cylinder"),
                area_a=area_a,
                area_b=float(cfg("area_b", repr(area_a))),
                supply_pressure=supply,
                tank_pressure=float(cfg("tank_pressure", "0")),
                relief_pressure=float(cfg("relief_pressure", repr(1.15 * supply))),
            )
        )
    return out


# declaration order of the plugin's attributes (servo_valve.c, kAttributes)
_ATTRIBUTES = (
    "supply_pressure",
    "tank_pressure",
    "relief_pressure",
    "rated_flow",
    "rated_pressure_drop",
    "spool_bandwidth",
    "laminar_pressure",
    "area_a",
    "area_b",
    "stroke",
    "length_min",
    "dead_volume_a",
    "dead_volume_b",
    "bulk_modulus",
    "leakage",
    "substeps",
    "actuator_type",
)


def hold_pressures(
    model: mujoco.MjModel, data: mujoco.MjData, supply: np.ndarray | None = None
) -> np.ndarray:
    """act vector (spool 0, p_A, p_B per valve) whose forces balance gravity at rest.

    The static actuator forces F solve moment^T F = qfrc_bias(qvel = 0) (one actuator per
    joint). Of the (p_A, p_B) pairs that give F, this picks the one a critical-centre valve
    settles to near null with no net flow: the flow balance of the open lands
    K sqrt(p_s - p_A) / A_A = K sqrt(p_B - p_T) / A_B, i.e. p_s - p_A = (A_A/A_B)^2 (p_B - p_T).
    supply: per-actuator live supply pressures (Pa); default the compiled ones.
    """
    qvel = data.qvel.copy()
    data.qvel[:] = 0.0
    mujoco.mj_fwdPosition(model, data)
    mujoco.mj_fwdVelocity(model, data)
    bias = data.qfrc_bias.copy()
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(
        moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
    )
    data.qvel[:] = qvel
    params = valve_params(model)
    # arm dofs only: the payload's free joint is held by the weld, whose load the bias carries
    arm_dofs = [model.joint(j).dofadr[0] for j in JOINTS]
    # the weld transmits the payload's weight: add it to the arm's bias via the constraint-free
    # equivalent, the payload's gravity at the flange (J^T m g)
    bias_arm = bias[arm_dofs].copy()
    weld = model.equality("payload_weld").id
    if data.eq_active[weld]:
        pid = model.body("payload").id
        # the payload hangs on the forearm: its weight acts through the forearm's Jacobian at
        # the payload's centre of mass
        jac_fore = np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jac_fore, None, data.xipos[pid], model.body("forearm").id)
        weight = -model.body_mass[pid] * model.opt.gravity
        bias_arm += jac_fore[:, arm_dofs].T @ weight
    forces = np.linalg.solve(moment[:, arm_dofs].T, bias_arm)
    act = np.zeros(model.na)
    for i, p in enumerate(params):
        ps = p.supply_pressure if supply is None else float(supply[i])
        pt = p.tank_pressure
        r2 = (p.area_a / p.area_b) ** 2
        pb = (ps * p.area_a + r2 * pt * p.area_a - forces[i]) / (r2 * p.area_a + p.area_b)
        pa = ps - r2 * (pb - pt)
        adr = model.actuator_actadr[i]
        act[adr : adr + 3] = (0.0, np.clip(pa, pt, ps), np.clip(pb, pt, ps))
    return act


def supply_pressure_adr(model: mujoco.MjModel) -> np.ndarray:
    """Indices into mjData.plugin_state of each valve's live supply pressure (Pa)."""
    return np.array(
        [model.plugin_stateadr[model.actuator_plugin[i]] for i in range(model.nu)], dtype=int
    )


def set_supply_pressure(model: mujoco.MjModel, data: mujoco.MjData, pressure_pa) -> None:
    """Change the live supply pressure of every valve (Pa, scalar or one per actuator).

    It lives in plugin_state, so it is per simulation in a `mujoco.batch.Batch` too:
    `batch.bind('plugin_state')[:, supply_pressure_adr(model)] = p` (shape (nsim, nu)).
    mj_resetData restores the compiled value.
    """
    data.plugin_state[supply_pressure_adr(model)] = pressure_pa


def set_payload_mass(model: mujoco.MjModel, mass_kg: float) -> None:
    """Change the payload's mass (kg) in place, scaling its inertia, then mj_setConst.

    In a Batch: `batch.body('payload').mass = m; batch.body('payload').inertia = ...;
    batch.set_const()` gives each simulation its own payload (see rimp_arm.sim).
    """
    _positive("payload_mass (kg)", mass_kg)
    pid = model.body("payload").id
    scale = mass_kg / model.body_mass[pid]
    model.body_mass[pid] = mass_kg
    model.body_inertia[pid] *= scale
    mujoco.mj_setConst(model, mujoco.MjData(model))
