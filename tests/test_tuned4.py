"""`rimp-arm reproduce --section 4 --tuned` (rimp_arm/studies/tuned4.py): every law of
section 4 run in every condition with the gains its tuning found, the literal-sign forms
with those of their direction-aware form, the claims judged again, and each tuning and run
kept for a resume. The tuning itself is `rimp-arm tune` (tests/test_tune.py); here a fixed
point stands in for it, and the runs are real 7.5 s runs."""

from __future__ import annotations

import pytest

from rimp_arm.engine.runner import load_for_run, run_scenario
from rimp_arm.studies import cluster, tuned4
from rimp_arm.studies import section4 as rep
from rimp_arm.studies import tune as T

SHORT = {"scenario.duration": 7.5}  # past the last event (7 s)
POINTS = {
    "classical_p": {"k": 1.5},
    "fixed_p": {"kp": 2.0},
    "sampled_velocity_profile": {"kp": 1.0, "gamma": 0.05},
    "sampled_proportional": {"kp": 0.8, "gamma": 0.2},
    "sampled_table": {"kp": 1.0, "alpha": 0.1},
}


@pytest.fixture
def short(monkeypatch):
    """Real runs of 7.5 s, and the tuning replaced by POINTS; `tuned` records each law
    tuned and each run ("run")."""
    tuned: list[str] = []

    def fake_tune(out, ctrl, quick, workers, echo):
        tuned.append(ctrl)
        return T.TuneResult(POINTS[ctrl], 0.9, {}, 8, 0.1)

    def run(scenario, controller, params, quick, extra=None):
        tuned.append("run")
        over = {f"controller.{k}": v for k, v in params.items()} | SHORT | (extra or {})
        return run_scenario(load_for_run(scenario, over, controller))

    monkeypatch.setattr(tuned4, "_tune_law", fake_tune)
    monkeypatch.setattr(rep, "quick_overrides", lambda quick: dict(SHORT))
    monkeypatch.setattr(rep, "_run", run)
    return tuned


@pytest.mark.slow
def test_every_law_runs_with_its_tuned_gains_and_a_resume_keeps_them(short, tmp_path):
    store = cluster.JobStore(tmp_path / "jobs")
    res = tuned4.run_tuned(tmp_path, True, 0, lambda s: None, store)
    laws = [ctrl for _, ctrl in tuned4.tuned_laws()]
    assert [c for c in short if c != "run"] == laws  # every paper-form law tuned, once
    assert short.count("run") == len(rep.LAWS) * len(rep.CONDITIONS)  # 8 laws x 5 conditions
    assert len(res["claims"]) == 5 and set(res["metrics"]) == set(rep.CONDITIONS)

    # the fixed gain's tuned run is the plant's per-joint K_p times 2, on that scenario
    nominal = T.defaults("pressure_drop", "fixed_p", SHORT)["kp"]
    over = {**SHORT, "controller.kp": [2 * k for k in nominal]}
    direct = run_scenario(load_for_run("pressure_drop", over, "fixed_p")).metrics
    assert res["metrics"]["pressure -20%"]["fixed-gain (24)"]["joints"] == direct["joints"]
    # the literal-sign form of (ii) runs with (ii)'s tuned gains and its own sign
    nominal = T.defaults("painting_line", "sampled_proportional", SHORT)["kp"]
    over = {
        **SHORT,
        "controller.kp": [0.8 * k for k in nominal],
        "controller.gamma": 0.2,
        "controller.literal_sign": True,
    }
    direct = run_scenario(load_for_run("painting_line", over, "sampled_proportional")).metrics
    assert res["metrics"]["nominal"]["(ii) literal sign"]["joints"] == direct["joints"]
    # negative control: the default run of the law differs, so the gains reached the runs
    default = run_scenario(load_for_run("pressure_drop", SHORT, "fixed_p")).metrics
    assert res["metrics"]["pressure -20%"]["fixed-gain (24)"]["joints"] != default["joints"]

    lines = tuned4.tuned_lines(res, res, True)
    assert "| fixed-gain (24) | kp = 2 x default |" in "\n".join(lines)
    assert sum(ln.startswith("- **") for ln in lines) == 5

    # a resume from the kept jobs tunes and runs nothing again, and gives the same figures
    short.clear()
    again = tuned4.run_tuned(tmp_path, True, 0, lambda s: None, cluster.JobStore(store.folder))
    assert short == [] and again == res
