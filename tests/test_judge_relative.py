"""Claims about two runs (issue 28, section 3): [claim.relative_to], windows [t0, t1],
`joints`, `start_gains`, the family's paths and the reversed comparison as control.

Each figure is checked against one computed here independently from runs made by hand
(`load_for_run` + `run_scenario`, the RMS of y - psi over the window in numpy), the
joint rules and ratios against hand-worked lists, the two-window interval against a
series whose ratio is known."""

import math
import textwrap

import numpy as np
import pytest

from rimp_arm.errors import ScenarioError
from rimp_arm.studies.claims import stats
from rimp_arm.studies.claims.command import judge_file
from rimp_arm.studies.claims.declare import parse_claims
from rimp_arm.studies.claims.judge import judge_claim, pick, ratio

#: a model-reference law judged on its model-following error
MRAC = 'law = "mrac_spr"\nstatistic = "rms_model_error_lsb"\n'
#: a short waist swing on the friction-free arm (2.5 s: the laws' runs take about 0.5 s)
SHORT = '{ "scenario.duration" = 2.5, "scenario.model" = "electric_frictionless" }'


def _claims(tmp_path, body: str):
    p = tmp_path / "claims.toml"
    p.write_text(textwrap.dedent(body))
    return p


def _rms_model_error(scenario: str, law: str, over: dict, t0: float, t1: float) -> np.ndarray:
    """Per joint RMS of (y - psi) / LSB over t0 < t <= t1, from a run made by hand."""
    from rimp_arm.engine.loading import load_for_run
    from rimp_arm.engine.runner import run_scenario

    r = run_scenario(load_for_run(scenario, {**over, "scenario.nsim": 1}, law))
    sel = (r.t > t0) & (r.t <= t1)
    e = (r.internals["y"][0] - r.psi[0])[sel] / r.metrics["lsb_rad"]
    return np.sqrt((e**2).mean(axis=0))


def test_pick_and_ratio_by_hand():
    names = ["waist", "shoulder", "elbow"]
    # at_most: worst is the largest; most (2 of 3) the second smallest; a name is itself
    assert pick("at_most", "worst", [0.5, 2.0, 0.9], names) == (2.0, 1)
    assert pick("at_most", "most", [0.5, 2.0, 0.9], names) == (0.9, 2)
    assert pick("at_least", "most", [0.5, 2.0, 0.9], names) == (0.9, 2)
    assert pick("at_most", "elbow", [0.5, 2.0, 0.9], names) == (0.9, 2)
    # any: the most favourable joint ("not on every joint" = at_most on any joint)
    assert pick("at_most", "any", [0.5, 2.0, 0.9], names) == (0.5, 0)
    assert pick("at_least", "any", [0.5, 2.0, 0.9], names) == (2.0, 1)
    assert pick("at_most", "any", [math.nan, 2.0, 0.9], names) == (0.9, 2)
    # "most" holds iff more than half the joints hold: 2 of 3 pass at 1.0 -> passes
    v, _ = pick("at_most", "most", [0.5, 2.0, 0.9], names)
    assert stats.passes("at_most", v, 1.0)
    v, _ = pick("at_most", "most", [0.5, 2.0, 1.1], names)  # 1 of 3
    assert not stats.passes("at_most", v, 1.0)
    # a joint without a figure counts against the claim; 4 joints: "most" is 3 of 4
    assert pick("at_most", "most", [0.5, math.nan, 0.9], names) == (0.9, 2)
    assert pick("at_least", "most", [1, 2, 3, 4], [*names, "wrist"]) == (2.0, 1)
    assert ratio([2.0, 1.0, 0.0, 3.0], [4.0, 0.5, 0.0, 0.0])[:2] == [0.5, 2.0]
    r = ratio([2.0, 1.0, 0.0, 3.0], [4.0, 0.5, 0.0, 0.0])
    assert math.isnan(r[2]) and r[3] == math.inf


def test_two_window_interval_covers_a_known_ratio():
    rng = np.random.default_rng(3)
    x = rng.normal(0, 2.0, (400, 2))  # RMS 2 and 1: the ratio is 2
    y = rng.normal(0, 1.0, (300, 2))

    def rms(d):
        return list(np.sqrt((d**2).mean(axis=0)))

    def worst(a, b):
        return max(ratio(a, b))

    iv = stats.ratio_interval(x, y, rms, rms, worst, seed=1, reps=400)
    assert iv.lo <= iv.value <= iv.hi
    assert iv.lo < 2.0 * 1.15 and iv.hi > 2.0 * 0.87
    # iid errors: sd of log(RMS ratio) = sqrt(1/(2*400) + 1/(2*300)) = 0.054, so the 95 %
    # interval is about +-0.106 in log, 0.42 wide at 2 (the worst of two joints: wider)
    assert 0.25 < iv.hi - iv.lo < 0.75
    const = stats.ratio_interval(np.ones((40, 1)), np.ones((40, 1)) * 2, rms, rms, worst)
    assert (const.lo, const.value, const.hi) == (0.5, 0.5, 0.5)
    # one side constant, the other varying: still an interval (the varying side's)
    half = stats.ratio_interval(np.ones((300, 2)), y, rms, rms, worst, seed=1, reps=200)
    assert half.hi - half.lo > 0.02
    # the block reported: the longer of the two sides' (the constant side has none)
    bx, by = stats.block_length(x**2), stats.block_length(y**2)
    assert iv.block == max(bx, by) and half.block == by
    short = stats.ratio_interval(x[:5], y[:5], rms, rms, worst)
    assert math.isnan(short.lo) and "fewer than" in short.method
    # the fewest instants with an interval: MIN_ROWS in each window
    n = stats.MIN_ROWS
    assert math.isfinite(stats.ratio_interval(x[:n], y[:n], rms, rms, worst, reps=50).lo)
    assert math.isnan(stats.ratio_interval(x[: n - 1], y[:n], rms, rms, worst).lo)


def test_ratio_to_another_law_is_the_hand_made_ratio_and_the_swap_reverses_it(tmp_path):
    body = f"""
    [[claim]]
    name = "(21) follows model (7) better than fixed (6)"
    law = "mrac_spr"
    scenario = "electric_waist_swing"
    statistic = "rms_model_error_lsb"
    window = [1.0, 2.5]
    joints = "waist"
    at_most = 1.0
    start_gains = 0.5
    conditions = 1
    overrides = {SHORT}
    [claim.relative_to]
    law = "pd_fixed"
    [claim.control]
    swap = true
    """
    (claim,) = parse_claims(_claims(tmp_path, body))
    res = judge_claim(claim)
    half = {"scenario.duration": 2.5, "scenario.model": "electric_frictionless"}
    k0 = {"controller.kp": [0.356, 0.13, 0.1272], "controller.kv": [0.0356, 0.013, 0.01272]}
    j = {"controller.j_nom": [1.78e-3, 6.50e-4, 6.36e-4]}
    a = _rms_model_error("electric_waist_swing", "mrac_spr", half | k0 | j, 1.0, 2.5)
    b = _rms_model_error("electric_waist_swing", "pd_fixed", half | k0, 1.0, 2.5)
    n = res.judgement.nominal
    assert n["value"] == pytest.approx(a[0] / b[0], rel=1e-12) and n["joint"] == "waist"
    assert n["lo"] <= n["value"] <= n["hi"] and n["method"].startswith("paired")
    # the reversed comparison: the same runs, the ratio inverted
    c = res.control.nominal
    assert c["value"] == pytest.approx(b[0] / a[0], rel=1e-12)
    assert res.control.verdict != res.judgement.verdict or res.judgement.verdict == "UNDECIDED"


def test_same_run_other_window_and_paths_cycle(tmp_path):
    """A reference that is the claim's run over another window runs nothing more; the
    family's paths alternate, each condition the hand-made run of its path."""
    body = f"""
    [[claim]]
    name = "late over early"
    law = "mrac_spr"
    scenario = "electric_waist_swing"
    statistic = "rms_model_error_lsb"
    window = [1.5, 2.5]
    joints = "most"
    at_most = 0.5
    conditions = 4
    overrides = {SHORT}
    [claim.relative_to]
    window = [0.5, 1.5]
    [claim.family]
    scenario = ["electric_waist_swing", "electric_painting_line"]
    [claim.control]
    law = "pd_fixed"
    """
    (claim,) = parse_claims(_claims(tmp_path, body))
    lines: list[str] = []
    res = judge_claim(claim, echo=lines.append)
    assert not any("reference" in x for x in lines)  # the same run: no reference runs
    # the control's ratio is of its own run's two windows, not over the claim's early one
    half0 = {"scenario.duration": 2.5, "scenario.model": "electric_frictionless"}
    late = _rms_model_error("electric_waist_swing", "pd_fixed", half0, 1.5, 2.5)
    early = _rms_model_error("electric_waist_swing", "pd_fixed", half0, 0.5, 1.5)
    want = np.sort(late / early)[1]
    assert res.control.nominal["value"] == pytest.approx(want, rel=1e-12)
    rows = res.judgement.family["conditions"]
    assert [r["scenario"] for r in rows] == ["electric_waist_swing", "electric_painting_line"] * 2
    assert res.judgement.family["n"] == 2  # two distinct conditions: one per path
    half = {"scenario.duration": 2.5, "scenario.model": "electric_frictionless"}
    for name, row in zip(["electric_waist_swing", "electric_painting_line"], rows, strict=False):
        late = _rms_model_error(name, "mrac_spr", half, 1.5, 2.5)
        early = _rms_model_error(name, "mrac_spr", half, 0.5, 1.5)
        want = np.sort(late / early)[1]  # "most" at_most: the second smallest of three
        assert row["value"] == pytest.approx(want, rel=1e-12)
    assert "two circular block bootstraps" in res.judgement.nominal["method"]


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (
            'law = "pd_gravity"\nstart_gains = 0.5\nstatistic = "rms_error_lsb"\n',
            "start_gains: must be left out: pd_gravity is not a model-reference law",
        ),
        (
            MRAC + '[claim.relative_to]\n"plant.payload_mass" = 2.0\n'
            '[claim.family]\n"plant.payload_mass" = [0.0, 4.0]\n',
            "[claim.relative_to].plant.payload_mass: drawn by the family",
        ),
        (
            MRAC + '[claim.relative_to]\nlaw = "computed_torque"\n',
            "[claim.relative_to].law: must be a metric the law has",
        ),
        (
            MRAC + '[claim.family]\nscenario = ["nowhere"]\n',
            "scenario: nowhere: no bundled scenario",
        ),
        (
            MRAC + "[claim.relative_to]\nwindow = [1.0, 9.0]\n",
            "[claim.relative_to].window: must be [t0, t1] within the run of electric_waist",
        ),
        (
            MRAC + '[claim.relative_to]\nlaw = "mrac_spr"\n',
            "[claim.relative_to]: must be a law, a window or a --set key that differs",
        ),
    ],
)
def test_bad_relative_claims_name_the_key(tmp_path, body, message):
    head = (
        '[[claim]]\nname = "c"\nscenario = "electric_waist_swing"\n'
        "at_most = 1.0\nconditions = 2\n"
        f"overrides = {SHORT}\n"
    )
    with pytest.raises(ScenarioError) as exc:
        parse_claims(_claims(tmp_path, head + body))
    assert message in str(exc.value) and "claims.toml: [[claim]] 1 ('c')" in str(exc.value)


def test_start_gains_are_each_laws_own_k_star(tmp_path):
    from rimp_arm.controllers import REGISTRY

    body = f"""
    [[claim]]
    name = "c"
    law = "mrac_spr_integral"
    scenario = "electric_waist_swing"
    statistic = "tool_path_rms_mm"
    at_most = 1.0
    start_gains = 0.25
    conditions = 1
    overrides = {SHORT}
    [claim.relative_to]
    law = "computed_torque"
    """
    (claim,) = parse_claims(_claims(tmp_path, body))
    own = claim.runs_of("mrac_spr_integral")
    ki = REGISTRY["mrac_spr_integral"].params["ki"].default
    assert own["controller.ki"] == [0.25 * k for k in ki]
    assert "controller.kp" not in claim.runs_of("computed_torque")
    assert claim.declaration()["start_gains"] == 0.25


def test_a_comparison_in_the_report(tmp_path):
    body = f"""
    [[claim]]
    name = "tool path against computed torque"
    law = "pd_fixed"
    scenario = "electric_waist_swing"
    statistic = "tool_path_rms_mm"
    at_least = 1.0
    conditions = 1
    overrides = {SHORT}
    [claim.relative_to]
    law = "computed_torque"
    [claim.control]
    swap = true
    """
    (r,) = judge_file(_claims(tmp_path, body), tmp_path / "out")
    report = (tmp_path / "out" / "report.md").read_text()
    assert "relative to: law `computed_torque`" in report
    assert "comparison reversed" in report
    assert r.judgement.nominal["method"].startswith("none: a figure of the 1 kHz steps")


def test_a_condition_counts_neither_runs_problem_and_names_its_joint():
    from types import SimpleNamespace

    from rimp_arm.studies.claims.judge import Sample, figure

    claim = SimpleNamespace(
        threshold=SimpleNamespace(op="at_most"),
        statistic=SimpleNamespace(joints="worst", metric="rms_model_error_lsb"),
    )
    names = ["waist", "shoulder", "elbow"]
    ok = Sample([1.0, 2.0, 6.0], names)
    ref = Sample([2.0, 2.0, 2.0], names)
    assert figure(claim, ok, ref) == (3.0, "elbow", "", "")
    assert figure(claim, ok, None) == (6.0, "elbow", "", "")
    # in a comparison of errors, the run that failed is infinitely worse; both: no figure
    bad_ref = Sample(ref.values, names, "diverged")
    bad_own = Sample(ok.values, names, "lost tracking")
    assert figure(claim, ok, bad_ref) == (0.0, None, "", "the reference's run diverged")
    assert figure(claim, bad_own, ref) == (math.inf, None, "", "the claim's run lost tracking")
    assert figure(claim, bad_own, bad_ref)[2] == "lost tracking"
    # a run's problem alone (no comparison) is the condition's
    assert figure(claim, bad_own, None)[2] == "lost tracking"
    # not an error figure (the current): a failed run is no comparison
    cur = SimpleNamespace(threshold=claim.threshold, statistic=SimpleNamespace(
        joints="worst", metric="rms_current"))  # fmt: skip
    assert figure(cur, ok, bad_ref)[2] == "diverged"
    # the first joint deciding is named; a figure of the run names none; no figure none
    assert figure(claim, Sample([6.0, 1.0, 1.0], names), None)[1] == "waist"
    run = figure(claim, Sample([4.0], ["(run)"]), Sample([2.0], ["(run)"]))
    assert run == (2.0, None, "", "")
    assert figure(claim, Sample([1.0, math.nan, 1.0], names), None)[1] is None
    # x / 0 is a figure (+inf), not a missing one, for the worst joint too
    two = names[:2]
    assert figure(claim, Sample([1.0, 2.0], two), Sample([0.0, 1.0], two))[0] == math.inf


def test_rms_in_rad_over_an_event_window_is_in_rad():
    from rimp_arm.studies.claims.declare import Statistic
    from rimp_arm.studies.claims.judge import per_joint

    x = np.full((10, 2), 2.0)  # 2 LSB everywhere
    for window in ("after_event", (0.0, 1.0)):
        assert per_joint(Statistic("rms_error_rad", window), x, 0.01) == [0.02, 0.02]
    assert per_joint(Statistic("rms_error_lsb", "after_event"), x, 0.01) == [2.0, 2.0]
