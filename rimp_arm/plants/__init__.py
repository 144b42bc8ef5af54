"""The plants: the seam every arm implements (`rimp_arm.plants.base`) and the bundled arms,
one package each (`hydraulic`, `electric`) holding everything that knows its drives.
Importing this package registers them in `PLANTS`."""

from rimp_arm.plants import hydraulic  # noqa: F401  (registered first: the default arm)
from rimp_arm.plants.base import (
    PAYLOAD_EVENTS,
    PLANT_ALIASES,
    PLANTS,
    Channel,
    EventKey,
    EventType,
    PayloadLimits,
    Plant,
    compile_model,
    get_plant,
    register,
)
from rimp_arm.plants.electric import ElectricArm
from rimp_arm.plants.hydraulic import HydraulicArm

__all__ = [
    "PAYLOAD_EVENTS",
    "PLANTS",
    "PLANT_ALIASES",
    "Channel",
    "ElectricArm",
    "EventKey",
    "EventType",
    "HydraulicArm",
    "PayloadLimits",
    "Plant",
    "compile_model",
    "get_plant",
    "register",
]
