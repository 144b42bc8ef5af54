"""The hydraulic RIMP-1000-class arms: their models (`model`: composition, sizing,
compilation), their servo valves (`valves`: the plugin's config keys, each valve's config,
the rest state, the supply pressure, the drive), the plants (`plant`) and their linear
figures at a pose (`analysis`)."""

from rimp_arm.plants.hydraulic.plant import HydraulicArm, RatedSixtyArm

__all__ = ["HydraulicArm", "RatedSixtyArm"]
