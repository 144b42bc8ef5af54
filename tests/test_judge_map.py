"""The boundary map's hypothesis as declarations (`scenarios/claims/map.toml`) and the
`nominal` key they need: the bands of sizings the claims draw lie where the file says
(at or above / below the sampling Nyquist frequency, by the model's own analytic modes),
and a nominal condition set inside a band is the run made by hand there."""

import textwrap

import numpy as np
import pytest

from rimp_arm.errors import ScenarioError
from rimp_arm.studies.boundary import RESOLVED_OMEGA_H, _modes
from rimp_arm.studies.claims.declare import parse_claims, resolve_claims


def _bands():
    above, below = (c for c in parse_claims(resolve_claims("map")) if not c.variant_of)
    return above, below


def _bounds(claim, key):
    (f,) = [f for f in claim.family.factors if f.key == key]
    return f.lo, f.hi


def test_the_bands_lie_where_the_file_says():
    above, below = _bands()
    f_n = 0.5 / above.overrides["controller.period"]
    assert below.overrides["controller.period"] == above.overrides["controller.period"]
    s_lo, s_hi = _bounds(above, "plant.actuator_scale")
    kg_lo, kg_hi = _bounds(above, "plant.payload_mass")
    grid = _modes(list(np.linspace(s_lo, s_hi, 4)), [kg_lo, kg_hi])
    # every sizing x payload of the "above" family: lowest mode >= f_N, resolved by the step
    for low, high, h in grid.values():
        assert low >= f_n, (low, f_n)
        assert 2 * np.pi * high * h <= RESOLVED_OMEGA_H
    # the "below" family (40 kg fixed): lowest mode < f_N over the whole band; its control
    # (the same sizings empty) above f_N
    b_lo, b_hi = _bounds(below, "plant.actuator_scale")
    kg = below.overrides["plant.payload_mass"]
    empty = below.control.overrides["plant.payload_mass"]
    grid = _modes(list(np.linspace(b_lo, b_hi, 3)), [kg, empty])
    for (s, m), (low, _, _) in grid.items():
        assert (low < f_n) if m == kg else (low >= f_n), (s, m, low)
    # the nominal condition of the "below" claim is inside its band
    assert b_lo <= below.nominal["plant.actuator_scale"] <= b_hi


def test_the_nominal_key_sets_the_nominal_condition(tmp_path):
    from rimp_arm.engine.loading import load_for_run
    from rimp_arm.engine.runner import run_scenario
    from rimp_arm.studies.claims.judge import judge_claim

    over = {"scenario.duration": 6.0}
    p = tmp_path / "claims.toml"
    p.write_text(
        textwrap.dedent(
            """
            [[claim]]
            name = "c"
            law = "fixed_p"
            scenario = "pressure_drop"
            statistic = "within_1lsb"
            at_least = 0.5
            conditions = 2
            overrides = { "scenario.duration" = 6.0 }
            nominal = { "plant.payload_mass" = 30.0 }
            [claim.family]
            "plant.payload_mass" = [20.0, 40.0]
            """
        )
    )
    (claim,) = parse_claims(p)
    res = judge_claim(claim)
    by_hand = run_scenario(
        load_for_run("pressure_drop", {**over, "plant.payload_mass": 30.0}, "fixed_p")
    )
    want = min(d["within_1lsb_after_settle"] for d in by_hand.metrics["joints"].values())
    assert res.judgement.nominal["value"] == want
    default = run_scenario(load_for_run("pressure_drop", over, "fixed_p"))
    other = min(d["within_1lsb_after_settle"] for d in default.metrics["joints"].values())
    assert other != want  # the key is what moved it
    assert res.declaration["nominal"] == {"plant.payload_mass": 30.0}


@pytest.mark.parametrize(
    ("nominal", "message"),
    [
        (
            '{ "plant.payload_mass" = 50.0 }',
            "nominal.plant.payload_mass: must be a value in [20, 40]",
        ),
        (
            '{ "plant.encoder_bits" = 11 }',
            "nominal.plant.encoder_bits: must be a key the family draws (plant.payload_mass)",
        ),
        ("3", "nominal: must be a table"),
    ],
)
def test_a_bad_nominal_is_refused(tmp_path, nominal, message):
    p = tmp_path / "claims.toml"
    p.write_text(
        '[[claim]]\nname = "c"\nlaw = "fixed_p"\nscenario = "pressure_drop"\n'
        f'statistic = "within_1lsb"\nat_least = 0.5\nconditions = 2\nnominal = {nominal}\n'
        '[claim.family]\n"plant.payload_mass" = [20.0, 40.0]\n'
    )
    with pytest.raises(ScenarioError) as exc:
        parse_claims(p)
    assert message in str(exc.value)


@pytest.mark.parametrize(
    ("family", "nominal", "ok"),
    [
        ('"plant.payload_mass" = [20.0, 40.0]', '"plant.payload_mass" = 20.0', True),
        ('"plant.payload_mass" = [20.0, 40.0]', '"plant.payload_mass" = 40.0', True),
        ('"plant.encoder_bits" = [11, 13]', '"plant.encoder_bits" = 12', True),
        ('"plant.encoder_bits" = [11, 13]', '"plant.encoder_bits" = 12.5', False),
    ],
)
def test_the_nominal_may_be_any_value_of_the_family(tmp_path, family, nominal, ok):
    """Both bounds are the family's; an integer key takes an integer."""
    p = tmp_path / "claims.toml"
    p.write_text(
        '[[claim]]\nname = "c"\nlaw = "fixed_p"\nscenario = "pressure_drop"\n'
        f'statistic = "within_1lsb"\nat_least = 0.5\nconditions = 2\nnominal = {{ {nominal} }}\n'
        f"[claim.family]\n{family}\n"
    )
    if ok:
        (claim,) = parse_claims(p)
        assert claim.nominal
    else:
        with pytest.raises(ScenarioError, match="must be a value in"):
            parse_claims(p)
