"""The simulation engine: nsim simulations of one model on `mujoco.batch.Batch`
(`Simulator`, in parts: `simulator`, `payload`, `drive`, `records`). The names importable
from `rimp_arm.sim` since the first release are here."""

from rimp_arm.sim.drive import DriveParameters, PlantParams
from rimp_arm.sim.payload import (
    GRIP_DISTANCE_M,
    HOLD_MODES,
    PARK_M,
    PayloadHold,
    combined_inertial,
)
from rimp_arm.sim.records import RECORD, Records
from rimp_arm.sim.simulator import HoldError, Simulator, steps_per_period

__all__ = [
    "GRIP_DISTANCE_M",
    "HOLD_MODES",
    "PARK_M",
    "RECORD",
    "DriveParameters",
    "HoldError",
    "PayloadHold",
    "PlantParams",
    "Records",
    "Simulator",
    "combined_inertial",
    "steps_per_period",
]
