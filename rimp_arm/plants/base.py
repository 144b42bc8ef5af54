"""The plant seam: what a plant (an arm model with its drives) tells the engine, the logs and
the plots.

In the spirit of dm_control's physics/task split and mjlab's one file per actuator kind: a
plant composes and compiles its model, resets a batch to a held pose, names its per-joint
drive channels with units (logs and plots draw whatever a plant declares), lists the events
it supports and the [plant] parameters that may differ per simulation. The runner, the
sinks and the plots ask the plant; adding a plant is one package (or module) that
subclasses `Plant` and registers it (`register`), plus its model files: the bundled ones
are `rimp_arm.plants.hydraulic` and `rimp_arm.plants.electric`, and tests/test_third_arm.py
adds a two-joint arm from outside the package.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from rimp_arm.errors import ScenarioError
from rimp_arm.plants.lean import FULL, Features

if TYPE_CHECKING:
    import mujoco

    from rimp_arm.sim import Simulator


@dataclass(frozen=True)
class Channel:
    """A per-joint drive quantity kept in mjData.act (one value per joint), e.g. a spool
    position or a chamber pressure."""

    name: str  # field name in logs: MCAP message field, Rerun entity joints/<name>
    unit: str  # SI unit of the values ("" for normalised quantities)
    doc: str  # one line, also the MCAP schema comment
    act_offset: int  # offset in each actuator's act block
    display_scale: float = 1.0  # plots show value * display_scale ...
    display_unit: str = ""  # ... in this unit
    group: str = ""  # channels drawn on one axis share a group ("pressures")
    label: str = ""  # short legend suffix (" p_A")


@dataclass(frozen=True)
class EventKey:
    """A key of an event (beyond `t` and `type`) or of a plant's [plant] table: a check and
    the text of what is allowed."""

    check: Callable[[Any], bool]
    allowed: str
    required: bool = True


@dataclass(frozen=True)
class EventType:
    """An event a plant supports: validation (its keys), what it does to the batch, a line
    for people, and a colour for plots."""

    name: str
    doc: str
    apply: Callable[[Simulator, Mapping[str, Any], np.ndarray], None]  # (sim, event, ids)
    describe: Callable[[Mapping[str, Any], float, Simulator, int], str]  # (event, t, sim, i)
    keys: Mapping[str, EventKey] = field(default_factory=dict)
    color: str = "tab:gray"


def _payload_drop(sim: Simulator, ev: Mapping[str, Any], ids: np.ndarray) -> None:
    sim.payload_drop(ids)


def _payload_pickup(sim: Simulator, ev: Mapping[str, Any], ids: np.ndarray) -> None:
    sim.payload_pickup(ids)


#: events of any arm with a welded payload
PAYLOAD_EVENTS: dict[str, EventType] = {
    "payload_drop": EventType(
        "payload_drop",
        "the payload weld deactivates: the payload falls",
        _payload_drop,
        lambda ev, t, sim, i: f"t = {t:.3f} s: payload dropped",
        color="tab:red",
    ),
    "payload_pickup": EventType(
        "payload_pickup",
        "the weld activates where the payload is (the gripper closes on it)",
        _payload_pickup,
        lambda ev, t, sim, i: f"t = {t:.3f} s: payload picked up",
        color="tab:purple",
    ),
}


class Plant:
    """Base class of a plant. Subclasses set the class attributes and implement
    `load_model`, and (optionally) override `reset` and extend `events`."""

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    #: the arm's joint names, in model order (`rimp_arm.arm.arm_joints` of its model)
    joints: ClassVar[tuple[str, ...]] = ()
    #: per-joint channels beyond position, velocity, command and actuator force
    channels: ClassVar[tuple[Channel, ...]] = ()
    #: [plant] keys of this arm beyond those of every arm (payload_mass, encoder_bits,
    #: payload_attached, payload_start): name -> check and what is allowed
    keys: ClassVar[Mapping[str, EventKey]] = {}
    #: the events this plant supports, by scenario `type`
    events: ClassVar[Mapping[str, EventType]] = PAYLOAD_EVENTS
    #: [plant] keys whose value may differ per simulation of one batch
    per_sim_params: ClassVar[tuple[str, ...]] = ("payload_mass",)
    #: [plant] keys that compile into the model (the actuator sizing): they may differ per
    #: simulation of a run too, the runner giving each set of values its own batch
    model_params: ClassVar[tuple[str, ...]] = ()
    #: what ctrl is, for logs ("valve_current", normalised)
    command: ClassVar[tuple[str, str]] = ("command", "actuator control")
    #: what actuator_force is, for logs
    force_doc: ClassVar[str] = "mjData.actuator_force"
    #: its actuators are torque sources and it has a rigid-body model for centralised
    #: baselines (`Controller.needs_model`: computed torque, gravity compensation)
    torque_driven: ClassVar[bool] = False
    #: the MCAP schema name of its 1 kHz joint states
    joint_states_schema: ClassVar[str] = "rimp.JointStates"
    #: titles of channel groups in viewers and plots
    group_titles: ClassVar[Mapping[str, str]] = {}
    #: the channel group shown beside the errors (Rerun) and in the PNG's third row
    plot_group: ClassVar[str] = ""
    #: whether `build` takes `features` (`rimp_arm.plants.lean`): runs then compile only
    #: what they use ([scenario] lean); a plant without it always compiles everything
    supports_lean: ClassVar[bool] = False
    #: the integrator of lean runs: one that gives the model file's trajectories bit for
    #: bit with less work (tests/test_lean.py holds every bundled scenario to it); None:
    #: the file's
    lean_integrator: ClassVar[str | None] = None
    #: event types that release or grip the payload: a run with one needs its free body
    free_payload_events: ClassVar[tuple[str, ...]] = tuple(PAYLOAD_EVENTS)

    @classmethod
    def check(cls, data: Mapping[str, Any], where: str) -> None:
        """Refuse (ScenarioError naming the key) [plant] values the model cannot take."""

    @classmethod
    def check_event(cls, ev: Mapping[str, Any], label: str, data: Mapping[str, Any], where: str):
        """Refuse an event the plant cannot realise (e.g. a supply above the relief valve)."""

    def build(self, **kwargs: Any) -> mujoco.MjModel:
        """The compiled model (cached per process; a copy) for model keywords, e.g.
        payload_mass (kg); ValueError naming a keyword the plant does not take."""
        raise NotImplementedError

    def rigid_model(self, payload_mass: float | None = None) -> mujoco.MjModel:
        """A torque-driven plant's rigid-body model with its payload (kg; default the
        nominal one) a rigid part of the flange, the nominal model of centralised baselines
        (`rimp_arm.dynamics.ArmDynamics`); qpos is the arm's joints only."""
        raise NotImplementedError(f"the {self.name!r} plant has no rigid-body model")

    def features(self, data: Mapping[str, Any], hold: str = "rigid") -> Features:
        """What the model of a run of the validated scenario `data` carries: every feature
        with [scenario] lean = false (or a plant that does not support lean models); else
        the payload's free body, weld and all-pairs contacts only for a run that can
        release or grip its payload (a payload_drop or payload_pickup event, a payload
        that starts released, or the weld hold `hold`), and the plant's lean integrator.

        A run with a free payload compiles every feature: Euler instead of implicitfast
        changes its runs once the payload's weld or contacts act (fingerprints of
        payload_pickup, electric_payload_drop), and MuJoCo's broadphase orders the contacts
        of a free body that explicit pairs would have to reproduce."""
        if not self.supports_lean or not data["scenario"]["lean"]:
            return FULL
        free = (
            hold != "rigid"
            or not data["plant"]["payload_attached"]
            or any(ev["type"] in self.free_payload_events for ev in data["events"])
        )
        if free:  # contacts and the weld on a free body: the file's integrator (below)
            return FULL
        return Features(free_payload=False, contacts="pairs", integrator=self.lean_integrator)

    def load_model(self, plant: Mapping[str, Any], features: Features = FULL) -> mujoco.MjModel:
        """Compile the model for a scenario's validated [plant] table, with `features`."""
        extra = {} if features.full else {"features": features}
        return self.build(payload_mass=plant.get("payload_mass"), **extra)

    def reset(
        self,
        sim: Simulator,
        arm_qpos: np.ndarray,
        values: Mapping[str, np.ndarray],
        payload_at: Sequence[float] | None,
    ) -> None:
        """Every simulation at rest at arm_qpos (rad), held there, with its own values of
        `per_sim_params` (key -> (nsim,) array): payload mass (kg), and the drive's
        parameters (`sim.drive.params`, e.g. a supply pressure in Pa); the compiled values
        where a key is not given."""
        from rimp_arm.sim import PlantParams

        params = None
        if values:
            mass = values.get("payload_mass", np.full(sim.nsim, sim.model.body_mass[sim.payload]))
            drive = {
                p: np.asarray(values[p], float)
                for p in sim.drive.params
                if values.get(p) is not None
            }
            params = PlantParams(np.asarray(mass, float), drive)
        sim.reset(arm_qpos, params, payload_at=payload_at)

    def encoder_angles(self, sim: Simulator) -> np.ndarray:
        """What each joint's encoder turns with, as a joint angle (rad), (nsim, njoint):
        the joint itself here; a plant with an encoder on a compliant drive's rotor reads
        the rotor (divided by its ratio). psi is this times `psi_scale`."""
        return sim.arm_qpos()

    def encoder_rates(self, sim: Simulator) -> np.ndarray:
        """d/dt of `encoder_angles` (rad/s), (nsim, njoint): a tachometer on the encoder."""
        return sim.arm_qvel()

    def sampled(self, sim: Simulator) -> dict[str, np.ndarray]:
        """Plant quantities recorded at every sampling instant beside a law's internals,
        name -> (nsim, njoint) (e.g. each valve's live supply pressure, Pa). None here."""
        return {}

    def nominal(self, plant: Mapping[str, Any]) -> dict[str, list[float]]:
        """The plant's measured quantities that law defaults follow (`Param.nominal`), for a
        scenario's validated [plant] table: e.g. "kp", the inverse velocity gain of model
        (5) per joint. None of them by default."""
        return {}

    def psi_scale(self, model: Any) -> np.ndarray:
        """psi / joint angle per joint (3,): 1 where the encoder is on the joint, the gear
        ratio where it is on a motor shaft (psi, the paper's coordinate, is then the
        motor-shaft angle). References, encoder readings and errors are in psi."""
        return np.ones(len(self.joints))

    def command_scale(self, model: Any) -> np.ndarray | None:
        """ctrl per unit of the laws' normalised command (nu,), or None when ctrl is the
        command itself (the valve currents of the hydraulic arm)."""
        return None

    def channel_arrays(self, act: np.ndarray, actuators: np.ndarray, model: Any) -> dict:
        """Channel name -> (..., njoint) values from act rows (..., na)."""
        adr = np.asarray(model.actuator_actadr)[actuators]
        return {c.name: act[..., adr + c.act_offset] for c in self.channels}


@dataclass(frozen=True)
class PayloadLimits:
    """What a plant's payload may be: mass up to max_ratio x rated (kg), and where a
    released one may start (a box of half height half_height_m on or above the floor, up to
    max_height_m, within max_reach_m of the waist axis)."""

    rated_kg: float
    half_height_m: float
    max_reach_m: float
    max_height_m: float
    max_ratio: float = 3.0
    min_kg: float = 1e-3  # MuJoCo needs a mass; 1 g is "empty"

    def check(self, plant: Mapping[str, Any], where: str) -> None:
        """Refuse (ScenarioError naming the key) a [plant] payload outside these limits."""
        m = plant["payload_mass"]
        hi = self.max_ratio * self.rated_kg
        if m is not None and not self.min_kg <= m <= hi:
            raise ScenarioError(
                f"{where}: [plant].payload_mass: must be a mass in kg in [{self.min_kg:g}, "
                f"{hi:g}] ({self.max_ratio:g} x the rated {self.rated_kg:g} kg), got {m!r}"
            )
        start = plant["payload_start"]
        if start is None:
            return
        reach = math.hypot(start[0], start[1])
        half = self.half_height_m
        if start[2] < half - 1e-9 or reach > self.max_reach_m or start[2] > self.max_height_m:
            raise ScenarioError(
                f"{where}: [plant].payload_start: must rest on or above the floor "
                f"(z >= {half:g} m, the box's half height), at most {self.max_height_m:g} m up "
                f"and within {self.max_reach_m:g} m of the waist axis, got {start!r}"
            )


#: plant name ([scenario] model) -> class; filled by the plant modules as they are imported
PLANTS: dict[str, type[Plant]] = {}
#: older names still accepted (a plant adds its own: "hydraulic" is the default hydraulic arm)
PLANT_ALIASES: dict[str, str] = {}


def register(cls: type[Plant]) -> type[Plant]:
    PLANTS[cls.name] = cls
    return cls


def compile_model(plant: Plant, scn: Mapping[str, Any], hold: str = "rigid") -> mujoco.MjModel:
    """The model of a run of the validated scenario `scn` on `plant`: with the features the
    run uses (`Plant.features`), given to `load_model` only when they are not every feature,
    so a plant's one-argument `load_model(plant_table)` keeps working."""
    features = plant.features(scn, hold)
    if features.full:
        model = plant.load_model(scn["plant"])
    else:
        model = plant.load_model(scn["plant"], features)
    step = scn["scenario"].get("timestep")
    if step and step != model.opt.timestep:  # `[scenario] timestep`; load_model gives a copy
        model.opt.timestep = step
    return model


def get_plant(name: str) -> Plant:
    """The plant of [scenario] model `name` (an alias resolved); the bundled plants are
    registered by importing `rimp_arm.plants`, which is where callers get this from."""
    try:
        return PLANTS[PLANT_ALIASES.get(name, name)]()
    except KeyError:
        raise ValueError(f"unknown model {name!r}; allowed: {', '.join(PLANTS)}") from None
