"""[claim.sensitivity]: which declared choice moves a claim's verdict (issue 28, item 3).

Each value is the claim judged again with that one choice changed; the report puts the
verdicts side by side and marks the ones that moved. The checks: the variants carry
exactly the declared change (gain factors against the law's resolved defaults, computed
here independently), refusals name the choice, and on a judged file a choice built to
move the verdict is marked moved while one built not to is not (its negative control)."""

import json
import textwrap

import pytest

from rimp_arm.errors import ScenarioError
from rimp_arm.studies.claims.command import judge_file
from rimp_arm.studies.claims.declare import parse_claims

HEAD = """
[[claim]]
name = "fixed gain keeps half the instants within 1 LSB"
law = "fixed_p"
scenario = "pressure_drop"
statistic = "within_1lsb"
at_least = 0.5
conditions = 4
overrides = { "scenario.duration" = 6.0 }
[claim.family]
"plant.payload_mass" = [0.0, 40.0]
[claim.control]
law = "classical_p"
"""


def _write(tmp_path, sensitivity: str, head: str = HEAD):
    p = tmp_path / "claims.toml"
    p.write_text(textwrap.dedent(head) + "[claim.sensitivity]\n" + textwrap.dedent(sensitivity))
    return p


def test_each_value_is_the_claim_with_that_one_choice(tmp_path):
    from rimp_arm.engine.bank import make_controller
    from rimp_arm.engine.loading import load_for_run

    p = _write(
        tmp_path,
        """
        "plant.encoder_bits" = [11, 13]
        at_least = [0.4]
        window = ["run"]
        gain_factor = [0.5]
        """,
    )
    head, *variants = parse_claims(p)
    assert head.control is not None and not head.variant_of
    assert [v.variant for v in variants] == [
        ("plant.encoder_bits", "11"),
        ("plant.encoder_bits", "13"),
        ("at_least", "0.4"),
        ("window", "'run'"),
        ("gain_factor", "0.5"),
    ]
    assert all(v.variant_of == head.name and v.control is None for v in variants)
    assert all(v.family == head.family and v.scenario == head.scenario for v in variants)
    bits11, bits13, thr, win, gain = variants
    assert bits11.overrides == {"scenario.duration": 6.0, "plant.encoder_bits": 11}
    assert bits13.overrides["plant.encoder_bits"] == 13
    assert thr.threshold.value == 0.4 and thr.overrides == head.overrides
    assert win.statistic.window == "run" and head.statistic.window == "after_settle"
    # the gain factor on the gains a run resolves for the law on this arm (the plant's 1/g)
    law = make_controller(load_for_run("pressure_drop", {"scenario.duration": 6.0}, "fixed_p"), 1)
    kp = [float(x) for x in law.values["kp"]]
    assert gain.overrides["controller.kp"] == pytest.approx([0.5 * x for x in kp], rel=1e-12)
    assert len({c.key(False) for c in [head, *variants]}) == 6  # each judged and kept apart


@pytest.mark.parametrize(
    "sensitivity, says",
    [
        ('"plant.payload_mass" = [10.0]', "the family does not draw"),
        ("foo = [1]", "a --set key (section.key) or one of"),
        ('"plant.encoder_bits" = []', "a non-empty list"),
        ('"plant.encoder_bits" = 11', "a non-empty list"),
        ('"plant.encoder_bits" = [100]', "[claim.sensitivity].plant.encoder_bits = 100"),
        ("gain_factor = [0.0]", "factors in (0, 100]"),
        ('window = ["sometimes"]', "window"),
    ],
)
def test_a_bad_choice_is_refused_naming_it(tmp_path, sensitivity, says):
    with pytest.raises(ScenarioError) as exc:
        parse_claims(_write(tmp_path, sensitivity))
    assert "claims.toml" in str(exc.value) and says in str(exc.value)


def test_a_law_without_plant_following_gains_has_no_gain_factor(tmp_path):
    head = (
        HEAD.replace('law = "fixed_p"', 'law = "mrac_spr"')
        .replace('"pressure_drop"', '"electric_waist_swing"')
        .replace('"plant.payload_mass" = [0.0, 40.0]', '"plant.payload_mass" = [0.5, 2.5]')
    )
    head = head.replace('law = "classical_p"', 'law = "pd_fixed"')
    with pytest.raises(ScenarioError, match="gains that follow the plant"):
        parse_claims(_write(tmp_path, "gain_factor = [2.0]", head))


def test_the_report_marks_the_choice_that_moves_the_verdict(tmp_path):
    """Fixed gain (24) keeps >= 50 % of instants within 1 LSB after settle (81 % worst joint
    at the nominal gain): 4 of 4 conditions pass, too few for HOLDS, so UNDECIDED. At half
    the gain it keeps 15 %: FAILS, moved. A threshold of 0.4 keeps it UNDECIDED: not moved
    (the negative control of the mark)."""
    p = _write(tmp_path, "gain_factor = [0.5]\nat_least = [0.4]\n")
    results = judge_file(p, tmp_path / "out")
    verdicts = {r.name: r.verdict for r in results}
    name = "fixed gain keeps half the instants within 1 LSB"
    assert verdicts == {
        name: "UNDECIDED",
        f"{name} [gain_factor = 0.5]": "FAILS",
        f"{name} [at_least = 0.4]": "UNDECIDED",
    }
    report = (tmp_path / "out" / "report.md").read_text()
    section = report.split("## Sensitivity")[1].split("\n## ")[0]
    assert "| `gain_factor` | 0.5 | FAILS |" in section and "**moved** |" in section
    assert "| `at_least` | 0.4 | UNDECIDED |" in section
    assert section.count("**moved**") == 1 + 1  # the legend's and the one row's
    rows = {ln.split(" | ")[1]: ln for ln in section.splitlines() if ln.startswith(f"| {name} |")}
    assert rows["`gain_factor`"].endswith("| **moved** |")  # the one that moved, marked
    assert rows["`at_least`"].endswith("| no |")  # and the one that did not, not
    assert "Choices that move a verdict: gain_factor = 0.5." in section
    # the verdicts table lists the claim once; the variants are in verdicts.json
    table = report.split("## Verdicts")[1].split("## How to read")[0]
    assert table.count(name) == 1
    blob = json.loads((tmp_path / "out" / "verdicts.json").read_text())
    assert len(blob["results"]) == 3


def test_the_controls_runs_leave_out_parameters_its_law_does_not_have(tmp_path):
    """A claim about law (ii) as printed (literal_sign) with the fixed gain as its control:
    the fixed gain has no literal_sign, so its runs leave it out, saying so; the other keys
    and the control's own stay."""
    from rimp_arm.studies.claims.declare import control_overrides

    over = {"controller.literal_sign": True, "controller.kp": [1, 2, 3], "metrics.window": 3.0}
    assert control_overrides(over, {"plant.encoder_bits": 11}, "fixed_p") == {
        "controller.kp": [1, 2, 3],
        "metrics.window": 3.0,
        "plant.encoder_bits": 11,
    }
    assert control_overrides(over, {}, "sampled_proportional") == over  # all its own
    head = (
        HEAD.replace('law = "fixed_p"', 'law = "sampled_proportional"', 1)
        .replace(
            'overrides = { "scenario.duration" = 6.0 }',
            'overrides = { "scenario.duration" = 6.0, "controller.literal_sign" = true }',
        )
        .replace('law = "classical_p"', 'law = "fixed_p"')
    )
    p = tmp_path / "claims.toml"
    p.write_text(textwrap.dedent(head))
    (claim,) = parse_claims(p)
    assert claim.control.law == "fixed_p"
    assert any("has no controller.literal_sign" in n for n in claim.notes)


@pytest.mark.slow
def test_claims_judged_on_a_cluster_give_the_verdicts_judged_here(tmp_path):
    """`rimp-arm judge --workers 2`: the claims as jobs on a LocalCluster; every result
    equals the in-process one but the wall time, and each is kept in claims/ as it ends."""
    p = _write(tmp_path, "gain_factor = [0.5]\n")
    here = judge_file(p, tmp_path / "here")
    there = judge_file(p, tmp_path / "there", workers=2)

    def same(r):
        d = r.to_json()
        d.pop("wall_s")
        d["judgement"].pop("wall_s", None)
        if d.get("control"):
            d["control"].pop("wall_s", None)
        return json.dumps(d, sort_keys=True, default=repr)

    assert [same(r) for r in here] == [same(r) for r in there]
    assert len(list((tmp_path / "there" / "claims").glob("*.json"))) == 2
