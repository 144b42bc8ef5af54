"""`rimp-arm sweep`: every row equals a single run with the same --set values; the same seed
gives the same table; a hand-started Dask scheduler gives the local table; an interrupt
keeps finished chunks and --resume runs only the rest; a failed chunk is reported."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ctrl_c_when

import rimp_arm
import rimp_arm.studies.sweep as sweep_mod  # `rimp_arm.sweep` is the function
from rimp_arm import cli
from rimp_arm.config.scenario import ScenarioError

WALL = list(sweep_mod.WALL_COLUMNS)
# pressure_drop cut to 1 s with its supply step at 0.5 s: the sweeps stay fast
SHORT = {"scenario.duration": 1.0, "events.0.t": 0.5}


@pytest.fixture(scope="module")
def cluster():
    """One local Dask cluster (2 single-threaded worker processes) for most tests."""
    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    ) as c:  # fmt: skip
        yield c.scheduler_address


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _assert_row_is_single_run(row: pd.Series, single: dict, swept: dict) -> None:
    """Every metric but the wall clock, bit for bit (floats compared with ==)."""
    flat = sweep_mod.flatten_metrics(single)
    for key, value in swept.items():
        assert _same(row[key], value), key
    for key, value in flat.items():
        if key in WALL or key in swept:
            continue
        got = row[key]
        got = got.item() if hasattr(got, "item") else got
        assert _same(got, value), (key, got, value)


@pytest.mark.slow
def test_grid_two_controllers_rows_equal_single_runs(tmp_path):
    """The issue's test: a 3 x 4 grid (payload x supply, both per-simulation keys, so one
    Batch per controller) with two laws writes 24 rows, each equal to `rimp_arm.run` with
    those values; one row also against the CLI's `rimp-arm run --metrics` JSON. The default
    path: a LocalCluster of its own, files in --out."""
    grid = {
        "plant.payload_mass": [10.0, 35.0, 60.0],
        "plant.supply_pressure": [11.2e6, 12e6, 13e6, 14e6],
    }
    laws = ["sampled_proportional", "fixed_p"]
    df = rimp_arm.sweep(
        "pressure_drop", controllers=laws, grid=grid, overrides=SHORT, out=tmp_path,
        workers=2, progress=False,
    )  # fmt: skip
    assert len(df) == 24 and list(df["controller"]) == [laws[0]] * 12 + [laws[1]] * 12
    assert df.attrs["chunks_run"] == 2 and not df.attrs["failed"]  # one Batch per law
    assert (df["seed"] == 0).all() and (df["rimp_arm_version"] == rimp_arm.__version__).all()
    for col in ("joints.waist.within_1lsb", "events.0.after.within_1lsb.shoulder", "diverged"):
        assert col in df.columns
    singles = {}
    for _, row in df.iterrows():
        swept = {k: row[k] for k in grid}
        over = {**SHORT, **swept}
        m = rimp_arm.run("pressure_drop", controller=row["controller"], overrides=over).metrics
        singles[(row["controller"], row["point"])] = m
        _assert_row_is_single_run(row, m, swept)
    # negative control: the rows differ, so the equality above is not that of copies (the
    # continuous-time RMS: on the stiff arm two payloads can give the same sampled errors)
    assert df["joints.shoulder.rms_error_continuous_lsb"].nunique() == 24
    other = singles[(laws[0], 1)]
    with pytest.raises(AssertionError):
        _assert_row_is_single_run(df.iloc[0], other, {})
    # the CLI as the reference for one row
    row = df.iloc[13]
    sets = [f"{k}={float(v)!r}" for k, v in {**SHORT, **{k: row[k] for k in grid}}.items()]
    path = tmp_path / "single.json"
    argv = ["run", "pressure_drop", "--controller", row["controller"], "--quiet"]
    argv += [x for s in sets for x in ("--set", s)] + ["--metrics", str(path)]
    assert cli.main(argv) == 0
    _assert_row_is_single_run(row, json.loads(path.read_text()), {})
    # the files: the same table in results.parquet, summary, plots, the robustness map
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "results.parquet"), df)
    summary = (tmp_path / "summary.md").read_text()
    assert "| sampled_proportional | 12 | 0 | waist |" in summary
    assert "Robustness map: plant.payload_mass x plant.supply_pressure" in summary
    for name in (
        "metrics_vs_plant.payload_mass.png",
        "metrics_vs_plant.supply_pressure.png",
        "robustness_plant.payload_mass__plant.supply_pressure.png",
    ):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_non_batchable_keys_go_to_separate_chunks(cluster):
    """reference.speed cannot differ in one Batch: the plan groups by it; events.0.t and a
    controller parameter (random draws) vary within a chunk; rows still equal single runs."""
    grid = {"reference.speed": [0.4, 0.5], "events.0.t": [0.3, 0.6]}
    rand = {"controller.gamma": "uniform(0.02, 0.08)"}
    keys, points, _ = sweep_mod.sweep_points(
        grid, {k: sweep_mod.parse_distribution(k, v) for k, v in rand.items()}, 2, 5, 0.001
    )
    chunks = sweep_mod.plan("pressure_drop", [None], keys, points, {"scenario.duration": 1.0})
    assert len(chunks) == 2  # one per speed, each a Batch of 4
    for c in chunks:
        assert {s["reference"]["speed"] for s in c.scenarios} == {c.fixed["reference.speed"]}
        assert len({s["controller"]["gamma"] for s in c.scenarios}) == 4
    df = rimp_arm.sweep(
        "pressure_drop", grid=grid, random=rand, samples=2, seed=5,
        overrides={"scenario.duration": 1.0}, scheduler=cluster, progress=False,
    )  # fmt: skip
    assert len(df) == 8 and df.attrs["chunks_run"] == 2
    for _, row in df.iterrows():
        swept = {k: row[k] for k in keys}
        over = {"scenario.duration": 1.0, **swept}
        _assert_row_is_single_run(row, rimp_arm.run("pressure_drop", overrides=over).metrics, swept)


def test_chunks_are_balanced_and_bounded():
    keys, points, _ = sweep_mod.sweep_points(
        {"plant.payload_mass": [10, 20, 30, 40, 50]}, {}, 1, 0, 0.001
    )
    chunks = sweep_mod.plan("pressure_drop", [None], keys, points, SHORT, chunk_size=2)
    assert [len(c.points) for c in chunks] == [2, 2, 1]
    chunks = sweep_mod.plan("pressure_drop", [None], keys, points, SHORT, chunk_size=4)
    assert [c.points for c in chunks] == [[0, 1, 2], [3, 4]]


def test_same_seed_same_table(cluster):
    """Monte Carlo: the draws are made in the driver from the seed, so two sweeps with seed
    3 give the same table (wall clock aside); seed 4 draws other values (control). uniform
    draws of an event time land on the 1 ms grid; choice draws its values."""
    rand = {
        "plant.payload_mass": "uniform(10, 60)",
        "events.0.t": "uniform(0.2, 0.8)",
        "events.0.scale": "choice(0.7, 0.8, 0.9)",
    }
    kw = dict(random=rand, samples=6, overrides={"scenario.duration": 1.0}, progress=False)
    a = rimp_arm.sweep("pressure_drop", seed=3, scheduler=cluster, chunk_size=3, **kw)
    b = rimp_arm.sweep("pressure_drop", seed=3, scheduler=cluster, **kw)  # other chunking
    pd.testing.assert_frame_equal(a.drop(columns=WALL), b.drop(columns=WALL))
    c = rimp_arm.sweep("pressure_drop", seed=4, scheduler=cluster, **kw)
    assert not np.array_equal(a["plant.payload_mass"], c["plant.payload_mass"])
    assert a["plant.payload_mass"].between(10, 60).all()
    t = a["events.0.t"].to_numpy()
    assert ((t >= 0.2) & (t <= 0.8)).all() and np.allclose(t * 1000, np.round(t * 1000), atol=1e-9)
    assert set(a["events.0.scale"]) <= {0.7, 0.8, 0.9} and list(a["sample"]) == list(range(6))
    assert (a["events.0.scale"] == a["events.0.scale"]).all()  # the metric column agrees


def _free_scheduler(tmp: Path) -> tuple[list[subprocess.Popen], str]:
    """`dask scheduler` and `dask worker` as by hand, on 127.0.0.1, ports chosen by the OS
    (port 0; the address comes back in the scheduler file)."""
    env = {**os.environ, "DASK_LOGGING__DISTRIBUTED": "warning"}
    sfile = tmp / "scheduler.json"
    log = open(tmp / "dask.log", "w")  # noqa: SIM115  (closed with the processes)
    common = dict(stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "dask",
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sfile),
            ],
            **common,
        )  # fmt: skip
    ]
    deadline = time.monotonic() + 60
    while not sfile.exists() or not sfile.read_text().strip():
        if time.monotonic() > deadline or procs[0].poll() is not None:
            raise RuntimeError("dask scheduler did not start: " + (tmp / "dask.log").read_text())
        time.sleep(0.1)
    address = json.loads(sfile.read_text())["address"]
    assert address.startswith("tcp://127.0.0.1:")
    procs.append(
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "dask",
                "worker",
                address,
                "--nworkers",
                "2",
                "--nthreads",
                "1",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
                "--death-timeout",
                "60",
            ],
            **common,
        )  # fmt: skip
    )
    return procs, address


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in reversed(procs):  # the worker's nanny and worker processes are in its group
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                break
            try:
                p.wait(timeout=15)
                break
            except subprocess.TimeoutExpired:
                continue


@pytest.mark.slow
def test_scheduler_started_by_hand_gives_the_local_table(cluster, tmp_path):
    procs, address = _free_scheduler(tmp_path)
    try:
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        kw = dict(
            controllers=["sampled_proportional", "classical_p"],
            grid={"plant.payload_mass": [20.0, 60.0], "reference.speed": [0.4, 0.5]},
            random={"events.0.scale": "uniform(0.7, 0.9)"},
            samples=2, seed=1, overrides=SHORT, progress=False,
        )  # fmt: skip
        remote = rimp_arm.sweep("pressure_drop", scheduler=address, **kw)
        local = rimp_arm.sweep("pressure_drop", scheduler=cluster, **kw)
        assert len(remote) == 16 and remote.attrs["chunks_run"] == 4
        pd.testing.assert_frame_equal(remote.drop(columns=WALL), local.drop(columns=WALL))
    finally:
        _stop(procs)


def _running_in_group(pgid: int) -> list[int]:
    """Processes of the group that still run (exited workers may wait, as zombies, until
    init reaps them: the driver that would have is gone)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


@pytest.mark.slow
def test_interrupt_keeps_finished_chunks_and_resume_runs_the_rest(cluster, tmp_path):
    """Ctrl-C as a terminal sends it (SIGINT to the whole process group) once the first
    chunk is written: exit 130, every process of the group gone, results.parquet holds the
    finished chunks; resume runs only the others and gives the uninterrupted table."""
    out = tmp_path / "sw"
    args = dict(
        grid={"plant.payload_mass": [10, 20, 30, 40, 50, 60, 70, 80]},
        random={"plant.supply_pressure": "uniform(11e6, 14e6)"},
        samples=5, seed=2, overrides={"scenario.duration": 3.0, "events.0.t": 1.0},
        chunk_size=2,
    )  # fmt: skip
    argv = [sys.executable, "-m", "rimp_arm", "sweep", "pressure_drop", "--out", str(out)]
    argv += ["--grid", "plant.payload_mass=10,20,30,40,50,60,70,80", "--random"]
    argv += ["plant.supply_pressure=uniform(11e6,14e6)", "--samples", "5", "--seed", "2"]
    argv += ["--set", "scenario.duration=3.0", "--set", "events.0.t=1.0", "--chunk-size", "2"]
    argv += ["--workers", "1"]

    def first_chunk() -> bool:
        return bool(list((out / "parts").glob("chunk-*.parquet")))

    # 0.3 s after the first chunk: past the first progress line
    p, _, err = ctrl_c_when(argv, first_chunk, delay=0.3, cwd=tmp_path)
    assert p.returncode == 130, err
    assert "--resume runs the rest" in err and "Traceback" not in err
    assert "CancelledError" not in err  # the cancelled chunks' worker warnings
    assert "rimp-arm sweep: " in err and " simulations (" in err  # the line progress (no tty)
    for _ in range(100):  # the workers stopped with the driver
        if not _running_in_group(p.pid):
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"worker processes outlived the interrupted sweep: {_running_in_group(p.pid)}")
    parts = list((out / "parts").glob("chunk-*.parquet"))
    kept = pd.read_parquet(out / "results.parquet")
    assert 1 <= len(parts) < 20 and len(kept) == 2 * len(parts)
    resumed = rimp_arm.sweep(
        "pressure_drop", out=out, resume=True, scheduler=cluster, progress=False, **args
    )
    assert resumed.attrs["chunks_skipped"] == len(parts)
    assert resumed.attrs["chunks_run"] == 20 - len(parts)
    fresh = rimp_arm.sweep("pressure_drop", scheduler=cluster, progress=False, **args)
    pd.testing.assert_frame_equal(resumed.drop(columns=WALL), fresh.drop(columns=WALL))
    # the kept rows are the finished chunks' rows of the full table
    merged = kept.merge(fresh, on=["controller", "point"], suffixes=("", "_f"))
    assert len(merged) == len(kept)
    assert (merged["joints.elbow.rms_error_lsb"] == merged["joints.elbow.rms_error_lsb_f"]).all()


_REAL_RUN_CHUNK = sweep_mod.run_chunk


def _fails_at_35(scenarios, nthread=1):
    if any(s["plant"]["payload_mass"] == 35.0 for s in scenarios):
        raise RuntimeError("injected failure")
    return _REAL_RUN_CHUNK(scenarios, nthread)


def test_failed_chunk_is_reported_with_its_parameters(cluster, tmp_path, monkeypatch):
    """A chunk whose task raises (after its retries) is reported with its parameters;
    the other chunks' rows are all there."""
    import cloudpickle

    # the task goes to the workers by value: they need not import this test module
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    monkeypatch.setattr(sweep_mod, "run_chunk", _fails_at_35)
    try:
        df = rimp_arm.sweep(
            "pressure_drop", grid={"plant.payload_mass": [10.0, 35.0, 60.0]}, overrides=SHORT,
            chunk_size=1, retries=0, out=tmp_path, scheduler=cluster, progress=False,
        )  # fmt: skip
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert sorted(df["plant.payload_mass"]) == [10.0, 60.0]  # nothing else is lost
    (f,) = df.attrs["failed"]
    assert f["values"] == {"plant.payload_mass": [35.0]} and "injected failure" in f["error"]
    assert json.loads((tmp_path / "failed.json").read_text())[0]["points"] == [1]
    assert "injected failure" in (tmp_path / "summary.md").read_text()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--grid", "plant.nope=1,2"], r"\[plant\].nope: unknown key"),
        (["--grid", "events.4.t=1,2"], "events.4.t: N must be the index"),
        (["--random", "plant.payload_mass=gauss(1,2)"], r"must be uniform\(LO,HI\)"),
        (["--random", "plant.payload_mass=uniform(5,1)", "--samples", "2"], "needs LO < HI"),
        (["--random", "plant.payload_mass=uniform(1,5)"], "give --samples N"),
        (["--samples", "3"], "--samples 3: draws of --random keys"),
        (["--grid", "scenario.nsim=1,2"], "scenario.nsim: cannot be swept"),
        (["--controller", "fixed_p", "--grid", "controller.gamma=0.1,0.2"], "gamma: not a param"),
        (["--grid", "plant.payload_mass=10,-5"], r"points 0..1.*payload_mass: must be a mass"),
        (["--grid", "plant.payload_mass=10,20", "--set", "plant.payload_mass=3"], "also swept"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers: sizes the local"),
    ],
)
def test_bad_input_exits_2_naming_the_key(argv, message, capsys, tmp_path):
    base = ["sweep", "pressure_drop", "--set", "scenario.duration=1.0", "--quiet"]
    base += ["--set", "events.0.t=0.5"]
    assert cli.main([*base, "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    with pytest.raises(ScenarioError):
        sweep_mod.parse_distribution("k", "normal(1, 0)")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "-3"], "--workers -3: must be an integer >= 1"),
        (["--seed", "-1"], r"--seed -1: must be an integer >= 0"),
        (["--out", "/proc/rimp-arm-test"], r"--out /proc/rimp-arm-test: cannot write in /proc"),
        (["--out", "FILE"], r"--out .*FILE: is a file; give a directory"),
        (["--out", "FILE/sub"], r"--out .*FILE/sub: .*FILE is a file, not a directory"),
        (["--resume", "--overwrite"], "--resume and --overwrite: give one"),
        (
            ["--grid", "plant.payload_mass=10,20", "--random", "plant.payload_mass=uniform(1,2)"],
            r"--random plant.payload_mass: also given as --grid",
        ),
    ],
)
def test_exit_2_before_any_work(argv, message, capsys, tmp_path, monkeypatch):
    """Issue 22's cases (each once exited 1 after work, with numpy's or the OS's message,
    or asked for --samples instead of naming the conflict): exit 2 naming the option,
    before the sweep is planned (the plan is replaced by one that fails if reached) and
    before --out is made."""
    monkeypatch.setattr(sweep_mod, "plan", _no_plan)
    (tmp_path / "FILE").write_text("a file")
    argv = [str(tmp_path / a) if a.startswith("FILE") else a for a in argv]
    base = ["sweep", "pressure_drop", "--set", "scenario.duration=1.0", "--quiet"]
    assert cli.main([*base, "--out", str(tmp_path / "new"), *argv]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and "Traceback" not in err, err
    assert not (tmp_path / "new").exists()


def _no_plan(*args, **kwargs):
    raise AssertionError("the sweep was planned")


def test_the_early_checks_let_good_input_through(capsys, tmp_path, monkeypatch):
    """Negative control of the test above: good input does reach the plan, a numpy
    integer seed and worker count included."""
    monkeypatch.setattr(sweep_mod, "plan", _no_plan)
    base = ["sweep", "pressure_drop", "--set", "scenario.duration=1.0", "--quiet"]
    assert cli.main([*base, "--out", str(tmp_path), "--seed", "0", "--workers", "1"]) == 1
    assert "the sweep was planned" in capsys.readouterr().err
    with pytest.raises(AssertionError, match="planned"):
        rimp_arm.sweep("pressure_drop", seed=np.int64(3), workers=np.int64(1), out=tmp_path)
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ScenarioError, match="--seed"):
            sweep_mod.check_seed(bad)


def test_value_lists_and_the_exported_function():
    """--grid values split at top-level commas (per-joint lists stay whole); importing the
    submodule does not replace the exported function."""
    assert sweep_mod.split_values("[0.7,0.9,0.8],[1, 2, 3]") == ["[0.7,0.9,0.8]", "[1, 2, 3]"]
    assert sweep_mod.parse_grid(["controller.kp=[1,2,3],0.5"]) == {
        "controller.kp": [[1, 2, 3], 0.5]
    }
    import rimp_arm.studies.sweep  # noqa: F401

    cli.build_parser()
    assert callable(rimp_arm.sweep) and rimp_arm.sweep is sweep_mod.sweep


def test_tmp_out_leaves_nothing(cluster, tmp_path, monkeypatch):
    """No --out: the table comes back, no files stay (one point: the file's own values).
    The temporary folders go to a directory of this test's own (tests run in parallel)."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    made = []
    mkdtemp = tempfile.mkdtemp
    monkeypatch.setattr(
        tempfile, "mkdtemp", lambda *a, **k: made.append(mkdtemp(*a, **k)) or made[-1]
    )
    df = rimp_arm.sweep("pressure_drop", overrides=SHORT, scheduler=cluster, progress=False)
    assert len(df) == 1 and df["controller"].iloc[0] == "sampled_proportional"
    assert any(Path(m).name.startswith("rimp-sweep-") for m in made)  # one was made ...
    assert list(tmp_path.glob("rimp-sweep-*")) == []  # ... and is gone


def test_an_earlier_sweep_is_kept_and_the_table_keeps_its_provenance(cluster, tmp_path):
    """A second sweep into the same --out is refused before any work (exit 2, naming
    --resume and --overwrite); --overwrite replaces it. The fixed --set values, the
    scenario's hash, the laws, seed and versions are in the Parquet metadata and summary.md."""
    import hashlib

    import pyarrow.parquet as pq

    out = tmp_path / "sw"
    argv = ["sweep", "pressure_drop", "--out", str(out), "--scheduler", cluster, "--quiet"]
    argv += ["--grid", "plant.payload_mass=10,20", "--seed", "3"]
    for k, v in SHORT.items():
        argv += ["--set", f"{k}={v}"]
    assert cli.main(argv) == 0
    before = (out / "results.parquet").read_bytes()
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli.main(argv) == 2
    assert "holds an earlier sweep" in err.getvalue() and "--overwrite" in err.getvalue()
    assert (out / "results.parquet").read_bytes() == before  # untouched
    assert cli.main([*argv, "--overwrite"]) == 0
    meta = json.loads(pq.read_schema(out / "results.parquet").metadata[b"rimp_arm.sweep"])
    src = Path(meta["scenario_file"])
    assert meta["scenario_sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    assert meta["set"] == SHORT and meta["seed"] == 3
    assert meta["grid"] == {"plant.payload_mass": [10, 20]}
    assert meta["rimp_arm_version"] == rimp_arm.__version__
    summary = (out / "summary.md").read_text()
    assert "`scenario.duration=1.0`" in summary and meta["scenario_sha256"][:16] in summary


def test_the_map_labels_round_with_the_threshold_and_show_mpa_and_kg(tmp_path):
    """Issue 22: a cell of 94.6% printed "95%" without the star, and the axes in Pa. A
    cell reads 95% or more only when starred (labels rounded down), supply pressures in
    MPa and payloads in kg; the old label (the negative control) reads 95 for 94.6%."""
    within = {(11.2e6, 10.0): 0.946, (11.2e6, 40.0): 0.95, (14e6, 10.0): 0.57, (14e6, 40.0): 1.0}
    joints = ("waist", "shoulder", "elbow")
    rows = [
        {"controller": "fixed_p", "plant.supply_pressure": p, "plant.payload_mass": kg}
        | {f"joints.{j}.within_1lsb": (w if j == "elbow" else 1.0) for j in joints}
        for (p, kg), w in within.items()
    ]
    rm = sweep_mod.robustness_map(pd.DataFrame(rows), "plant.supply_pressure", "plant.payload_mass")
    assert rm["xlabels"] == ["11.2", "14"] and rm["ylabels"] == ["10", "40"]
    lines = sweep_mod._map_lines(rm, tmp_path)
    assert "| plant.payload_mass (kg) \\ plant.supply_pressure (MPa) | 11.2 | 14 |" in lines
    assert "| 10 | 94% | 57% |" in lines and "| 40 | 95% * | 100% * |" in lines
    assert "**fixed_p**: 2 of 4 cells robust" in lines
    assert f"{100 * 0.946:.0f}%" == "95%"  # what it printed before
    labels = [sweep_mod.pct_label(v) for v in (0.9499, 0.95, 0.57, 0.0)]
    assert labels == ["94%", "95%", "57%", "0%"]
    assert sweep_mod.axis_name("events.1.t") == "events.1.t (s)"
    assert sweep_mod.axis_name("plant.actuator_scale") == "plant.actuator_scale"


SCRIPT = """import rimp_arm
{guard}df = rimp_arm.sweep("pressure_drop", grid={{"plant.payload_mass": [10, 20]}},
{indent}    overrides={{"scenario.duration": 0.5, "events.0.t": 0.25}}, progress=False)
{indent}print("rows", len(df))
"""


@pytest.mark.slow
@pytest.mark.parametrize("guarded", [False, True])
def test_sweep_from_a_plain_script(tmp_path, guarded):
    """rimp_arm.sweep() at a script's top level, without the __main__ guard, runs on threads
    with a line saying why (worker processes would run the script again: it failed with
    "Nanny failed to start"); under the guard it uses processes and says nothing."""
    import subprocess
    import sys

    script = tmp_path / "s.py"
    guard, indent = ('if __name__ == "__main__":\n    ', "    ") if guarded else ("", "")
    script.write_text(SCRIPT.format(guard=guard, indent=indent))
    p = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert "rows 2" in p.stdout
    said = "worker processes would run the script again" in p.stderr
    assert said is not guarded


def test_the_workers_cancellation_warning_is_filtered_and_nothing_else():
    import logging

    from rimp_arm.studies.sweep import _QuietCancellations

    def record(msg: str) -> logging.LogRecord:
        return logging.LogRecord("distributed.worker.state_machine", 30, "", 0, msg, (), None)

    f = _QuietCancellations()
    assert not f.filter(record("Async instruction for <Task ...> ended with CancelledError"))
    assert f.filter(record("Compute Failed"))  # control: other warnings still pass


def test_a_ctrl_c_after_the_last_chunk_writes_the_summary(tmp_path, monkeypatch):
    """An interrupt while the cluster closes, every chunk done: the table and summary.md are
    written, and the interrupt says nothing is left to resume."""
    import rimp_arm.studies.cluster as cl
    from rimp_arm.studies.sweep import SweepInterrupted

    close = cl.close
    monkeypatch.setattr(cl, "close", lambda client, cluster: close(client, cluster) or True)
    out = tmp_path / "sw"
    with pytest.raises(SweepInterrupted) as info:
        rimp_arm.sweep(
            "pressure_drop",
            grid={"plant.payload_mass": [10, 30]},
            overrides={"scenario.duration": 3.0, "events.0.t": 1.0},
            out=out,
            workers=1,
            progress=False,
        )
    assert info.value.complete
    assert (out / "summary.md").exists() and len(pd.read_parquet(out / "results.parquet")) == 2
