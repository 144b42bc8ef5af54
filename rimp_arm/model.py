"""The arms' models by name: `load_model(variant)` compiles any registered plant's model
(cached), and the names users have imported from here since the first release, re-exported
from where they live now:

- what every arm model has (joints, payload, tool site, the drive that holds it):
  `rimp_arm.arm`;
- the hydraulic arms' composition and sizing: `rimp_arm.plants.hydraulic.model`, their
  servo valves: `rimp_arm.plants.hydraulic.valves`;
- the electric arm's: `rimp_arm.plants.electric.model`.

The static files (`models/rimp1000/*.xml`, `models/electric_arm/*.xml`) open in any MuJoCo
viewer; what varies (payload, supply pressure, sizing) is composed by each plant package.
"""

from __future__ import annotations

import functools

import mujoco

from rimp_arm.arm import (  # noqa: F401  (re-exported)
    MODELS_DIR,
    PARKED_GRAVCOMP,
    holding_ctrl,
    payload_offset,
    set_arm_pose,
    set_payload_mass,
    static_actuator_forces,
)
from rimp_arm.errors import ScenarioError
from rimp_arm.plants import PLANT_ALIASES, PLANTS, get_plant
from rimp_arm.plants.electric.model import (  # noqa: F401  (re-exported)
    ELECTRIC_PAYLOAD_HALF_SIZE_M,
    ELECTRIC_PAYLOAD_MASS_KG,
    ELECTRIC_PAYLOAD_OFFSET_M,
    ELECTRIC_RATED_PAYLOAD_KG,
    ELECTRIC_SCENE_XML,
    ELECTRIC_VARIANTS,
    compose_electric,
    rigid_payload_model,
)
from rimp_arm.plants.hydraulic.model import (  # noqa: F401  (re-exported)
    DEFAULT_VARIANT,
    HOME_QPOS,
    HYDRAULIC_SCENES,
    JOINTS,
    PAYLOAD_HALF_SIZE_M,
    PAYLOAD_MASS_KG,
    PAYLOAD_OFFSET_M,
    RATED_PAYLOAD,
    RATED_PAYLOAD_KG,
    SCENE_XML,
    Sizing,
    apply_sizing,
    compose,
)
from rimp_arm.plants.hydraulic.valves import (  # noqa: F401  (re-exported)
    PLUGIN_KEYS_DEF,
    PluginKey,
    ValveParams,
    check_supply_pressure,
    hold_pressures,
    holding_current,
    plugin_keys,
    set_supply_pressure,
    supply_pressure_adr,
    valve_params,
    valve_rest_state,
)

#: older names of the model variants, still accepted
ALIASES = PLANT_ALIASES
#: every registered model variant (plant name)
VARIANTS = tuple(PLANTS)


def canonical_variant(variant: str) -> str:
    """The model variant's name (an alias resolved); ValueError naming the allowed ones."""
    variant = PLANT_ALIASES.get(variant, variant)
    if variant not in PLANTS:
        allowed = ", ".join([*PLANTS, *PLANT_ALIASES])
        raise ValueError(f"unknown model variant {variant!r}; allowed: {allowed}")
    return variant


def load_model(variant: str = DEFAULT_VARIANT, **kwargs) -> mujoco.MjModel:
    """Compile the arm `variant` (a copy of a model compiled once per process).

    Args:
      variant: a registered plant: "rimp1000" (the paper's RIMP-1000, servo-valve driven
        joints, models/rimp1000; alias "hydraulic"), "rimp1000_rated60" (the soft arm sized
        for a 60 kg payload at 48-50 % load pressure), "electric" (d-c motors through gears,
        models/electric_arm) or "electric_frictionless" (the same without joint and motor
        friction).
      kwargs: the plant's model keywords: payload_mass (kg) for every arm; supply_pressure
        (Pa) and sizing (`Sizing` or a dict of its keys) for the hydraulic ones.

    Returns:
      The model; keyframe `home` holds the arm at rest at HOME_QPOS with the payload
      welded on (with the valves' rest pressures on the hydraulic arm).

    Raises:
      ScenarioError (a ValueError) naming the argument and what is allowed, as the other
      entry points (`rimp_arm.run`, `rimp_arm.sweep`, `rimp_arm.env.Environment`) do.
    """
    try:
        return get_plant(canonical_variant(variant)).build(**kwargs)
    except ScenarioError:
        raise
    except (ValueError, TypeError) as exc:  # a bad keyword's own message, as the one type
        raise ScenarioError(f"load_model({variant!r}): {exc}") from None


@functools.cache
def physics_timestep(variant: str = DEFAULT_VARIANT) -> float:
    """The physics step (s) of a model variant: its compiled `<option timestep>`, the one
    source that scenario validation, sweeps, the environment and the studies read."""
    return float(load_model(canonical_variant(variant)).opt.timestep)
