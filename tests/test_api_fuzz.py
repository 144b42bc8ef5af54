"""The Python API with generated bad arguments (issue 31, item 2): `rimp_arm.run` raises
ScenarioError or TypeError naming the argument, never another exception, and writes
nothing, whatever the sinks (wrong types, wrong suffixes, two on one path, a folder that is
a file), the law, the overrides or the per-simulation values; the checks are the command
line's (`check_outputs`), so an output refused here is refused there."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rimp_arm
from rimp_arm.errors import ScenarioError
from rimp_arm.logs import McapSink, PlotSink, RerunSink

SUFFIX = {McapSink: ".mcap", RerunSink: ".rrd", PlotSink: ".png"}
names = st.sampled_from(["out", "a/b", "x", "same", "dir_is_file/f"])
suffixes = st.sampled_from([".mcap", ".rrd", ".png", ".txt", "", ".MCAP"])


@st.composite
def a_sink(draw, root: Path):
    kind = draw(st.sampled_from(["mcap", "rrd", "png", "junk"]))
    path = str(root / (draw(names) + draw(suffixes)))
    if kind == "junk":
        return draw(st.sampled_from([path, 3, None, object(), b"x.mcap", {"path": path}]))
    cls = {"mcap": McapSink, "rrd": RerunSink, "png": PlotSink}[kind]
    try:
        return cls(path)
    except (ScenarioError, TypeError):
        return path  # the constructor refused it (tested below): pass the string instead


def _written(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.name != "dir_is_file")


@pytest.fixture
def root(tmp_path):
    (tmp_path / "dir_is_file").write_text("a file where a folder is asked for")
    return tmp_path


@settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_bad_arguments_raise_named_errors_and_write_nothing(root, data):
    sinks = data.draw(
        st.one_of(
            st.lists(a_sink(root), min_size=0, max_size=3),
            st.sampled_from([str(root / "x.mcap"), 5, None, {"a": 1}]),
        )
    )
    controller = data.draw(st.sampled_from([None, "sampled_proportional", 3, "no_such_law", ["x"]]))
    overrides = data.draw(
        st.sampled_from(
            [
                {},
                {"scenario__duration": -1.0},
                {"overrides": {"plant.payload_mass": "heavy"}},
                {"overrides": {"plant.no_such_key": 1}},
                {"overrides": {3: 1}},
                {"overrides": "plant.payload_mass=3"},
                {"plant__friction": "sticky"},
                {"plant__supply_pressure": 1e9},
            ]
        )
    )
    per_sim = data.draw(
        st.sampled_from(
            [None, {"plant.payload_mass": [1.0, "x"]}, [1, 2], {"plant.payload_mass": 3}]
        )
    )
    bad = (
        not isinstance(sinks, list)
        or not all(type(s) in SUFFIX for s in sinks)
        or controller not in (None, "sampled_proportional")
        or overrides
        or per_sim is not None
        or len({str(s.path).lower() for s in sinks}) < len(sinks)
        or any("dir_is_file" in str(s.path) for s in sinks)
    )
    if not bad:
        return  # a valid call: running it is the rest of the suite's work
    before = _written(root)
    with pytest.raises((ScenarioError, TypeError)) as exc:
        rimp_arm.run(
            "pressure_drop", controller=controller, sinks=sinks, per_sim=per_sim, **overrides
        )
    assert str(exc.value), exc.value
    assert _written(root) == before  # nothing written, no folder made


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda r: rimp_arm.run("pressure_drop", sinks=str(r / "x.mcap")),
            "sinks: a list of sinks",
        ),
        (
            lambda r: rimp_arm.run("pressure_drop", sinks=[str(r / "x.mcap")]),
            r"sinks\[0\]: not a sink",
        ),
        (lambda r: PlotSink(r / "x.txt"), r"PlotSink\(path='.*x.txt'\): writes .png files"),
        (lambda r: McapSink(3), r"McapSink\(path=...\): a file path"),
        (
            lambda r: rimp_arm.run(
                "pressure_drop", sinks=[McapSink(r / "a.mcap"), McapSink(r / "a.mcap")]
            ),
            r"sinks\[1\] \(McapSink\) .*a.mcap: the same file as sinks\[0\]",
        ),
        (  # one file on a case-insensitive file system (hypothesis found it: "same.MCAP")
            lambda r: rimp_arm.run(
                "pressure_drop", sinks=[McapSink(r / "a.mcap"), McapSink(r / "A.MCAP")]
            ),
            r"sinks\[1\] \(McapSink\) .*A.MCAP: the same file as sinks\[0\]",
        ),
        (
            lambda r: rimp_arm.run("pressure_drop", sinks=[PlotSink(r / "dir_is_file" / "x.png")]),
            r"sinks\[0\] \(PlotSink\) .*: .*dir_is_file is a file, not a folder",
        ),
        (lambda r: rimp_arm.run("pressure_drop", controller=3), "controller: a registered law"),
        (lambda r: rimp_arm.run("pressure_drop", overrides={3: 1}), "overrides: keys are"),
        # the sweep's arguments: what raised "unhashable type" and a numpy TypeError
        (
            lambda r: rimp_arm.sweep("pressure_drop", grid=[("plant.payload_mass", [1, 2])]),
            "grid: a mapping of keys",
        ),
        (lambda r: rimp_arm.sweep("pressure_drop", samples=2.5), "samples: an integer"),
        # a choice's bad value names the key and the choice (it said "--set =: ...")
        (
            lambda r: rimp_arm.sweep(
                "pressure_drop", random={"plant.friction": "choice(joint,=)"}, samples=2
            ),
            r"--random plant.friction=choice\(joint,=\): the value '=' is not a TOML value",
        ),
        (
            lambda r: rimp_arm.sweep("pressure_drop", grid={"plant.payload_mass": "12"}),
            "grid plant.payload_mass: must be a non-empty list of values",
        ),
    ],
)
def test_each_refusal_names_the_argument(root, call, message):
    with pytest.raises((ScenarioError, TypeError), match=message):
        call(root)


def test_a_missing_folder_is_made_when_the_output_is_written(root):
    """One rule for missing folders, as for --metrics: made when written, not before."""
    out = root / "new" / "deeper" / "run.png"
    rimp_arm.run("painting_line", sinks=[PlotSink(out)], scenario__duration=1.0)
    assert out.is_file() and os.path.getsize(out) > 0
