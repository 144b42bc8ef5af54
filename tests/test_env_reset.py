"""Per-episode plant parameters: reset(options=...) on the compiled model equals an
environment built (compiled) with those parameters, bit for bit; randomize= draws them from
the seeded generator; bad keys and values are refused with the key and the allowed range."""

import numpy as np
import pytest

import rimp_arm.plants.electric.model as electric_model
import rimp_arm.plants.hydraulic.model as hydraulic_model
from rimp_arm.env import Environment, GymEnv
from rimp_arm.errors import ScenarioError


def _compiles() -> int:
    """Models compiled so far in this process (every plant's compile cache)."""
    return sum(m._compiled.cache_info().misses for m in (hydraulic_model, electric_model))


def _trajectory(env, options=None, steps=60, seed=0):
    """Encoder readings and the whole batch state (every MuJoCo state field, the valves'
    plugin state among them) after each step of random actions."""
    rng = np.random.default_rng(seed)
    ts = env.reset(options=options)
    enc, state = [ts.observation["encoder"].copy()], [env.sim.batch.state.copy()]
    while not ts.last() and len(enc) <= steps:
        ts = env.step(rng.uniform(-0.2, 0.2, 3))
        enc.append(ts.observation["encoder"].copy())
        state.append(env.sim.batch.state.copy())
    return np.array(enc), np.array(state)


CASES = [
    # a payload that drops mid-episode; a supply that drops; pick-ups of a part
    ("payload_drop", "plant.payload_mass", 55.0, {"overrides": {"events.0.t": 1.0}}),
    ("pressure_drop", "plant.supply_pressure", 11e6, {"overrides": {"events.0.t": 1.0}}),
    ("payload_pickup", "plant.payload_mass", 30.0, {"scenario__duration": 3.0}),
    ("electric_payload_drop", "plant.payload_mass", 6.5, {"overrides": {"events.0.t": 0.05}}),
]


@pytest.mark.parametrize(("scenario", "key", "value", "extra"), CASES)
def test_reset_with_options_equals_an_env_compiled_with_them(scenario, key, value, extra):
    """Bit for bit, every step: an episode reset with {key: value} on the scenario's
    compiled model has the encoder readings and the batch state of an environment whose
    model was compiled with that value (the event included)."""
    kw = {"scenario__duration": 2.0, **extra}
    if scenario.startswith("electric"):
        kw["scenario__duration"] = 0.1  # 1 ms steps
    base = Environment(scenario, **kw)
    fresh = Environment(scenario, **{key.replace(".", "__"): value}, **kw)
    base.reset()  # the scenario's model, compiled once (or found compiled)
    misses = _compiles()
    enc, state = _trajectory(base, {key: value})
    assert _compiles() == misses  # nothing compiled for the reset
    fresh.reset()
    assert _compiles() == misses + 1  # control: this one compiles
    want_enc, want_state = _trajectory(fresh)
    assert len(enc) > 30
    np.testing.assert_array_equal(enc, want_enc)
    np.testing.assert_array_equal(state, want_state)
    name = key.removeprefix("plant.")
    unit = {"payload_mass": "payload_mass_kg", "supply_pressure": "supply_pressure_pa"}[name]
    assert base.plant_values[unit] == value == fresh.plant_values[unit]
    # control: the scenario's own value gives another trajectory, and a reset without
    # options after one with them is the scenario's again
    own_enc, own_state = _trajectory(base)
    assert not np.array_equal(own_state, state)
    np.testing.assert_array_equal(_trajectory(base)[1], own_state)


def test_randomize_draws_per_episode_from_the_seed():
    """Each reset draws the payload and the supply uniformly in the ranges from the
    generator reset(seed) seeds: the same seed, the same draws; another, others; an option
    overrides its key for that reset only."""
    ranges = {"plant.payload_mass": (10.0, 60.0), "plant.supply_pressure": (12e6, 16e6)}
    env = GymEnv("painting_line", scenario__duration=0.2, randomize=ranges)
    _, first = env.reset(seed=7)
    draws = [first] + [env.reset()[1] for _ in range(5)]
    rng = np.random.default_rng(7)  # gymnasium's seeding: np.random.Generator(PCG64(seed))
    for info in draws:
        assert info["payload_mass_kg"] == pytest.approx(rng.uniform(10.0, 60.0), rel=1e-15)
        assert info["supply_pressure_pa"] == pytest.approx(rng.uniform(12e6, 16e6), rel=1e-15)
    masses = [d["payload_mass_kg"] for d in draws]
    assert len(set(masses)) == len(masses) and all(10 <= m <= 60 for m in masses)
    assert env.reset(seed=7)[1] == first
    assert env.reset(seed=8)[1] != first  # control: another seed, other draws
    _, info = env.reset(seed=7, options={"plant.payload_mass": 33.0})
    assert info["payload_mass_kg"] == 33.0
    assert info["supply_pressure_pa"] == first["supply_pressure_pa"]  # the same draw


def test_randomized_episode_equals_that_payload_compiled():
    """A randomized episode runs the payload it reports. For most masses the inertia
    scaled on the compiled model (m I0 / m0) and the compiled one (m (a^2 + b^2) / 12)
    differ in their last bit: the encoder readings are equal, the state to 1e-9 (SI
    units, relative above 1) over 6 s with a drop (4e-11 measured)."""
    kw = {"scenario__duration": 6.0, "overrides": {"events.0.t": 0.5}}
    ranges = {"plant.payload_mass": (10.0, 60.0)}
    env = Environment("payload_drop", randomize=ranges, seed=1, **kw)
    enc, state = _trajectory(env, steps=200)
    mass = env.plant_values["payload_mass_kg"]
    assert 10.0 <= mass <= 60.0 and mass != 40.0
    fresh = Environment("payload_drop", plant__payload_mass=mass, **kw)
    want_enc, want_state = _trajectory(fresh, steps=200)
    assert len(enc) == 121
    np.testing.assert_array_equal(enc, want_enc)
    np.testing.assert_allclose(state, want_state, rtol=1e-9, atol=1e-9)
    # control: 1 g more is well outside that tolerance
    heavier = Environment("payload_drop", plant__payload_mass=mass + 1e-3, **kw)
    other = _trajectory(heavier, steps=200)[1]
    assert np.max(np.abs(other - want_state) / np.maximum(1.0, np.abs(want_state))) > 1e-6


@pytest.mark.parametrize(
    ("scenario", "options", "message"),
    [
        ("painting_line", {"plant.payload": 10.0}, r"'plant.payload': not a per-episode plant "
         r"parameter; allowed: plant.payload_mass, plant.supply_pressure"),
        ("painting_line", {"payload_mass": 10.0}, r"allowed: plant.payload_mass"),
        ("electric_painting_line", {"plant.supply_pressure": 10e6},
         r"the electric arm has no hydraulic supply\); allowed: plant.payload_mass$"),
        ("painting_line", {"plant.payload_mass": 500.0},
         r"\[plant\].payload_mass: must be a mass in kg in \[0.001, 120\]"),
        ("painting_line", {"plant.payload_mass": 0.0}, r"in \[0.001, 120\].*got 0.0"),
        ("painting_line", {"plant.payload_mass": "heavy"}, r"plant.payload_mass: must be a "
         r"finite number, got 'heavy'"),
        ("painting_line", {"plant.payload_mass": float("nan")}, r"must be a finite number"),
        ("painting_line", {"plant.payload_mass": True}, r"must be a finite number, got True"),
        ("painting_line", {"plant.supply_pressure": 3e7},
         r"reset: \[plant\].supply_pressure: must be a pressure in Pa in \[1e6, 1.61e\+07\]"),
        ("painting_line", [("plant.payload_mass", 1.0)], r"must be a dict"),
        ("painting_line", {"plant.payload_mass": 110.0, "plant.supply_pressure": 1e6},
         r"plant.payload_mass=110, plant.supply_pressure=1e\+06: the arm cannot be held at its "
         r"start pose: valve 'shoulder'"),
    ],
)  # fmt: skip
def test_bad_reset_options_are_named(scenario, options, message):
    env = Environment(scenario, scenario__duration=0.5)
    with pytest.raises(ScenarioError, match=message):
        env.reset(options=options)
    env.reset(options={"plant.payload_mass": 2.0})  # control: a good value is taken


def test_numpy_numbers_are_options_too():
    env = Environment("painting_line", scenario__duration=0.5)
    env.reset(options={"plant.payload_mass": np.float32(25.0)})
    assert env.plant_values["payload_mass_kg"] == 25.0
    env.reset(options={"plant.payload_mass": np.array(26)})
    assert env.plant_values["payload_mass_kg"] == 26.0


@pytest.mark.parametrize(
    ("ranges", "message"),
    [
        ({"plant.payload_mass": (60.0, 10.0)}, r"lo <= hi"),
        ({"plant.payload_mass": 10.0}, r"must be a pair \(lo, hi\)"),
        ({"plant.payload_mass": (10.0, 500.0)}, r"randomize: \[plant\].payload_mass: must be"),
        ({"plant.encoder_bits": (10, 12)}, r"'plant.encoder_bits': not a per-episode"),
        # each end holdable alone, not the heaviest payload on the lowest supply
        ({"plant.payload_mass": (10.0, 110.0), "plant.supply_pressure": (1e6, 14e6)},
         r"randomize: plant.payload_mass=110, plant.supply_pressure=1e\+06: the arm cannot"),
    ],
)  # fmt: skip
def test_bad_randomize_ranges_are_named(ranges, message):
    with pytest.raises(ScenarioError, match=message):
        Environment("painting_line", scenario__duration=0.5, randomize=ranges)
    Environment("painting_line", randomize={"plant.payload_mass": (10.0, 60.0)})  # control
