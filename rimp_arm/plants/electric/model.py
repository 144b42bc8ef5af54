"""The electric d-c motor arm's models: `models/electric_arm` (PUMA 560 joints 1-3 data)
composed as an MjSpec (PyMJCF does not know MuJoCo's `<dcmotor>`) with the payload welded
to the forearm, compiled (cached per process); and the arm with its payload a rigid part of
the forearm, the nominal model of the centralised baselines.
"""

from __future__ import annotations

import copy
import functools

import mujoco
import numpy as np

from rimp_arm.arm import MODELS_DIR, PARKED_GRAVCOMP, fill_home_keyframe, positive
from rimp_arm.plants.lean import FULL, Features, lean_spec

#: the electric d-c motor arm (PUMA 560 joints 1-3 data, models/electric_arm/README.md)
ELECTRIC_SCENE_XML = MODELS_DIR / "electric_arm" / "scene.xml"
#: the electric arms: as the README's tables, and with every joint and motor friction
#: (Coulomb frictionloss, motor viscous damping) set to 0, the plant closest to model (4)
ELECTRIC_VARIANTS = ("electric", "electric_frictionless")
#: Arm pose of the `home` keyframe (rad): waist, shoulder, elbow.
HOME_QPOS = (0.0, 0.3, -0.9)
#: The electric arm's rated payload (kg): the PUMA 560's 2.5 kg (models/electric_arm/README.md).
ELECTRIC_RATED_PAYLOAD_KG = 2.5
#: Its payload: a 0.1 m aluminium-box part, centred 0.05 m beyond its tool flange.
ELECTRIC_PAYLOAD_MASS_KG = 2.5
ELECTRIC_PAYLOAD_HALF_SIZE_M = (0.05, 0.05, 0.05)
ELECTRIC_PAYLOAD_OFFSET_M = (0.5383, 0.0, 0.0)


def _electric_spec(frictionless: bool) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(ELECTRIC_SCENE_XML))
    if frictionless:
        for joint in spec.joints:
            joint.frictionloss = 0.0
        for act in spec.actuators:
            act.damping = np.zeros_like(act.damping)
    return spec


def compose_electric(
    *, payload_mass: float | None = None, frictionless: bool = False
) -> mujoco.MjSpec:
    """The electric arm's scene with the payload on the flange, as an MjSpec (PyMJCF does not
    know MuJoCo's `<dcmotor>`): the same payload body, weld and keyframe as `compose`.
    frictionless: joint Coulomb friction and motor viscous damping 0 (`electric_frictionless`)."""
    payload_mass = positive("payload_mass (kg)", payload_mass)
    spec = _electric_spec(frictionless)
    mass = ELECTRIC_PAYLOAD_MASS_KG if payload_mass is None else payload_mass
    # forearm origin at qpos0: turret 0.54 + shoulder 0.13 up, upper arm 0.4318 along x
    pos = (0.4318 + ELECTRIC_PAYLOAD_OFFSET_M[0], 0.0, 0.54 + 0.13)
    body = spec.worldbody.add_body(name="payload", pos=pos, gravcomp=PARKED_GRAVCOMP)
    body.add_freejoint(name="payload_free")
    body.add_geom(
        name="payload_box",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=ELECTRIC_PAYLOAD_HALF_SIZE_M,
        mass=mass,
        rgba=(0.3, 0.6, 0.9, 1),
        contype=1,
        conaffinity=3,
    )
    spec.add_equality(
        name="payload_weld",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1="forearm",
        name2="payload",
        # weld data: anchor (3), relpose pos (3), quat (4), torquescale, (unused)
        data=[0, 0, 0, *ELECTRIC_PAYLOAD_OFFSET_M, 1, 0, 0, 0, 1, 0],
        solref=(0.002, 1),
    )
    spec.add_exclude(name="payload_forearm", bodyname1="forearm", bodyname2="payload")
    spec.add_key(name="home")
    return spec


def rigid_payload_model(
    payload_mass: float = ELECTRIC_PAYLOAD_MASS_KG, *, variant: str = "electric"
) -> mujoco.MjModel:
    """The electric arm (variant: one of ELECTRIC_VARIANTS) with its payload a rigid part
    of the forearm (no free joint, no weld): the nominal model of the computed-torque
    baseline and of J_i = M_ii / G_i^2 (qpos is the arm's three joints only)."""
    positive("payload_mass (kg)", payload_mass)
    if variant not in ELECTRIC_VARIANTS:
        raise ValueError(f"variant {variant!r}: allowed: {', '.join(ELECTRIC_VARIANTS)}")
    spec = _electric_spec(variant == "electric_frictionless")
    # a body without joints is rigidly part of its parent; its geom gives mass and inertia
    body = spec.body("forearm").add_body(name="payload", pos=ELECTRIC_PAYLOAD_OFFSET_M)
    body.add_geom(
        name="payload_box",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=ELECTRIC_PAYLOAD_HALF_SIZE_M,
        mass=payload_mass,
        contype=0,
        conaffinity=0,
    )
    return spec.compile()


def load_model(
    variant: str = "electric", *, payload_mass: float | None = None, features: Features = FULL
) -> mujoco.MjModel:
    """Compile an electric arm (one of ELECTRIC_VARIANTS); payload_mass (kg), default
    ELECTRIC_PAYLOAD_MASS_KG; features: what the model carries (`rimp_arm.plants.lean`,
    default everything). Keyframe `home` holds the arm at HOME_QPOS."""
    if variant not in ELECTRIC_VARIANTS:
        raise ValueError(f"variant {variant!r}: allowed: {', '.join(ELECTRIC_VARIANTS)}")
    payload_mass = positive("payload_mass (kg)", payload_mass)
    return copy.copy(_compiled(variant, payload_mass, features))


@functools.lru_cache(maxsize=32)
def _compiled(
    variant: str, payload_mass: float | None, features: Features = FULL
) -> mujoco.MjModel:
    frictionless = variant == "electric_frictionless"
    spec = compose_electric(payload_mass=payload_mass, frictionless=frictionless)
    model = lean_spec(spec, features).compile()  # lean_spec leaves a full one as it is
    fill_home_keyframe(model, HOME_QPOS)
    return model
