"""The bundled plants (one module each); importing this package registers them."""

from rimp_arm.plants.electric import ElectricArm
from rimp_arm.plants.hydraulic import HydraulicArm

__all__ = ["ElectricArm", "HydraulicArm"]
