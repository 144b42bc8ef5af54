"""`rimp-arm reproduce` like `run` and `sweep`: each finished job kept in --out/jobs as it
completes, an interrupt leaves a report of what finished (marked interrupted, exit 130, no
half-written file), --resume runs only the rest and gives the uninterrupted report, an --out
with an earlier reproduce is refused unless --resume or --overwrite, every check comes
before any work, and progress is plain lines off a terminal.

The fast tests drive the real machinery (the job store, the interrupted report, the
checks, the CLI) with a small section of real short runs in place of the paper's; the slow
one interrupts a real `reproduce --section 4 --quick` with SIGINT."""

from __future__ import annotations

import contextlib
import io
import json
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ctrl_c_when

from rimp_arm import cli
from rimp_arm.engine.runner import load_for_run, run_scenario
from rimp_arm.studies import cluster
from rimp_arm.studies import reproduce as rep

WALL = ("wall_time_s", "real_time_factor", "sim_seconds_per_wall_second")
LAWS = ("fixed_p", "sampled_proportional", "classical_p", "sampled_velocity_profile")
CALLS: list[str] = []
STOP_AT: list[int | None] = [None]  # the job (1-based) that an injected Ctrl-C stops


def _short_run(law: str):
    """A real 2 s painting run; the STOP_AT-th call is interrupted as Ctrl-C would be."""
    CALLS.append(law)
    if STOP_AT[0] is not None and len(CALLS) == STOP_AT[0]:
        raise KeyboardInterrupt  # what rimp_arm.signals.Interrupted raises on SIGINT
    return run_scenario(load_for_run("painting_line", {"scenario.duration": 2.0}, law))


def _small_section(st) -> None:
    """A section of four real runs through run_jobs and the study's store, judged and
    written as the real ones are (numbers in full precision: any change shows)."""
    jobs = {("painting", law): (_short_run, law) for law in LAWS}
    done = cluster.run_jobs(jobs, st.workers, st.store, rep.GROUPS["4"][0], st.progress)
    rows = [
        f"- {rep._label(k)}: within {r.metrics['joints']['waist']['within_1lsb']!r}, "
        f"tool {r.metrics['tool_path_rms_mm']!r} mm"
        for k, r in done.items()
    ]
    st.lines += ["# small section", "", *rows, ""]
    st.blob["results"] = {rep._label(k): r.metrics for k, r in done.items()}
    st.summary += rows


@pytest.fixture
def small(monkeypatch):
    monkeypatch.setattr(rep, "SECTIONS", {"4": _small_section})
    CALLS.clear()
    STOP_AT[0] = None
    yield
    STOP_AT[0] = None


def _main(*argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["reproduce", "--section", "4", "--quiet", *argv])
    return code, err.getvalue()


def _report(out: Path) -> str:
    return (out / "report.md").read_text().replace(str(out), "OUT")


def _metrics(out: Path):
    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items() if k not in WALL}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    return clean(json.loads((out / "metrics.json").read_text()))


def _no_half_files(out: Path) -> None:
    """No temporary file left, every kept job loads."""
    assert not [p for p in out.rglob(".*") if p.is_file()], list(out.rglob(".*"))
    for p in (out / "jobs").glob("*.pkl"):
        with open(p, "rb") as f:
            pickle.load(f)


def _interrupted(out: Path, at: int, *more: str) -> None:
    """A reproduce into `out` stopped by Ctrl-C in its `at`-th run."""
    CALLS.clear()
    STOP_AT[0] = at
    code, err = _main("--out", str(out), *more)
    STOP_AT[0] = None
    assert code == 130 and "interrupted" in err and "--resume runs the rest" in err, err


def test_an_interrupted_tuned_run_lists_the_tunings_not_started(small, tmp_path):
    """With --tuned, the section-4 tunings and tuned runs are parts of the section: an
    interrupt before them lists them as not started (without --tuned they are not listed,
    the test below)."""
    _interrupted(tmp_path / "out", 2, "--tuned")
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| section 4 tuning | not started |" in report
    assert "| section 4 tuned runs | not started |" in report


def test_interrupted_then_resumed_gives_the_uninterrupted_report(small, tmp_path):
    """Ctrl-C in the third of four runs: exit 130, the two finished runs kept and reported
    (marked interrupted); the same --out again is refused; --resume runs only the two others
    and writes the uninterrupted report byte for byte (and its metrics, wall clock aside),
    then lets the kept runs go. Negative control: a kept job replaced by another's result
    changes the resumed report, so the report does come from what was kept."""
    fresh, out, swapped = tmp_path / "fresh", tmp_path / "out", tmp_path / "swapped"
    assert _main("--out", str(fresh)) == (0, "")
    assert len(CALLS) == 4 and not (fresh / "jobs").exists()

    _interrupted(out, 3)
    assert len(list((out / "jobs").glob("*.pkl"))) == 2
    _no_half_files(out)
    report = (out / "report.md").read_text()
    assert "**Interrupted**" in report and "| section 4 | 2 of 4 |" in report
    assert "| section 4 | painting / fixed_p |" in report and "small section" not in report
    assert "tuning" not in report  # what only --tuned runs is not listed as "not started"
    blob = json.loads((out / "metrics.json").read_text())
    assert blob["interrupted"] is True and len(blob["finished"]["section 4"]) == 2
    assert json.loads((out / "reproduce.json").read_text())["state"] == "interrupted"
    shutil.copytree(out, swapped)

    code, err = _main("--out", str(out))
    assert code == 2 and "holds an earlier reproduce (interrupted)" in err, err

    CALLS.clear()
    assert _main("--out", str(out), "--resume") == (0, "")
    assert CALLS == list(LAWS[2:])  # only what had not finished
    assert _report(out) == _report(fresh)
    assert _metrics(out) == _metrics(fresh)
    assert not (out / "jobs").exists()
    _no_half_files(out)

    kept = sorted((swapped / "jobs").glob("*.pkl"))
    kept[0].write_bytes(kept[1].read_bytes())  # the negative control
    assert _main("--out", str(swapped), "--resume") == (0, "")
    assert _report(swapped) != _report(fresh)


def test_an_unreadable_kept_job_runs_again(small, tmp_path):
    """A kept file that does not load (a crash of the disk, another layout) is run again,
    not trusted; the report is the uninterrupted one (the jobs are deterministic)."""
    fresh, out = tmp_path / "fresh", tmp_path / "out"
    assert _main("--out", str(fresh)) == (0, "")
    _interrupted(out, 4)
    sorted((out / "jobs").glob("*.pkl"))[1].write_bytes(b"not a pickle")
    CALLS.clear()
    assert _main("--out", str(out), "--resume") == (0, "")
    assert len(CALLS) == 2 and _report(out) == _report(fresh)


def test_resume_needs_the_same_options_and_overwrite_starts_afresh(small, tmp_path):
    """--resume with other options is refused; of a finished reproduce it runs nothing
    (the report stands); --overwrite runs everything anew."""
    out = tmp_path / "out"
    assert _main("--out", str(out)) == (0, "")
    before = _report(out)
    code, err = _main("--out", str(out), "--resume", "--quick")
    assert code == 2 and "holds a reproduce run with --section 4" in err, err
    CALLS.clear()
    assert _main("--out", str(out), "--resume") == (0, "")
    assert CALLS == [] and _report(out) == before
    assert _main("--out", str(out), "--overwrite") == (0, "")
    assert CALLS == list(LAWS) and _report(out) == before


def _no_work(st) -> None:
    raise AssertionError("a section ran")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "-3"], "--workers -3: must be an integer >= 0"),
        (["--out", "FILE"], "is a file; give a directory"),
        (["--out", "FILE/sub"], "is a file, not a directory"),
        (["--out", "/proc/rimp-arm-test"], "cannot write in /proc"),
        (["--tuned", "--section", "map"], "--tuned: tunes the laws of sections 3 and 4"),
        (["--resume", "--overwrite"], "--resume and --overwrite: give one"),
        (["--out", "EARLIER"], "holds an earlier reproduce (finished); give --resume"),
    ],
)
def test_bad_input_exits_2_before_any_work(argv, message, monkeypatch, tmp_path):
    """Each refused with exit 2 and a message naming the option, before any section runs
    and before --out is made."""
    monkeypatch.setattr(rep, "SECTIONS", {"4": _no_work, "map": _no_work})
    (tmp_path / "FILE").write_text("not a folder")
    (tmp_path / "EARLIER").mkdir()
    (tmp_path / "EARLIER" / "report.md").write_text("an earlier report")
    argv = [str(tmp_path / a) if a in ("FILE", "FILE/sub", "EARLIER") else a for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "new")]
    code, err = _main(*argv)
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "new").exists()
    assert (tmp_path / "EARLIER" / "report.md").read_text() == "an earlier report"


def test_the_checks_do_let_a_good_command_through(monkeypatch, tmp_path):
    """Negative control of the test above: with good input the same patched section is
    reached (so "no section ran" there means the check stopped it)."""
    monkeypatch.setattr(rep, "SECTIONS", {"4": _no_work})
    code, err = _main("--out", str(tmp_path / "new"), "--workers", "0")
    assert code == 1 and "a section ran" in err, err


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("tty", [False, True])
def test_progress_is_plain_lines_off_a_terminal(tty, monkeypatch):
    """Off a terminal (a log file, a pipe): tqdm's status as whole lines, no carriage
    return; on a terminal (the negative control) tqdm's bar, which redraws with them."""
    err = _Terminal() if tty else io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    bar = cluster.Progress(20, "section 4", done=2)
    for _ in range(18):
        bar.update()
    bar.close()
    text = err.getvalue()
    assert "20/20" in text
    if tty:
        assert "\r" in text
    else:
        lines = text.splitlines()
        assert "\r" not in text and lines[0].startswith("section 4:") and "3/20" in lines[0]
        assert 5 <= len(lines) <= 11  # the first, then every 10%


@pytest.mark.slow
@pytest.mark.parametrize(
    ("section", "kept", "at_least", "npng"),
    [("4", "jobs/*.pkl", 10, 5), ("map", "boundary/parts/chunk-*.parquet", 2, 1)],
)
def test_sigint_then_resume_gives_the_uninterrupted_report(section, kept, at_least, npng, tmp_path):
    """A real section (--quick): section 4 (58 jobs in this process) or the map (the
    sweep's chunks on its Dask cluster). SIGINT to the process group, as a terminal's
    Ctrl-C, once some are kept: exit 130, a report marked interrupted, no half-written file;
    --resume gives report.md and the PNGs of an uninterrupted run byte for byte, and its
    metrics but the wall clock."""
    base = [sys.executable, "-m", "rimp_arm", "reproduce", "--section", section, "--quick"]
    fresh, out = tmp_path / "fresh", tmp_path / "out"
    p = subprocess.run([*base, "--quiet", "--out", str(fresh)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    run, _, err = ctrl_c_when(
        [*base, "--out", str(out)], lambda: len(list(out.glob(kept))) >= at_least
    )
    assert run.returncode == 130 and "SIGINT: interrupted" in err, err
    assert "Traceback" not in err and "\r" not in err
    assert "**Interrupted**" in (out / "report.md").read_text()
    _no_half_files(out)
    p = subprocess.run([*base, "--quiet", "--resume", "--out", str(out)], capture_output=True)
    assert p.returncode == 0, p.stderr
    assert _report(out) == _report(fresh)
    assert _metrics(out) == _metrics(fresh)
    pngs = sorted(f.name for f in fresh.glob("*.png"))
    assert len(pngs) == npng and pngs == sorted(f.name for f in out.glob("*.png"))
    assert all((out / n).read_bytes() == (fresh / n).read_bytes() for n in pngs)


def test_section_3_tunings_are_kept_per_law(tmp_path, monkeypatch):
    """`--tuned`: each law's tuning is kept as it finishes; interrupted in the third, the
    resume tunes only the third and the rest, and gives the uninterrupted table."""
    from rimp_arm.studies import reproduce3 as r3
    from rimp_arm.studies.tune import TuneResult

    tuned: list[str] = []

    def fake_tune(out, label, quick, mismatch, workers, echo):
        tuned.append(label)
        if STOP_AT[0] is not None and len(tuned) == STOP_AT[0]:
            raise KeyboardInterrupt
        table = {s: {"default": 10.0 + len(label), "tuned": 5.0} for s in r3.TUNE_TRAIN}
        table |= {s: {"default": 11.0, "tuned": 6.0} for s in r3.TUNE_HELDOUT}
        return TuneResult({"gamma": 0.01 * len(label)}, 5.0, table, 8, 0.1)

    monkeypatch.setattr(r3, "_tune_law", fake_tune)
    fresh = r3.tuned_laws(tmp_path / "a", True, 0.5, 0, print)
    store = cluster.JobStore(tmp_path / "jobs")
    tuned.clear()
    STOP_AT[0] = 3
    try:
        with pytest.raises(KeyboardInterrupt):
            r3.tuned_laws(tmp_path / "b", True, 0.5, 0, print, store)
    finally:
        STOP_AT[0] = None
    assert len(store.finished["section 3 tuning"]) == 2
    tuned.clear()
    again = r3.tuned_laws(tmp_path / "b", True, 0.5, 0, print, cluster.JobStore(store.folder))
    assert tuned == r3.ADAPTIVE[2:] and again == fresh
    tuned.clear()
    r3.tuned_laws(tmp_path / "b", True, 0.3, 0, print, cluster.JobStore(store.folder))
    assert tuned == r3.ADAPTIVE  # negative control: another mismatch keeps nothing


def test_tuned_c2_keeps_each_law_and_judges_the_tuned_figures(tmp_path, monkeypatch):
    """(c') at equal tuning effort: each law's tuning is kept as it finishes (a resume tunes
    none again), every law of (c') is tuned, the baselines included, and the claim is
    judged on the held-out figures."""
    from rimp_arm.studies import reproduce3 as r3
    from rimp_arm.studies.tune import TuneResult

    tuned: list[str] = []

    def fake_tune(out, label, quick, mismatch, workers, echo):
        tuned.append(label)
        v = 0.3 if label == "computed torque" else (0.35 if label in r3.ADAPTIVE[:1] else 5.0)
        table = {s: {"default": 9.0, "tuned": v} for s in (*r3.TUNE_TRAIN, r3.C2_HELDOUT)}
        return TuneResult({"x": 1.0}, v, table, 8, 0.1)

    monkeypatch.setattr(r3, "_tune_c2", fake_tune)
    store = cluster.JobStore(tmp_path / "jobs")
    lines, blob = r3.tuned_c2(tmp_path, True, 0.5, 0, print, store)
    assert tuned == [*r3.ADAPTIVE, *r3.C2_BASELINES]
    assert blob["claim"]["holds"]  # 0.35 <= 1.25 x 0.3
    assert "(c') at equal tuning effort" in "\n".join(lines)
    tuned.clear()
    again = r3.tuned_c2(tmp_path, True, 0.5, 0, print, cluster.JobStore(store.folder))
    assert tuned == [] and again == (lines, blob)
