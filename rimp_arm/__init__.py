"""rimp-arm: a MuJoCo testbed for decentralised adaptive control of robot arms (a hydraulic
RIMP-1000-class arm and a d-c motor arm), after Malinowski."""

try:  # the laws live in the top-level controllers/, mapped into the package on install
    import rimp_arm.controllers  # noqa: F401
except ModuleNotFoundError as _exc:  # the source tree shadows a wheel install
    raise ImportError(
        f"rimp_arm was imported from {__path__[0]}, a source tree without its install "
        "mapping (controllers/, models/, the built plugin): run from another directory, or "
        "install the tree editable (`make`, or pip install --no-build-isolation -e .)"
    ) from _exc

from rimp_arm._plugin import PluginVersionError, load_plugin  # noqa: E402
from rimp_arm._version import __version__  # noqa: E402
from rimp_arm.model import (  # noqa: E402
    JOINTS,
    hold_pressures,
    load_model,
    set_arm_pose,
    set_payload_mass,
    set_supply_pressure,
    supply_pressure_adr,
    valve_params,
)
from rimp_arm.studies.sweep import sweep  # noqa: E402  (the function; the module stays in sys.modules)


def run(scenario: str, **overrides):
    """Run a scenario (bundled name or TOML path); see rimp_arm.engine.runner.run."""
    from rimp_arm.engine.runner import run as _run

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
