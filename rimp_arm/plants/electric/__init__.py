"""The electric d-c motor arm: its models (`model`: composition, compilation, the rigid
payload model of the centralised baselines) and the plants (`plant`)."""

from rimp_arm.plants.electric.plant import ElectricArm, FrictionlessElectricArm

__all__ = ["ElectricArm", "FrictionlessElectricArm"]
