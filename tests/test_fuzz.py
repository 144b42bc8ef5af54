"""Fuzzing the CLI with hypothesis: generated --set values and mutated scenario files never
give a traceback; input invalid by construction exits 2 with a message. A few hundred
cases here (derandomized, so CI sees the same ones); `python benchmarks/fuzz_cli.py N`
runs thousands."""

import pytest
from _fuzz import exit_problem, file_case, run_cli, set_case
from hypothesis import HealthCheck, given, settings

FUZZ = settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.mark.slow
@FUZZ
@given(case=set_case())
def test_set_values_never_traceback(case):
    argv, invalid = case
    code, err = run_cli(argv)
    assert "Traceback" not in err, (argv, err)
    key = argv[-1].split("=", 1)[0]
    assert exit_problem(code, err, invalid, key) is None, (argv, code, err)


@pytest.mark.slow
@FUZZ
@given(data=pytest.importorskip("hypothesis.strategies").data())
def test_mutated_files_never_traceback(data, tmp_path):
    argv, invalid = data.draw(file_case(tmp_path))
    code, err = run_cli(argv)
    assert "Traceback" not in err, (argv, err)
    assert exit_problem(code, err, invalid) is None, (argv, code, err)


def test_exit_statement_can_fail():
    """Negative controls of the exit statement the fuzz tests check."""
    assert exit_problem(0, "", invalid=True) is not None
    assert exit_problem(2, "some text", invalid=False) is not None
    assert exit_problem(2, "rimp-arm: error: [plant].x: bad", False, "reference.speed") is not None
    assert exit_problem(1, "", invalid=False) is not None
    assert exit_problem(0, "rimp-arm: tracking lost", invalid=False) is not None
    assert exit_problem(-1, "ValueError: x", invalid=False) is not None
    assert exit_problem(1, "rimp-arm: diverged: ...", invalid=False) is None
    assert (
        exit_problem(2, "rimp-arm: error: --set reference.speed=x", True, "reference.speed") is None
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--set", "reference.speed=1e300"], "--set reference.speed=1e+300"),
        (["--set", "scenario.duration=0.001"], "at least 4 samples"),
        (["--set", "plant.supply_pressure=1"], "up to the relief valve setting"),
        (["--set", "plant.payload_mass=1e6"], "x the rated 40 kg"),
        (["--set", "plant.payload_mass=1e-300"], "[plant].payload_mass"),
        (["--set", 'controller.name=["fixed_p"]'], "[controller].name: must be"),
        (["--set", "reference.start=[1e300,0,0]"], "each within +-10"),
        (["--set", "metrics.settle=20", "--set", "scenario.duration=1"], None),
        (["--metrics", "/proc/nope/m.json"], "cannot write in /proc/nope"),
        (["--mcap", "/tmp"], "is a directory"),
        (["--mcap", "/tmp/rimp_same.x", "--rrd", "/tmp/rimp_same.x"], "the same file as"),
        (["--set", "reference.speed=0.5x"], "not a TOML value"),
    ],
)
def test_reproducing_examples_of_the_issue(argv, message):
    """The examples of the hardening issue: each a clear error (exit 2) or, for a settle
    beyond the run, n/a instead of a percentage (exit 0)."""
    code, err = run_cli(["run", "painting_line", "--quiet", *argv])
    if message is None:
        assert code == 0, err
    else:
        assert code == 2 and message in err, (code, err)


def test_rrd_must_be_a_rerun_recording(tmp_path):
    """Issue 22: `--rrd run.mcap` was accepted and then `view` refused the file. Now exit 2
    before the run, naming --rrd and what is allowed; the negative control, a .rrd path,
    runs and writes the recording."""
    argv = ["run", "painting_line", "--quiet", "--set", "scenario.duration=0.5", "--rrd"]
    code, err = run_cli([*argv, str(tmp_path / "run.mcap")])
    assert code == 2 and "--rrd" in err and "ending in .rrd" in err, (code, err)
    assert not (tmp_path / "run.mcap").exists()
    code, err = run_cli([*argv, str(tmp_path / "run.rrd")])
    assert code == 0 and (tmp_path / "run.rrd").stat().st_size > 0, (code, err)
