"""`rimp-arm tune` (rimp_arm/studies/tune.py): the study Optuna stores, the batched
evaluation against single runs, the tuned [controller] table, and bad input refused before
any work."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import optuna
import pytest

from rimp_arm.engine.runner import load_for_run, run_scenario
from rimp_arm.errors import ScenarioError
from rimp_arm.studies import tune as T

SHORT = {"scenario.duration": 1.5}
SWING = "electric_waist_swing"


def test_batched_trials_score_as_their_single_runs():
    trials = [{"gamma": 0.05}, {"gamma": 2.0}]
    batched = T.evaluate(SWING, "mrac_spr", SHORT, trials, "rms_e")
    single = [
        T.score(
            run_scenario(load_for_run(SWING, {**SHORT, "controller.gamma": g}, "mrac_spr")), "rms_e"
        )
        for g in (0.05, 2.0)
    ]
    assert batched == single
    assert batched[0] != batched[1]  # the parameter reached the law


@pytest.mark.slow
@pytest.mark.parametrize("sampler, law", [("tpe", "mrac_spr"), ("cmaes", "mrac_dubowsky")])
def test_tune_stores_the_study_and_writes_the_tuned_law(tmp_path, sampler, law):
    space = T.parse_space(law, [])
    res = T.tune(
        law,
        [SWING],
        ["electric_painting_line"],
        "rms_e",
        space,
        tmp_path,
        trials=4,
        batch=2,
        sampler=sampler,
        overrides=SHORT,
        echo=lambda s: None,
    )
    study = optuna.load_study(study_name=f"{law}-rms_e", storage=f"sqlite:///{tmp_path}/study.db")
    values = [t.value for t in study.trials]
    assert len(values) == 4 and res.best_value == min(values)
    # the best trial re-run alone (its own Batch) scores what the study recorded
    assert res.table[SWING]["tuned"] == res.best_value
    for s in space:
        assert s.lo <= res.best[s.key] <= s.hi
    T.write_outputs(
        tmp_path,
        law,
        res,
        {
            "train": [SWING],
            "objective": "rms_e",
            "batch": 2,
            "sampler": sampler,
            "seed": 0,
            "space": space,
        },
    )
    table = tomllib.loads((tmp_path / "tuned.toml").read_text())["controller"]
    assert table["name"] == law and {s.key for s in space} <= set(table)
    load_for_run(SWING, {f"controller.{k}": v for k, v in table.items()}, None)  # valid
    assert "| electric_painting_line | held out |" in (tmp_path / "summary.md").read_text()


def test_search_space_errors_name_the_key_and_what_is_allowed():
    assert [s.key for s in T.parse_space("mrac_dubowsky", [])] == ["q0", "q1"]
    assert T.parse_space("mrac_spr", ["gamma=0.1:1"])[0] == T.Space("gamma", 0.1, 1.0, False)
    for item, words in [
        ("nope=1:2", "allowed: a"),
        ("gamma=2:1", "lo < hi"),
        ("gamma=0:1:log", "lo > 0"),
        ("gamma=1:2:lin", "lo:hi:log"),
        ("tachometer=0:1", "not a number parameter"),
    ]:
        with pytest.raises(ScenarioError, match=words):
            T.parse_space("mrac_spr", [item])
    with pytest.raises(ScenarioError, match="declares no tunable parameter"):
        T.parse_space("pd_fixed", [])  # a fixed law: nothing declared


def test_rms_e_needs_a_reference_model():
    r = run_scenario(load_for_run(SWING, SHORT, "computed_torque"))
    with pytest.raises(ScenarioError, match="no reference model"):
        T.score(r, "rms_e")
    assert T.score(r, "tool_mm") == r.metrics["tool_path_rms_mm"]


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "rimp_arm", "tune", *args], capture_output=True, text=True
    )


@pytest.mark.slow
def test_cli_refuses_before_any_work(tmp_path):
    p = _cli("nosuchlaw", "--train", SWING, "--out", str(tmp_path / "a"))
    assert p.returncode == 2 and "unknown controller" in p.stderr and "mrac_spr" in p.stderr
    p = _cli("mrac_spr", "--train", "nosuch_scenario", "--out", str(tmp_path / "a"))
    assert p.returncode == 2 and "nosuch_scenario" in p.stderr
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "study.db").write_text("")
    p = _cli("mrac_spr", "--train", SWING, "--out", str(tmp_path / "b"))
    assert p.returncode == 2 and "--resume" in p.stderr
    assert "Traceback" not in p.stderr


def test_the_first_trial_is_the_default(tmp_path):
    space = T.parse_space("mrac_sensitivity", [])
    assert T.default_point("mrac_sensitivity", space) == {"c": 1000.0}
    assert T.default_point("mrac_spr", T.parse_space("mrac_spr", [])) == {"gamma": 0.3}
    res = T.tune("mrac_sensitivity", [SWING], [], "rms_e", space, tmp_path, trials=1,
                 batch=1, overrides=SHORT, echo=lambda s: None)  # fmt: skip
    assert res.best == {"c": 1000.0}
    assert res.table[SWING]["tuned"] == res.table[SWING]["default"] == res.best_value


@pytest.mark.slow
def test_a_study_on_a_hand_started_cluster_equals_one_run_here(tmp_path):
    """--scheduler: the trials' batches run on an existing Dask cluster's workers, with the
    same study as in this process (each job deterministic); --workers with it is refused."""
    from dask.distributed import LocalCluster

    space = T.parse_space("sampled_proportional", [])
    over = {"scenario.duration": 3.0, "events.0.t": 1.5}
    args = ("sampled_proportional", ["pressure_drop"], [], "within_1lsb", space)
    here = T.tune(*args, tmp_path / "here", trials=4, batch=2, overrides=over, echo=lambda s: 0)
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    ) as c:  # fmt: skip
        there = T.tune(
            *args, tmp_path / "there", trials=4, batch=2, overrides=over, echo=lambda s: 0,
            scheduler=c.scheduler_address,
        )  # fmt: skip
        ran = set(c.scheduler.task_prefixes)  # the jobs did run on the cluster
        p = _cli("sampled_proportional", "--train", "pressure_drop", "--scheduler",
                 c.scheduler_address, "--workers", "2", "--out", str(tmp_path / "x"))  # fmt: skip
    assert any("evaluate" in k for k in ran), ran
    assert (there.best, there.table) == (here.best, here.table)
    assert p.returncode == 2 and "with --scheduler the cluster's own" in p.stderr


def test_a_gain_is_tuned_as_a_factor_on_the_plants_own_value(tmp_path):
    """Section 4's gains follow the plant (K_p = 1/g per joint): tuning searches a factor
    on them, so the joints keep their ratios. Factor 1.2 in a Batch scores as a single run
    with 1.2 x the plant's per-joint K_p, factor 1 as the default run; the tuned table
    holds the per-joint values."""
    law, scn, short = "fixed_p", "painting_line", {"scenario.duration": 2.0}
    space = T.declared_space(law)
    assert space == [T.Space("kp", 0.25, 4.0, True, scale=True)]
    assert [s.key for s in T.declared_space("sampled_proportional")] == ["kp", "gamma"]
    assert T.default_point(law, space) == {"kp": 1.0}
    nominal = T.defaults(scn, law, short)["kp"]
    assert nominal != pytest.approx([0.72, 0.87, 0.79])  # the plant's figures, not the fallback
    batched = T.evaluate(scn, law, short, [{"kp": 1.2}, {"kp": 1.0}], "within_1lsb", space)
    twice = load_for_run(scn, {**short, "controller.kp": [1.2 * k for k in nominal]}, law)
    assert batched[0] == T.score(run_scenario(twice), "within_1lsb")
    assert batched[1] == T.score(run_scenario(load_for_run(scn, short, law)), "within_1lsb")
    assert batched[0] != batched[1]  # negative control: the factor reached the law
    # without `space` the value is taken as one K_p for every joint: another score
    assert T.evaluate(scn, law, short, [{"kp": 1.2}], "within_1lsb")[0] != batched[0]
    res = T.TuneResult({"kp": 1.2}, batched[0], {}, 1, 0.0)
    args = {"train": [scn], "objective": "within_1lsb", "batch": 1, "sampler": "tpe"}
    T.write_outputs(tmp_path, law, res, {**args, "seed": 0, "space": space, "overrides": short})
    table = tomllib.loads((tmp_path / "tuned.toml").read_text())["controller"]
    assert table["kp"] == pytest.approx([1.2 * k for k in nominal])
    assert "kp x its default in [0.25, 4] (log)" in (tmp_path / "summary.md").read_text()
