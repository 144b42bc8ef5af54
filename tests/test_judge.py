"""`rimp-arm judge` and the claims judge (rimp_arm/studies/claims): the issue's example as
written, the three-valued verdict on hand-computed inputs, the block bootstrap against the
iid interval, the nominal point estimate against the engine's own figure, bad files
refused with exit 2 before any work, a false claim found FAILS (and a mutated judge that
would not), the negative control, --resume and Ctrl-C."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

from rimp_arm.cli import main
from rimp_arm.studies.claims import stats
from rimp_arm.studies.claims.command import judge_file
from rimp_arm.studies.claims.declare import Factor, Family, Statistic, parse_claims
from rimp_arm.studies.claims.judge import engine_values, per_joint, series, worst

#: the example of issue 28, as written
EXAMPLE = """\
[[claim]]
name = "fixed gain keeps 1 LSB after the drop"
law = "fixed_p"
scenario = "pressure_drop"
statistic = "within_1lsb"     # a per-joint metric, worst joint
at_least = 0.99
conditions = 16
[claim.family]                # drawn uniformly between the bounds
"plant.payload_mass" = [0.0, 40.0]
"events.0.scale" = [0.75, 0.85]
"""

#: a short run that keeps the drop at 5 s (the windows: 2 s before and after it)
SHORT = '{ "scenario.duration" = 7.5 }'


def _cli() -> list[str]:
    exe = Path(sys.executable).with_name("rimp-arm")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "rimp_arm"]


def _write(tmp_path: Path, text: str, name: str = "claims.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


# --------------------------------------------------------------------------- the example


def test_issue_example_runs_as_written(tmp_path):
    """The example, --quick, as a user runs it: exit 0, a verdict line on stdout, the
    report marked quick; a second run into the same folder is refused (exit 2) unless
    --resume, which reuses the kept claim."""
    f = _write(tmp_path, EXAMPLE)
    out = tmp_path / "out"
    cmd = [*_cli(), "judge", str(f), "--out", str(out), "--quick"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    line = run.stdout.splitlines()[0]
    assert line.startswith("fixed gain keeps 1 LSB after the drop: FAILS (quick); nominal ")
    assert "at least 0.99; family 0/4 = 0.000 [0.000, 0.602] passing" in line
    assert "; 4 conditions" in line
    assert "claim 1/1" in run.stderr and "nominal:" in run.stderr  # progress on stderr
    report = (out / "report.md").read_text()
    assert (
        "**Quick**" in report
        and "| fixed gain keeps 1 LSB after the drop | testbed observation | **FAILS** (quick)"
        in report
    )
    assert "0 kg is read as 0.001 kg" in report  # the payload's lower bound, said
    blob = json.loads((out / "verdicts.json").read_text())
    (res,) = blob["results"]
    assert res["quick"] and res["judgement"]["family"]["n"] == 4
    masses = [c["values"]["plant.payload_mass"] for c in res["judgement"]["family"]["conditions"]]
    assert all(0.001 <= m <= 40.0 for m in masses)
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "holds an earlier judge" in again.stderr
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=60)
    assert resumed.returncode == 0 and "kept from" in resumed.stderr
    assert resumed.stdout.splitlines()[0] == line


def test_quick_judges_the_first_draws_of_the_full_family():
    fam = Family((Factor("plant.payload_mass", 0.001, 40.0), Factor("events.0.t", 4.0, 6.0)), 16, 3)
    full, quick = fam.draw(timestep=0.001), fam.draw(4, timestep=0.001)
    assert {k: v[:4] for k, v in full.items()} == quick
    assert all(abs(t * 1000 - round(t * 1000)) < 1e-6 for t in full["events.0.t"])  # on the grid
    assert fam.draw(timestep=0.001) == full  # seeded: the same draws every time


# --------------------------------------------------------------------------- the verdict


@pytest.mark.parametrize(
    ("op", "lo", "hi", "x", "want"),
    [
        ("at_least", 0.96, 0.99, 0.95, "pass"),  # above
        ("at_least", 0.90, 0.94, 0.95, "fail"),  # below
        ("at_least", 0.94, 0.96, 0.95, "straddle"),
        ("at_least", 0.95, 0.97, 0.95, "pass"),  # the bound itself meets "at least"
        ("at_most", 1.0, 2.0, 2.5, "pass"),
        ("at_most", 3.0, 4.0, 2.5, "fail"),
        ("at_most", 2.0, 3.0, 2.5, "straddle"),
        ("at_least", math.nan, math.nan, 0.5, "straddle"),  # no interval: undetermined
    ],
)
def test_side_of_an_interval(op, lo, hi, x, want):
    assert stats.side(op, lo, hi, x) == want


def test_three_valued_verdict_by_hand():
    # nominal x family -> verdict: HOLDS only when both pass; FAILS when either fails
    table = {
        ("pass", "pass"): "HOLDS",
        ("pass", "straddle"): "UNDECIDED",
        ("straddle", "pass"): "UNDECIDED",
        ("straddle", "straddle"): "UNDECIDED",
        ("fail", "pass"): "FAILS",
        ("pass", "fail"): "FAILS",
        ("straddle", "fail"): "FAILS",
        ("fail", "fail"): "FAILS",
    }
    for (nom, fam), want in table.items():
        assert stats.decide(nom, fam) == want, (nom, fam)
    # the family's share against family_share 0.9: 36 of 36 pass -> lower bound 0.9026
    lo, hi = stats.clopper_pearson(36, 36)
    assert lo == pytest.approx(0.025 ** (1 / 36)) and lo > 0.9 and hi == 1.0
    assert stats.family_side(lo, hi, 0.9) == "pass"
    lo, hi = stats.clopper_pearson(16, 16)  # all 16 pass: 0.794, cannot show 0.9
    assert stats.family_side(lo, hi, 0.9) == "straddle"
    lo, hi = stats.clopper_pearson(8, 16)  # half: [0.247, 0.753], below 0.9
    assert hi < 0.9 and stats.family_side(lo, hi, 0.9) == "fail"
    assert stats.conditions_needed(0.9) == 36 and stats.most_conditions_show(36) > 0.9
    # a control not rejected: a HOLDS is UNDECIDED; nothing else is passed by it
    assert stats.with_control("HOLDS", "HOLDS") == ("UNDECIDED", "control not rejected")
    assert stats.with_control("HOLDS", "UNDECIDED") == ("UNDECIDED", "control not rejected")
    why = "control not rejected; the claim {} on its own"
    assert stats.with_control("FAILS", "HOLDS") == ("FAILS", why.format("fails"))
    assert stats.with_control("UNDECIDED", "HOLDS") == ("UNDECIDED", why.format("is undecided"))
    assert stats.with_control("FAILS", "FAILS") == ("FAILS", "")
    assert stats.with_control("HOLDS", "FAILS") == ("HOLDS", "")
    assert stats.with_control("HOLDS", None) == ("HOLDS", "")
    # no interval (a maximum): decided only 25% of the threshold away from it
    assert stats.side_without_interval("at_most", 1.4, 2.0) == "pass"
    assert stats.side_without_interval("at_most", 1.8, 2.0) == "straddle"
    assert stats.side_without_interval("at_most", 2.6, 2.0) == "fail"


def _markov_indicator(n: int, stay: float, seed: int) -> np.ndarray:
    """A 0/1 series that keeps its state with probability `stay` (autocorrelated)."""
    rng = np.random.default_rng(seed)
    x = np.empty(n)
    x[0] = 1.0
    flips = rng.random(n) > stay
    for k in range(1, n):
        x[k] = 1.0 - x[k - 1] if flips[k] else x[k - 1]
    return x


def test_block_bootstrap_is_wider_than_the_iid_interval_on_an_autocorrelated_series():
    x = _markov_indicator(400, 0.95, seed=1)[:, None]  # mean run length 20 instants
    share = float(x.mean())
    iv = stats.share_interval(x, "at_least", seed=0)
    k = int(x.sum())
    iid = binomtest(k, len(x)).proportion_ci(method="exact")
    assert iv.value == share and iv.lo <= share <= iv.hi
    assert iv.block is not None and iv.block > 5  # the dependence is seen
    assert (iv.hi - iv.lo) > 1.8 * (iid.high - iid.low), (iv, iid)
    # an iid series: about the binomial width (the bootstrap does not just widen)
    y = (np.random.default_rng(2).random(400) < share).astype(float)[:, None]
    jv = stats.share_interval(y, "at_least", seed=0)
    kb = binomtest(int(y.sum()), 400).proportion_ci(method="exact")
    assert 0.7 < (jv.hi - jv.lo) / (kb.high - kb.low) < 1.3
    # seeded: the same interval again
    assert stats.share_interval(x, "at_least", seed=0) == iv
    # the worst of three joints: the smallest share, its interval from the joint resample
    three = np.column_stack([x[:, 0], _markov_indicator(400, 0.9, 5), np.ones(400)])
    w = stats.share_interval(three, "at_least", seed=0)
    assert w.value == three.mean(axis=0).min() and w.lo <= w.value <= w.hi
    # a constant indicator has nothing to resample: Clopper-Pearson over n / n^(1/3) trials
    c = stats.share_interval(np.ones((216, 1)), "at_least", seed=0)
    assert c.value == 1.0 and c.hi == 1.0 and c.lo == pytest.approx(0.025 ** (1 / 36))
    # ... also where only the deciding joint is constant (never within: a share of 0)
    z = stats.share_interval(np.column_stack([x[:216, 0], np.zeros(216)]), "at_least", seed=0)
    assert z.value == 0.0 and z.lo == 0.0 and z.hi == pytest.approx(1 - 0.025 ** (1 / 36))


# --------------------------------------------------------------------------- the engine


@pytest.fixture(scope="module")
def drop_run():
    from rimp_arm.engine.runner import load_for_run, run_scenario

    scn = load_for_run("pressure_drop", {"scenario.duration": 7.5}, "fixed_p")
    return scn, run_scenario(scn)


@pytest.mark.parametrize(
    ("metric", "window"),
    [
        ("within_1lsb", "run"),
        ("within_1lsb", "after_settle"),
        ("within_1lsb", "before_event"),
        ("within_1lsb", "after_event"),
        ("rms_error_lsb", "run"),
        ("rms_error_lsb", "after_event"),
        ("rms_error_rad", "run"),
        ("max_abs_error_lsb", "after_settle"),
        ("max_abs_error_lsb", "before_event"),
    ],
)
def test_point_estimate_is_the_engines_figure_exactly(drop_run, metric, window):
    scn, res = drop_run
    m = res.per_sim[0]
    stat = Statistic(metric, window, 0)
    x = series(stat, res, 0, m, scn)
    mine = per_joint(stat, x, m["lsb_rad"])
    theirs = engine_values(stat, m)
    assert mine == theirs  # to the last bit, every joint
    assert worst("at_least", mine)[0] == min(theirs)
    assert worst("at_most", mine)[0] == max(theirs)
    if metric == "within_1lsb":  # the share's interval is of the engine's figure too
        for op, pick in (("at_least", min), ("at_most", max)):
            assert stats.share_interval(np.abs(x) <= 1.0, op, reps=20).value == pick(theirs)


def test_point_estimate_is_exact_for_a_model_reference_law_at_1_ms():
    """The model-reference law's own figure (y - psi, its model (7)) and a 1 ms period
    (3500 instants): the series' statistic is the engine's, bit for bit."""
    from rimp_arm.engine.runner import load_for_run, run_scenario

    scn = load_for_run("electric_payload_drop", {"scenario.duration": 3.5}, "mrac_spr")
    res = run_scenario(scn)
    m = res.per_sim[0]
    for stat in (Statistic("rms_model_error_lsb"), Statistic("within_1lsb", "after_event")):
        x = series(stat, res, 0, m, scn)
        assert per_joint(stat, x, m["lsb_rad"]) == engine_values(stat, m), stat


# --------------------------------------------------------------------------- bad files


def _body(tables: str = "", **keys: str | None) -> str:
    """A [[claim]] of fixed_p on pressure_drop with keys replaced (None: left out)."""
    base: dict[str, str] = {
        "name": '"c"',
        "law": '"fixed_p"',
        "scenario": '"pressure_drop"',
        "statistic": '"within_1lsb"',
        "at_least": "0.9",
        "conditions": "2",
    }
    for k, v in keys.items():
        if v is None:
            base.pop(k, None)
        else:
            base[k] = v
    return "[[claim]]\n" + "".join(f"{k} = {v}\n" for k, v in base.items()) + tables


_FAM = '[claim.family]\n"events.0.scale" = [0.75, 0.85]\n'
BAD = [
    ("unknown key", _body(nmae='"x"'), "nmae: unknown key; allowed: name, law, scenario"),
    ("law", _body(law='"fixed_pp"'), "'c'): law: must be a registered controller"),
    ("no law", _body(law=None), "law: must be a registered controller (`rimp-arm list`)"),
    ("scenario", _body(scenario='"nowhere"'), "scenario: nowhere: no bundled scenario"),
    ("conditions 0", _body(conditions="0"), "conditions: must be an integer in 1..10000"),
    ("conditions type", _body(conditions='"many"'), "conditions: must be an integer"),
    ("statistic", _body(statistic='"within_2lsb"'), "statistic: must be a per-joint metric"),
    (
        "window",
        _body(statistic='"rms_current"', window='"after_settle"'),
        'window: must be "run" (the windows rms_current is computed over)',
    ),
    (
        "window span",
        _body(statistic='"rms_error_lsb"', window="[3.0, 1.0]"),
        "window: must be [t0, t1] in s with 0 <= t0 < t1, got [3.0, 1.0]",
    ),
    (
        "window span of a 1 kHz figure",
        _body(statistic='"rms_current"', window="[1.0, 3.0]"),
        "window: must be a named window for rms_current ([t0, t1] needs a metric",
    ),
    (
        "window beyond the run",
        _body(statistic='"rms_error_lsb"', window="[1.0, 30.0]"),
        "window: must be [t0, t1] within the run of pressure_drop",
    ),
    (
        "joints",
        _body(joints='"wrist"'),
        'joints: must be "worst" (the joint least favourable to the claim), "most"',
    ),
    (
        "relative share",
        _body(relative_to='{ law = "classical_p" }'),
        "statistic: must be for a claim relative to another run, one of max_abs_error_lsb",
    ),
    (
        "relative to nothing",
        _body(statistic='"rms_error_lsb"', at_least=None, at_most="1.0", relative_to="{}"),
        "[claim.relative_to]: must be a table: law",
    ),
    (
        "swap without a reference",
        _body(control="{ swap = true }"),
        "[claim.control].swap: must be left out unless the claim is relative",
    ),
    (
        "start gains of a sampled law",
        _body(start_gains="0.5"),
        "start_gains: must be left out: fixed_p is not a model-reference law",
    ),
    ("both thresholds", _body(at_most="0.5"), "at_least / at_most: give exactly one"),
    ("no threshold", _body(at_least=None), "got neither"),
    ("threshold range", _body(at_least="1.5"), "at_least: must be a share in [0, 1]"),
    (
        "event",
        _body(window='"after_event"', event="3"),
        "event: must be the index of an [[events]] table of pressure_drop (it has events 0..0)",
    ),
    ("family_share", _body(family_share="1.0"), "family_share: must be a share in (0, 1)"),
    (
        "override key",
        _body('[claim.overrides]\n"plant.nope" = 1\n'),
        "overrides: --set plant.nope=1",
    ),
    (
        "not per-sim",
        _body('[claim.family]\n"controller.period" = [0.04, 0.06]\n'),
        '[claim.family]."controller.period": not a key that may differ between the simulations',
    ),
    (
        "bounds order",
        _body('[claim.family]\n"events.0.scale" = [0.9, 0.8]\n'),
        '[claim.family]."events.0.scale": must be [lo, hi] with lo < hi, got [0.9, 0.8]',
    ),
    (
        "bounds type",
        _body('[claim.family]\n"events.0.scale" = 0.8\n'),
        "must be [lo, hi], two finite numbers",
    ),
    (
        "bound range",
        _body('[claim.family]\n"plant.payload_mass" = [1.0, 500.0]\n'),
        '[claim.family]."plant.payload_mass": the bound 500.0: ',
    ),
    (
        "integer key",
        _body('[claim.family]\n"plant.encoder_bits" = [11.0, 13.0]\n'),
        "two integers (plant.encoder_bits takes integers)",
    ),
    (
        "drawn and fixed",
        _body(_FAM + '[claim.overrides]\n"events.0.scale" = 0.8\n'),
        "also in overrides",
    ),
    (
        "law as a key",
        _body('[claim.overrides]\n"controller.name" = "fixed_p"\n'),
        "controller.name: cannot be set here; the law is the claim's `law`",
    ),
    ("control law", _body('[claim.control]\nlaw = "nope"\n'), "law: must be a registered"),
    (
        "control drawn",
        _body(_FAM + '[claim.control]\n"events.0.scale" = 0.5\n'),
        "[claim.control].events.0.scale: drawn by the family",
    ),
]


@pytest.mark.parametrize(("case", "text", "msg"), BAD, ids=[b[0] for b in BAD])
def test_bad_claims_exit_2_naming_file_and_key(tmp_path, capsys, case, text, msg):
    """Each bad declaration: exit 2, a message naming the file, the claim and the key
    (and what is allowed), and no work done (the output folder is not made)."""
    f = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["judge", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rimp-arm: error: {f}: [[claim]] 1"), err
    assert msg in err, err
    assert not out.exists()


def test_bad_files_and_folders_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    missing = tmp_path / "none.toml"
    assert main(["judge", str(missing), "--out", str(out)]) == 2
    assert f"{missing}: no such claims file" in capsys.readouterr().err
    f = _write(tmp_path, "[claim\n")
    assert main(["judge", str(f), "--out", str(out)]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    f = _write(tmp_path, "[[claims]]\nname = 'x'\n")
    assert main(["judge", str(f), "--out", str(out)]) == 2
    assert "claims: unknown key; allowed: [[claim]] tables" in capsys.readouterr().err
    two = EXAMPLE + EXAMPLE.replace("[[claim]]", "\n[[claim]]")
    f = _write(tmp_path, two)
    assert main(["judge", str(f), "--out", str(out)]) == 2
    assert "[[claim]] 2: name: 'fixed gain keeps 1 LSB after the drop' is also" in (
        capsys.readouterr().err
    )
    f = _write(tmp_path, EXAMPLE)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["judge", str(f), "--out", str(blocker)]) == 2
    assert "is a file; give a directory" in capsys.readouterr().err
    assert main(["judge", str(f), "--out", str(out), "--resume", "--overwrite"]) == 2
    assert "--resume and --overwrite" in capsys.readouterr().err
    assert not out.exists()


def test_declaration_details(tmp_path):
    """Integer keys draw integers; unquoted dotted keys are the same keys; a relative
    scenario path is read beside the claims file; the seed is recorded."""
    scn = (Path(__file__).parent.parent / "scenarios" / "pressure_drop.toml").read_text()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mine.toml").write_text(scn)
    f = _write(
        tmp_path,
        """\
        [[claim]]
        name = "bits"
        law = "fixed_p"
        scenario = "mine.toml"
        statistic = "within_1lsb_after_settle"
        at_least = 0.5
        conditions = 8
        seed = 7
        [claim.overrides]
        scenario.duration = 6.0
        [claim.family]
        plant.encoder_bits = [11, 13]
        """,
        "sub/claims.toml",
    )
    (c,) = parse_claims(f)
    assert c.scenario == str(tmp_path / "sub" / "mine.toml")
    assert c.overrides == {"scenario.duration": 6.0}
    assert c.statistic == Statistic("within_1lsb", "after_settle", 0)
    (fac,) = c.family.factors
    assert fac.integer and c.seed == 7 and c.declaration()["seed"] == 7
    bits = c.family.draw()["plant.encoder_bits"]
    assert all(isinstance(b, int) and 11 <= b <= 13 for b in bits) and len(set(bits)) > 1


# --------------------------------------------------------------------------- verdicts


def _claims(tmp_path: Path, body: str) -> Path:
    return _write(tmp_path, body)


FALSE_CLAIM = f"""\
[[claim]]
name = "classical P keeps 1 LSB"
law = "classical_p"
scenario = "pressure_drop"
statistic = "within_1lsb"
window = "after_event"
at_least = 0.99
conditions = 3
overrides = {SHORT}
[claim.family]
"events.0.scale" = [0.75, 0.85]
"""


def test_a_false_claim_fails_and_a_reversed_judge_would_not(tmp_path, monkeypatch):
    f = _claims(tmp_path, FALSE_CLAIM)
    (r,) = judge_file(f, tmp_path / "a")
    assert r.verdict == "FAILS"
    assert r.judgement.nominal["side"] == "fail" and r.judgement.family["k"] == 0
    # the mutant: every comparison reversed; the judge must then give another verdict
    real = stats.passes
    monkeypatch.setattr(stats, "passes", lambda op, v, x: not real(op, v, x))
    (m,) = judge_file(f, tmp_path / "b")
    assert m.verdict != "FAILS"


def test_the_negative_control(tmp_path):
    """A modest claim of the paper's law with a control of the law replaced by the
    classical P law: the control FAILS, so the claim's verdict stands; with a control that
    does not fail (the same law at another gamma), the claim is UNDECIDED."""
    body = f"""\
    [[claim]]
    name = "sampled P within 1 LSB half the time"
    law = "sampled_proportional"
    scenario = "pressure_drop"
    statistic = "within_1lsb"
    window = "after_settle"
    at_least = 0.5
    conditions = 3
    overrides = {SHORT}
    [claim.family]
    "events.0.scale" = [0.75, 0.85]
    [claim.control]
    law = "classical_p"

    [[claim]]
    name = "a control that is not rejected"
    law = "sampled_proportional"
    scenario = "pressure_drop"
    statistic = "within_1lsb"
    window = "after_settle"
    at_least = 0.5
    conditions = 3
    overrides = {SHORT}
    [claim.family]
    "events.0.scale" = [0.75, 0.85]
    [claim.control]
    "controller.gamma" = 0.04
    """
    a, b = judge_file(_claims(tmp_path, body), tmp_path / "out")
    assert a.control is not None and a.control.verdict == "FAILS"
    assert a.reason == "" and a.verdict == a.judgement.verdict
    # 3 conditions can show at most 0.292 of the family: never HOLDS, and said
    assert a.verdict == "UNDECIDED" and any("HOLDS needs at least 36" in n for n in a.notes)
    assert b.control is not None and b.control.verdict != "FAILS"
    assert b.verdict == "UNDECIDED" and b.reason.startswith("control not rejected")
    report = (tmp_path / "out" / "report.md").read_text()
    assert "control not rejected" in report and "### Negative control" in report


def test_resume_reuses_only_unchanged_claims(tmp_path):
    f = _claims(tmp_path, FALSE_CLAIM)
    out = tmp_path / "out"
    (r,) = judge_file(f, out)
    seen: list[str] = []
    (again,) = judge_file(f, out, resume=True, echo=seen.append)
    assert any("kept from" in s for s in seen) and again.to_json() == r.to_json()
    f.write_text(FALSE_CLAIM.replace("at_least = 0.99", "at_least = 0.98"))
    seen.clear()
    (changed,) = judge_file(f, out, resume=True, echo=seen.append)
    assert not any("kept from" in s for s in seen) and changed.key != r.key
    assert len(list((out / "claims").glob("*.json"))) == 1  # the old declaration's removed


def test_ctrl_c_keeps_finished_claims_and_resume_finishes(tmp_path):
    from conftest import ctrl_c_when

    slow = FALSE_CLAIM.replace("conditions = 3", "conditions = 64").replace(
        f"overrides = {SHORT}\n", ""
    )
    body = FALSE_CLAIM + "\n" + slow.replace("classical P keeps", "classical P (long) keeps")
    f = _claims(tmp_path, body)
    out = tmp_path / "out"
    cmd = [*_cli(), "judge", str(f), "--out", str(out)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    run, stdout, stderr = ctrl_c_when(
        cmd, lambda: any((out / "claims").glob("*.json")), delay=0.3, env=env
    )
    assert run.returncode == 130, stderr
    assert "interrupted" in stderr and "--resume" in stderr
    report = (out / "report.md").read_text()
    assert "**Interrupted** after 1 of 2 claims" in report
    assert "| classical P keeps 1 LSB | testbed observation | **FAILS**" in report
    done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr.count("kept from") == 1
    assert [ln.split(":")[0] for ln in done.stdout.splitlines()[:2]] == [
        "classical P keeps 1 LSB",
        "classical P (long) keeps 1 LSB",
    ]


def test_a_family_of_one_condition_cannot_hold(tmp_path):
    """No family: every condition is the nominal one, and runs are deterministic: the share
    is of 1 distinct condition (Clopper-Pearson [0.025, 1]), so the claim cannot HOLD however
    many conditions are asked for (a true claim, at_least 0.2 of fixed (24))."""
    f = _claims(
        tmp_path,
        f"""\
[[claim]]
name = "fixed gain, one condition forty times"
law = "fixed_p"
scenario = "pressure_drop"
statistic = "within_1lsb"
at_least = 0.2
conditions = 40
overrides = {SHORT}
""",
    )
    (r,) = judge_file(f, tmp_path / "out")
    fam = r.judgement.family
    assert (fam["k"], fam["n"], fam["drawn"]) == (1, 1, 40)
    assert r.judgement.nominal["side"] == "pass"
    assert r.verdict == "UNDECIDED"


def test_too_short_a_window_has_no_interval_and_is_undecided():
    """Fewer than 11 instants (arch's least for a block length): no interval, no crash."""
    x = np.r_[np.ones(6), np.zeros(2)].reshape(-1, 1)
    iv = stats.share_interval(x, "at_least")
    assert iv.value == 0.75 and math.isnan(iv.lo) and math.isnan(iv.hi)
    assert stats.bootstrap_interval(x, lambda d: float(d.mean())).n == 8


def test_the_plant_terms_claims_file_declares_each_term_as_a_row():
    """scenarios/claims/plant_terms.toml (section 4's supply-drop claim with each of the
    plant's terms on and off) parses, and its "terms off" rows are TERMS_OFF exactly."""
    from rimp_arm.model import MODELS_DIR
    from rimp_arm.plants.hydraulic.model import TERMS_OFF
    from rimp_arm.studies.claims.declare import parse_claims

    path = MODELS_DIR.parent / "scenarios" / "claims" / "plant_terms.toml"
    claims = parse_claims(path)
    assert len(claims) == 7 and all(c.family.conditions == 36 for c in claims)
    off = {f"plant.{k}": v for k, v in TERMS_OFF.items()}
    rows = [c for c in claims if c.name.endswith("plant terms off")]
    assert len(rows) == 2 and all(dict(c.overrides) == off for c in rows)
    defaults = [c for c in claims if "(default)" in c.name]
    assert len(defaults) == 2 and all(not c.overrides for c in defaults)


# --- the boundaries a mutation run found untested (benchmarks/mutate_judges.py) ----------


def test_thresholds_and_shares_are_met_at_equality():
    from rimp_arm.studies.claims import stats

    assert stats.passes("at_most", 0.5, 0.5) and stats.passes("at_least", 0.5, 0.5)
    assert not stats.passes("at_most", 0.5000001, 0.5)
    # "at or above" the declared share passes; a share interval ending at it does not fail
    assert stats.family_side(0.9, 1.0, 0.9) == "pass"
    assert stats.family_side(0.5, 0.9, 0.9) == "straddle"
    assert stats.family_side(0.5, 0.8999, 0.9) == "fail"
    # a threshold of 0: the margin is FAR itself
    assert stats.side_without_interval("at_most", -0.3, 0.0) == "pass"
    assert stats.side_without_interval("at_most", -0.2, 0.0) == "straddle"
    # n passes in n conditions: the lower bound is (alpha/2)^(1/n), below 1 and rising in n
    assert stats.most_conditions_show(36) == pytest.approx(0.025 ** (1 / 36))
    assert stats.most_conditions_show(36) < 1.0
    assert stats.most_conditions_show(36) == pytest.approx(stats.clopper_pearson(36, 36)[0])


def test_the_worst_joint_needs_every_joint():
    from rimp_arm.studies.claims.judge import worst

    assert worst("at_least", [0.9, 0.8, 0.95]) == (0.8, 1)
    assert np.isnan(worst("at_least", [0.9, float("nan"), 0.95])[0])  # one joint without a figure
    assert np.isnan(worst("at_least", [])[0])


def test_the_after_settle_window_needs_min_samples_instants():
    """As the engine (`Metrics.metrics`: fewer than MIN_SAMPLES instants after settle, no
    window): exactly MIN_SAMPLES instants after [metrics].settle are a window, one fewer none."""
    from types import SimpleNamespace

    from rimp_arm.config.scenario import MIN_SAMPLES
    from rimp_arm.studies.claims.judge import window_mask

    t = np.round(np.arange(1, 21) * 0.05, 10)
    stat = SimpleNamespace(window="after_settle", event=0)
    for n, want in ((MIN_SAMPLES, MIN_SAMPLES), (MIN_SAMPLES - 1, 0)):
        scn = {"metrics": {"settle": float(t[-n - 1]), "window": 2.0}, "events": []}
        assert window_mask(stat, t, scn).sum() == want


def test_the_event_windows_and_within_one_lsb_include_their_bounds():
    from types import SimpleNamespace

    from rimp_arm.studies.claims.judge import per_joint, window_mask

    t = np.round(np.arange(1, 201) * 0.05, 10)
    scn = {"metrics": {"settle": 1.0, "window": 2.0}, "events": [{"t": 5.0}]}
    before = window_mask(SimpleNamespace(window="before_event", event=0), t, scn)
    after = window_mask(SimpleNamespace(window="after_event", event=0), t, scn)
    assert t[before][0] == pytest.approx(3.05) and t[before][-1] == pytest.approx(5.0)
    assert t[after][0] == pytest.approx(5.05) and t[after][-1] == pytest.approx(7.0)
    settle = window_mask(SimpleNamespace(window="after_settle", event=0), t, scn)
    assert t[settle][0] == pytest.approx(1.05)  # the instant at settle itself is out
    x = np.array([[1.0], [-1.0], [1.0001], [0.0]])  # |e| = 1 is within 1 LSB
    for window in ("run", "after_event"):
        stat = SimpleNamespace(window=window, metric="within_1lsb")
        assert per_joint(stat, x) == [0.75]


def test_a_span_window_is_open_below_and_closed_above():
    """window = [t0, t1]: the instants t0 < t_k <= t1, the convention of the event windows."""
    from types import SimpleNamespace

    from rimp_arm.studies.claims.judge import window_mask

    t = np.round(np.arange(0, 101) * 0.05, 9)  # 0 .. 5 s
    scn = {"metrics": {"settle": 1.0, "window": 2.0}, "events": []}
    sel = window_mask(SimpleNamespace(window=(1.0, 2.0), event=0), t, scn)
    assert sel.sum() == 20 and not sel[t == 1.0].any() and sel[t == 2.0].all()
    assert t[sel].min() == pytest.approx(1.05) and t[sel].max() == pytest.approx(2.0)
