"""rimp-arm: a MuJoCo testbed for decentralised adaptive control of robot arms (a hydraulic
RIMP-1000-class arm and a d-c motor arm), after Malinowski."""

from rimp_arm._plugin import PluginVersionError, load_plugin
from rimp_arm._version import __version__
from rimp_arm.model import (
    JOINTS,
    hold_pressures,
    load_model,
    set_arm_pose,
    set_payload_mass,
    set_supply_pressure,
    supply_pressure_adr,
    valve_params,
)
from rimp_arm.sweep import sweep  # the function; the module stays in sys.modules


def run(scenario: str, **overrides):
    """Run a scenario (bundled name or TOML path); see rimp_arm.runner.run."""
    from rimp_arm.runner import run as _run

    return _run(scenario, **overrides)


__all__ = [
    "__version__",
    "run",
    "sweep",
    "JOINTS",
    "PluginVersionError",
    "hold_pressures",
    "load_model",
    "load_plugin",
    "set_arm_pose",
    "set_payload_mass",
    "set_supply_pressure",
    "supply_pressure_adr",
    "valve_params",
]
