"""Scenario files (TOML): loading, `--set` overrides and validation.

Every key is declared below with its type and what is allowed; unknown keys are errors.
Errors are `ScenarioError`s whose message names the file, the key and what is allowed.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rimp_arm.config.laws import is_file_law, resolve_law
from rimp_arm.controllers import REGISTRY, validate_params
from rimp_arm.errors import ScenarioError
from rimp_arm.model import DEFAULT_VARIANT, physics_timestep
from rimp_arm.plants import PLANT_ALIASES, PLANTS
from rimp_arm.reference import REFERENCE_TYPES

_PACKAGE = Path(__file__).resolve().parent.parent  # rimp_arm/
SCENARIOS_DIR = _PACKAGE / "scenarios"
if not SCENARIOS_DIR.is_dir():  # source tree (editable install)
    SCENARIOS_DIR = _PACKAGE.parent / "scenarios"


#: an override value that removes the key
DELETE = object()

#: the longest run a scenario may ask for (s, about 28 h); the engine computes the reference
#: a window at a time, and keeps the samples (at most runner.MAX_SAMPLES of them)
MAX_DURATION_S = 1e5
#: the physics steps a scenario may declare (s): finer than 1 ms to judge a result's
#: sensitivity to the step; up to 2 ms (the servo-valve plugin was validated at 1 ms)
MIN_TIMESTEP_S, MAX_TIMESTEP_S = 1e-5, 2e-3
#: a run needs this many sampling instants, overall and after [metrics].settle, for its
#: fractions ("within 1 LSB") to mean something
MIN_SAMPLES = 4
#: Cartesian coordinates and lengths in a scenario stay within this (m): the arm reaches 1.9
MAX_COORD_M = 10.0
MAX_SPEED_M_S = 5.0  # peak tool speed; the arm's paths need < 1 m/s
MAX_JOINT_RAD = 10.0


@dataclass(frozen=True)
class Key:
    check: Callable[[Any], bool]
    allowed: str
    default: Any = None
    required: bool = False
    doc: str = ""


def _finite(v: Any) -> bool:
    """A finite real number (a 5000-digit integer is not: it overflows a float)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def _num(lo: float | None = None, hi: float | None = None, strict_lo: bool = True):
    def check(v: Any) -> bool:
        if not _finite(v):
            return False
        if lo is not None and (v <= lo if strict_lo else v < lo):
            return False
        return hi is None or v <= hi

    return check


def _int(lo: int, hi: int):
    return lambda v: isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def _vec(n: int, bound: float = MAX_COORD_M):
    within = _num(-bound, bound, strict_lo=False)
    return lambda v: isinstance(v, list) and len(v) == n and all(within(x) for x in v)


def _nonzero_vec(v: Any) -> bool:
    return _vec(3)(v) and math.sqrt(sum(float(x) ** 2 for x in v)) > 1e-9


def _points(v: Any) -> bool:
    # one length for all; that it is the arm's joint count is checked once the model is known
    return (
        isinstance(v, list)
        and 2 <= len(v) <= 10_000
        and isinstance(v[0], list)
        and 1 <= len(v[0]) <= 64
        and all(isinstance(p, list) and _vec(len(v[0]), MAX_JOINT_RAD)(p) for p in v)
    )


def _times(v: Any) -> bool:
    within = _num(0.0, MAX_DURATION_S, strict_lo=False)
    return isinstance(v, list) and 2 <= len(v) <= 10_000 and all(within(x) for x in v)


def _choice(*options: str):
    return lambda v: isinstance(v, str) and v in options


def _member(registry) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, str) and v in registry


def _str(v: Any) -> bool:
    return isinstance(v, str) and v != ""


def _model_key() -> Key:
    """[scenario].model: a registered plant (a plant registered later is one too)."""
    return Key(
        lambda v: isinstance(v, str) and (v in PLANTS or v in PLANT_ALIASES),
        " | ".join(f'"{n}"' for n in PLANTS)
        + "".join(f' (alias "{a}" = "{n}")' for a, n in PLANT_ALIASES.items()),
        DEFAULT_VARIANT,
    )


SCHEMA: dict[str, dict[str, Key]] = {
    "scenario": {
        "name": Key(_str, "a non-empty string", required=True),
        "description": Key(lambda v: isinstance(v, str), "a string", ""),
        "duration": Key(
            _num(0.0, MAX_DURATION_S),
            f"a number of seconds in (0, {MAX_DURATION_S:g}]",
            required=True,
        ),
        "model": _model_key(),
        # the only random choice of a run: the excitation of `rimp-arm identify`
        "seed": Key(_int(0, 2**63 - 1), "an integer >= 0", 0),
        "nsim": Key(_int(1, 100_000), "an integer in 1..100000", 1),
        # MuJoCo's step (and the servo-valve plugin's, whose sub-steps shrink with it): a
        # declared numerical choice, so a verdict's sensitivity to it can be judged
        "timestep": Key(
            _num(MIN_TIMESTEP_S, MAX_TIMESTEP_S, strict_lo=False),
            f"a physics step in s in [{MIN_TIMESTEP_S:g}, {MAX_TIMESTEP_S:g}] that divides "
            "the sampling period and the event times (default: the model's own, 1 ms)",
            None,
        ),
        # a model compiled for the run (rimp_arm.plants.lean): the same trajectories
        "lean": Key(
            lambda v: isinstance(v, bool),
            "true (compile only the features the run uses: the same run, cheaper) or false "
            "(every feature, to check that)",
            True,
        ),
    },
    "plant": {
        # the keys of every arm; a plant adds its own (Plant.keys: the hydraulic arms' supply
        # pressure and actuator sizing), and checks the model's own ranges (Plant.check)
        "payload_mass": Key(
            _num(0.0),
            "a mass in kg > 0 (no payload: 0.001, the 1 g an empty gripper is modelled "
            "with; MuJoCo needs a mass)",
            None,
        ),
        "encoder_bits": Key(_int(4, 24), "an integer in 4..24 (bits per revolution)", 12),
        # where the joint's zero falls between two counts: a real encoder's is arbitrary, and
        # which sampling instants lie within 1 LSB depends on it
        "encoder_offset": Key(
            lambda v: _finite(v) and 0.0 <= v < 1.0,
            "the encoder's phase in counts in [0, 1): the reading is (round(q/LSB + offset) - "
            "offset) LSB (default 0: the joint's zero on a count)",
            0.0,
        ),
        "payload_attached": Key(lambda v: isinstance(v, bool), "true or false", True),
        "payload_start": Key(
            _vec(3),
            "[x, y, z] (m, each within +-10) where the released payload starts "
            "(payload_attached = false only)",
            None,
        ),
    },
    "reference": {
        "type": Key(
            _member(REFERENCE_TYPES),
            " | ".join(f'"{t}"' for t in REFERENCE_TYPES),
            required=True,
        ),
        "case": Key(_choice("A", "B"), '"A" (known in advance) or "B" (given online)', "A"),
        "preview": Key(_int(0, 100), "an integer in 0..100 (samples)", None),
        # joint_spline
        "times": Key(
            _times, "a list of 2..10000 times (s), starting at 0, increasing, <= 1e5", None
        ),
        "waypoints": Key(
            _points,
            "a list of joint positions [waist, shoulder, elbow] (rad, each within +-10; the "
            "arm's joints in model order), one per time",
            None,
        ),
        # cartesian_line
        "start": Key(_vec(3), "[x, y, z] in m, each within +-10", None),
        "end": Key(_vec(3), "[x, y, z] in m, each within +-10", None),
        "legs": Key(_int(1, 1000), "an integer >= 1 (2 = there and back)", 1),
        # cartesian_circle
        "center": Key(_vec(3), "[x, y, z] in m, each within +-10", None),
        "radius": Key(_num(0.0, MAX_COORD_M), "a radius in m in (0, 10]", None),
        "normal": Key(_nonzero_vec, "[nx, ny, nz], not zero", [0.0, 0.0, 1.0]),
        "turns": Key(_num(0.0, 1000.0), "a number of turns in (0, 1000]", 1.0),
        # both Cartesian paths
        "speed": Key(_num(0.0, MAX_SPEED_M_S), "a peak tool speed in m/s in (0, 5]", None),
    },
    "controller": {
        "name": Key(
            lambda v: isinstance(v, str) and (v in REGISTRY or is_file_law(v)),
            " | ".join(f'"{n}"' for n in REGISTRY) + ', or a law of your own: "PATH.py" or '
            '"PATH.py:ClassName", or a learned law: "learned:NAME" or "learned:PATH.json"',
            required=True,
        ),
        "period": Key(
            _num(0.0, 10.0), "a sampling period in s in (0, 10] (a multiple of the timestep)", None
        ),
    },
    "metrics": {
        "settle": Key(
            _num(0.0, strict_lo=False),
            "a time in s >= 0 excluded from the 'after transient' figures",
            1.0,
        ),
        "window": Key(
            _num(0.0, MAX_DURATION_S), "the length in s of the before/after windows of events", 2.0
        ),
    },
}

#: keys of every event; an event type adds its own (rimp_arm.plants.EventType.keys)
EVENT_KEYS: dict[str, Key] = {
    "t": Key(
        _num(0.0, strict_lo=False), "a time in s >= 0, a multiple of the timestep", required=True
    ),
    "type": Key(_str, "an event type of the model", required=True),
}


@dataclass
class Scenario:
    """A validated scenario: `data` holds every table with defaults filled in."""

    path: str
    text: str
    data: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, section: str) -> Any:
        return self.data[section]

    @property
    def name(self) -> str:
        return self.data["scenario"]["name"]


def bundled() -> dict[str, Path]:
    """Bundled scenario names -> files."""
    return {p.stem: p for p in sorted(SCENARIOS_DIR.glob("*.toml"))}


def resolve(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if path.is_dir():
            raise ScenarioError(f"{name_or_path}: is a directory, not a scenario file (.toml)")
        if path.exists() and not path.is_file():
            raise ScenarioError(f"{name_or_path}: not a regular file; a scenario is a .toml file")
        if not path.exists():
            raise ScenarioError(f"{name_or_path}: no such scenario file")
        return path
    found = bundled().get(name_or_path)
    if found is None:
        names = ", ".join(bundled()) or "(none)"
        raise ScenarioError(f"{name_or_path}: no bundled scenario of that name; bundled: {names}")
    return found


def parse_value(text: str, key: str = "") -> Any:
    """A --set value as TOML (numbers, booleans, lists, quoted strings); a bare word (letters,
    digits, _ . -, starting with a letter) is a string; anything else that is not TOML is an
    error, so that a typo in a number or a list is not silently taken for a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except ValueError as exc:  # TOMLDecodeError, or an integer beyond Python's digit limit
        if not isinstance(exc, tomllib.TOMLDecodeError):
            raise ScenarioError(
                f"--set {key}: {exc}; allowed: a number of at most 4300 digits"
            ) from None
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.\-]*", text):
            return text
        raise ScenarioError(
            f"--set {key}={text}: not a TOML value; allowed: a number, true or false, a list "
            '[a, b, c], a "quoted string" or a bare word'
        ) from None


def apply_overrides(raw: dict[str, Any], overrides: Mapping[str, Any], where: str) -> None:
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if parts[0] == "events" and len(parts) == 3 and all(parts):
            _override_event(raw, parts[1], parts[2], value, where, dotted)
            continue
        if len(parts) != 2 or not all(parts):
            raise ScenarioError(
                f"{where}: --set {dotted}: use section.key=value or events.N.key=value"
            )
        section, key = parts
        table = raw.setdefault(section, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{where}: --set {dotted}: [{section}] is not a table")
        if value is DELETE:
            table.pop(key, None)
        else:
            table[key] = value


def _override_event(
    raw: dict[str, Any], index: str, key: str, value: Any, where: str, dotted: str
) -> None:
    events = raw.get("events", [])
    n = len(events) if isinstance(events, list) else 0
    if not index.isdigit() or int(index) >= n:
        have = f"indices 0..{n - 1}" if n else "no events"
        raise ScenarioError(
            f"{where}: --set {dotted}: N must be the index of an [[events]] table in the "
            f"file (0 = the first); the scenario has {have}"
        )
    if value is DELETE:
        events[int(index)].pop(key, None)
    else:
        events[int(index)][key] = value


def load(
    name_or_path: str, overrides: Mapping[str, Any] | None = None, timestep: float | None = None
) -> Scenario:
    """Load, override (`{"section.key": value}`) and validate a scenario. timestep: the
    physics step (s) times must be multiples of; None: the scenario's model's own."""
    path = resolve(name_or_path)
    text = read_text(path)
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer beyond Python's digit limit
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    overrides = overrides or {}
    apply_overrides(raw, overrides, str(path))
    try:
        return validate(raw, str(path), text, timestep)
    except ScenarioError as exc:
        raise _blame_override(exc, str(path), overrides) from None


def scenario_timestep(name_or_path: str, overrides: Mapping[str, Any] | None = None) -> float:
    """The physics step (s) a scenario runs at, read without validating the rest (as
    `model_name`): `scenario.timestep` (an override first), else its model's own. What
    drawn event times are rounded to."""
    given = (overrides or {}).get("scenario.timestep")
    if given is None:
        try:
            text = read_text(resolve(name_or_path))
            given = tomllib.loads(text).get("scenario", {}).get("timestep")
        except (ScenarioError, ValueError, OSError, AttributeError):
            given = None
    if isinstance(given, int | float) and not isinstance(given, bool) and given > 0:
        return float(given)
    return physics_timestep(model_name(name_or_path, overrides))


def model_name(name_or_path: str, overrides: Mapping[str, Any] | None = None) -> str:
    """The scenario's [scenario].model (an override first, an alias resolved), read without
    validating the rest: what the physics step of its times depends on. A file that cannot
    be read gives the default model; `load` then reports what is wrong with it."""
    given = (overrides or {}).get("scenario.model")
    if given is None:
        try:
            given = tomllib.loads(read_text(resolve(name_or_path))).get("scenario", {}).get("model")
        except (ScenarioError, ValueError, OSError, AttributeError):
            given = None
    given = given if isinstance(given, str) else SCHEMA["scenario"]["model"].default
    return (
        PLANT_ALIASES.get(given, given)
        if given in PLANTS or given in PLANT_ALIASES
        else (SCHEMA["scenario"]["model"].default)
    )


def read_text(path: Path) -> str:
    """A scenario file's text: UTF-8, a byte-order mark allowed; anything else is an error."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    if len(data) > 10_000_000:
        raise ScenarioError(f"{path}: {len(data)} bytes; a scenario file is at most 10 MB")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); save it as UTF-8"
        ) from None


def _blame_override(exc: ScenarioError, where: str, overrides: Mapping[str, Any]) -> ScenarioError:
    """Name the --set value, not the file, when that is where the bad value came from."""
    msg = str(exc)
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if len(parts) == 2:
            label = f"[{parts[0]}].{parts[1]}"
        elif len(parts) == 3:
            label = f"events.{parts[1]}.{parts[2]}"
        else:
            continue
        if msg.startswith(f"{where}: {label}") and value is not DELETE:
            shown = value if isinstance(value, str) else _shown(value)
            return ScenarioError(f"--set {dotted}={shown} (over {where}): {msg[len(where) + 2 :]}")
    return exc


def _shown(value: Any) -> str:
    """repr for messages, short; a huge integer has no repr beyond 4300 digits."""
    try:
        text = repr(value)
    except ValueError:
        return "a number of more than 4300 digits"
    return text if len(text) <= 80 else text[:77] + "..."


def _err(where: str, key: str, allowed: str, value: Any = None, got: bool = True) -> ScenarioError:
    tail = f", got {_shown(value)}" if got else ""
    return ScenarioError(f"{where}: {key}: must be {allowed}{tail}")


def plant_keys(model: str) -> dict[str, Key]:
    """The [plant] keys of `model`: those of every arm and the plant's own (`Plant.keys`)."""
    own = {k: Key(spec.check, spec.allowed, None) for k, spec in PLANTS[model].keys.items()}
    return {**SCHEMA["plant"], **own}


def _other_plants_key(where: str, key: str, model: str) -> None:
    """Refuse a [plant] key that belongs to other arms only, naming them."""
    owners = [name for name, p in PLANTS.items() if key in p.keys]
    if owners:
        what = PLANTS[owners[0]].keys[key].allowed
        raise ScenarioError(
            f"{where}: [plant].{key}: the {model} arm has no such parameter ({what}, a key of "
            + ", ".join(f'model = "{o}"' for o in owners)
            + "); allowed: leave it out"
        )


def validate(
    raw: dict[str, Any], where: str, text: str = "", timestep: float | None = None
) -> Scenario:
    """The scenario file's tables checked in order (each refusal a ScenarioError naming
    the key and what is allowed), defaults filled in."""
    raw = copy.deepcopy(raw)
    SCHEMA["scenario"]["model"] = _model_key()  # the plants registered by now
    data = _tables(raw, where)
    _check_payload_start(data["plant"], where)
    _check_window(data, raw, where)
    _check_reference(data, raw, where)
    if timestep is None:
        timestep = data["scenario"]["timestep"] or physics_timestep(data["scenario"]["model"])
    data["scenario"]["timestep"] = float(timestep)
    _check_controller(data, where, timestep)
    PLANTS[data["scenario"]["model"]].check(data, where)
    # the file's order: events.N is the same event in --set, in a batch whose simulations
    # move it, in the metrics and in sweep columns, whatever the times (the schedule sorts)
    data["events"] = _events(raw.get("events", []), data, where, timestep)
    return Scenario(path=where, text=text, data=data)


def _tables(raw: dict[str, Any], where: str) -> dict[str, Any]:
    """Every table of SCHEMA: known keys, checked values, defaults; [plant] with the keys
    of the selected arm (and every arm's keys present, None where not given)."""
    for section in raw:
        if section not in [*SCHEMA, "events"]:
            raise ScenarioError(
                f"{where}: [{section}]: unknown table; allowed: "
                + ", ".join(f"[{s}]" for s in SCHEMA)
                + ", [[events]]"
            )
    data: dict[str, Any] = {}
    for section, keys in SCHEMA.items():
        table = raw.get(section, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{where}: [{section}] must be a table")
        if section == "plant":
            model = data["scenario"]["model"]
            data["scenario"]["model"] = PLANT_ALIASES.get(model, model)
            keys = plant_keys(data["scenario"]["model"])
        data[section] = _table(section, table, keys, data, where)
    for other in PLANTS.values():  # every arm's keys present: readers need not ask which
        for key in other.keys:
            data["plant"].setdefault(key, None)
    return data


def _table(
    section: str, table: dict[str, Any], keys: Mapping[str, Key], data: dict, where: str
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        spec = keys.get(key)
        if spec is None:
            if section == "controller":
                out[key] = value  # a law parameter, checked against the law later
                continue
            if section == "plant":
                _other_plants_key(where, key, data["scenario"]["model"])
            raise ScenarioError(
                f"{where}: [{section}].{key}: unknown key; allowed: {', '.join(keys)}"
            )
        if not spec.check(value):
            raise _err(where, f"[{section}].{key}", spec.allowed, value)
        out[key] = value
    for key, spec in keys.items():
        if key not in out:
            if spec.required:
                raise _err(where, f"[{section}].{key}", spec.allowed, got=False)
            out[key] = spec.default
    return out


def _check_window(data: dict[str, Any], raw: dict[str, Any], where: str) -> None:
    """A window longer than the run covers the run: it is the run's length, and the
    metrics' window_s says so (it read the value given, which no window had)."""
    duration = data["scenario"]["duration"]
    data["metrics"]["window"] = min(data["metrics"]["window"], duration)


def _check_payload_start(plant: Mapping[str, Any], where: str) -> None:
    if not plant["payload_attached"] and plant["payload_start"] is None:
        raise ScenarioError(
            f"{where}: [plant].payload_start: required when "
            "payload_attached = false; must be [x, y, z] in m"
        )
    if plant["payload_attached"] and plant["payload_start"] is not None:
        raise ScenarioError(f"{where}: [plant].payload_start: only with payload_attached = false")


def _check_reference(data: dict[str, Any], raw: dict[str, Any], where: str) -> None:
    ref = data["reference"]
    rtype = REFERENCE_TYPES[ref["type"]]
    for key in rtype.required:
        if ref[key] is None:
            raise ScenarioError(
                f'{where}: [reference].{key}: required for type = "{ref["type"]}"; must be '
                f"{SCHEMA['reference'][key].allowed}"
            )
    used = {*rtype.required, *rtype.optional, "type", "case", "preview"}
    for key in set(raw.get("reference", {})) - used:
        raise ScenarioError(
            f'{where}: [reference].{key}: not a key of type = "{ref["type"]}"; allowed: '
            + ", ".join(sorted(used))
        )
    if ref["type"] != "joint_spline":
        return
    t = ref["times"]
    if t[0] != 0 or any(b <= a for a, b in zip(t, t[1:], strict=False)):
        raise _err(where, "[reference].times", SCHEMA["reference"]["times"].allowed, t)
    if len(ref["waypoints"]) != len(t):
        raise ScenarioError(
            f"{where}: [reference].waypoints: must have one point per time "
            f"({len(t)}), got {len(ref['waypoints'])}"
        )
    joints = PLANTS[data["scenario"]["model"]].joints
    if len(ref["waypoints"][0]) != len(joints):
        raise ScenarioError(
            f"{where}: [reference].waypoints: each point must be [{', '.join(joints)}] "
            f"(rad, the {data['scenario']['model']} arm's joints), got "
            f"{_shown(ref['waypoints'][0])}"
        )


def _check_controller(data: dict[str, Any], where: str, timestep: float) -> None:
    """The law's parameters, its plant and period, its preview, and enough samples."""
    ctrl, ref, model = data["controller"], data["reference"], data["scenario"]["model"]
    cls = resolve_law(ctrl["name"], f"{where}: [controller].name")
    law_params = {k: v for k, v in ctrl.items() if k not in SCHEMA["controller"]}
    problems = validate_params(cls, law_params, njoint=len(PLANTS[model].joints))
    if problems:
        raise ScenarioError(f"{where}: [controller].{problems[0]}")
    if cls.needs_model and not PLANTS[model].torque_driven:
        allowed = ", ".join(f'"{n}"' for n, p in PLANTS.items() if p.torque_driven)
        raise ScenarioError(
            f"{where}: [controller].name: {ctrl['name']} is a centralised baseline that needs "
            f"a torque-driven arm with a rigid-body model; model = {model!r} is not one; "
            f"allowed: model = {allowed}"
        )
    if ctrl["period"] is None:
        ctrl["period"] = cls.default_period
    _check_multiple(where, "[controller].period", ctrl["period"], timestep)
    from rimp_arm.controllers.learned import LearnedLaw

    if issubclass(cls, LearnedLaw):  # a learned law runs on its arm at its period only
        if cls.model != model:
            raise ScenarioError(
                f"{where}: [controller].name: {ctrl['name']} was trained on the {cls.model} "
                f"arm; this scenario's model is {model!r}; allowed: a scenario of model = "
                f"{cls.model!r}"
            )
        trained = cls.train_period
        if abs(ctrl["period"] - trained) > 1e-12:
            raise ScenarioError(
                f"{where}: [controller].period: {ctrl['name']} was trained at {trained!r} s "
                f"(its weights are per interval); got {ctrl['period']!r}; allowed: {trained!r}"
            )
    if ref["case"] == "B":
        preview = ref["preview"] if ref["preview"] is not None else 0
        if cls.preview > preview:
            raise ScenarioError(
                f"{where}: [reference].preview: {ctrl['name']} needs {cls.preview} preview "
                f"sample(s) of r in case B, the scenario gives {preview}; allowed: >= "
                f"{cls.preview}"
            )
    elif ref["preview"] is not None:
        raise ScenarioError(
            f'{where}: [reference].preview: only for case = "B" (in case A the whole path is known)'
        )
    duration = data["scenario"]["duration"]
    _check_multiple(where, "[scenario].duration", duration, timestep)
    nsample = duration / ctrl["period"]
    if nsample < MIN_SAMPLES - 1e-9:
        raise ScenarioError(
            f"{where}: [controller].period: {ctrl['period']!r} s gives {int(nsample)} sampling "
            f"instant(s) in [scenario].duration = {duration!r} s; allowed: "
            f"a period <= duration / {MIN_SAMPLES} (at least {MIN_SAMPLES} samples)"
        )


def _events(events: Any, data: dict[str, Any], where: str, timestep: float) -> list[dict]:
    """The [[events]] tables: a type of the plant, its keys, a time within the run."""
    if not isinstance(events, list):
        raise ScenarioError(f"{where}: events: must be an array of tables [[events]]")
    plant = PLANTS[data["scenario"]["model"]]
    out = []
    for i, ev in enumerate(events):
        label = f"events.{i}"
        if not isinstance(ev, dict):
            raise ScenarioError(f"{where}: {label}: must be a table [[events]]")
        _event_keys(ev, label, plant, data["scenario"]["model"], where)
        if ev["t"] > data["scenario"]["duration"]:
            raise ScenarioError(
                f"{where}: {label}.t: must be <= [scenario].duration "
                f"({data['scenario']['duration']}), got {ev['t']!r}"
            )
        _check_multiple(where, f"{label}.t", ev["t"], timestep, allow_zero=True)
        plant.check_event(ev, label, data, where)
        out.append(dict(ev))  # t, type and the event type's own keys
    return out


def _event_keys(ev: dict[str, Any], label: str, plant: Any, model: str, where: str) -> None:
    kind = ev.get("type")
    if kind is not None and (not isinstance(kind, str) or kind not in plant.events):
        types = " | ".join(f'"{t}"' for t in plant.events)
        raise _err(where, f"{label}.type", f"{types} (model {model})", kind)
    extra = plant.events[kind].keys if kind is not None else {}
    for key, value in ev.items():
        spec = EVENT_KEYS.get(key) or extra.get(key)
        if spec is None:
            allowed = ", ".join([*EVENT_KEYS, *extra])
            what = f' of type = "{kind}"' if kind is not None else ""
            raise ScenarioError(f"{where}: {label}.{key}: unknown key{what}; allowed: {allowed}")
        if not spec.check(value):
            raise _err(where, f"{label}.{key}", spec.allowed, value)
    for key, spec in {**EVENT_KEYS, **extra}.items():
        if spec.required and key not in ev:
            raise _err(where, f"{label}.{key}", spec.allowed, got=False)


def _check_multiple(
    where: str, key: str, value: float, timestep: float, allow_zero: bool = False
) -> None:
    n = value / timestep
    if (n < 1 and not (allow_zero and value == 0)) or abs(n - round(n)) > 1e-6:
        raise ScenarioError(
            f"{where}: {key}: must be a whole multiple of the physics timestep "
            f"{timestep} s, got {value!r}"
        )
