"""Generated bad (and good) input for the CLI: hypothesis strategies shared by the fuzz test
(tests/test_fuzz.py, a few hundred cases) and benchmarks/fuzz_cli.py (thousands).

A case is the argv of `rimp-arm run`; running it in-process through `rimp_arm.cli.main`
must return 0, 1 or 2 and never let an exception out (a traceback). Cases that are invalid
by construction must return 2. Runs are kept short: the scenario's duration is forced to
0.2 s unless the case is about the duration, whose generated values are then invalid or
small; nsim and repeat counts are bounded the same way.
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

from hypothesis import strategies as st

import rimp_arm.cli
from rimp_arm.config.scenario import SCENARIOS_DIR

KEYS = [
    "scenario.duration",
    "scenario.nsim",
    "scenario.seed",
    "scenario.model",
    "plant.supply_pressure",
    "plant.payload_mass",
    "plant.encoder_bits",
    "plant.payload_attached",
    "plant.payload_start",
    "reference.type",
    "reference.case",
    "reference.preview",
    "reference.start",
    "reference.end",
    "reference.speed",
    "reference.legs",
    "reference.center",
    "reference.radius",
    "reference.normal",
    "reference.turns",
    "reference.times",
    "reference.waypoints",
    "controller.name",
    "controller.period",
    "controller.kp",
    "controller.gamma",
    "controller.range_lsb",
    "controller.deadband_lsb",
    "metrics.settle",
    "metrics.window",
    "events.0.t",
    "events.0.type",
    "events.0.scale",
    "events.7.t",
    "nosuch.key",
    "scenario",
    "a.b.c.d",
]

# values that no key accepts (as --set text)
INVALID_TEXT = ["nan", "inf", "-inf", "1e400", "[1, 2", "0.5x", "{}", '"unterminated', "9" * 5000]

_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1e-300, 1e300, 0.001, 0.05, 0.3, 1.0, 3.0, 1e6, 2**63]),
)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(_toml(x) for x in v) + "]"


_values = st.recursive(
    st.one_of(_numbers, st.booleans(), st.text(max_size=12)),
    lambda inner: st.lists(inner, max_size=4),
    max_leaves=8,
)

value_text = st.one_of(
    _values.map(_toml),
    st.sampled_from(INVALID_TEXT),
    st.text(max_size=20).filter(lambda s: "\x00" not in s),
)


def _bounded(key: str, text: str) -> bool:
    """Keep runs short: no long durations, big batches or many repetitions."""
    try:
        v = float(text)
    except ValueError:
        return True
    if key == "scenario.duration":
        return not (0.5 < v <= 1e5)
    if key == "scenario.nsim":
        return not (4 < v <= 100_000)
    if key in ("reference.legs", "reference.turns"):
        return v <= 50
    return True


@st.composite
def set_case(draw) -> tuple[list[str], bool]:
    """(argv, invalid by construction) for one --set override of painting_line."""
    key = draw(st.sampled_from(KEYS))
    text = draw(value_text.filter(lambda t, k=key: _bounded(k, t)))
    argv = ["run", "painting_line", "--quiet", "--set", "scenario.duration=0.2"]
    argv += ["--set", f"{key}={text}"]
    invalid = text in INVALID_TEXT or key in ("nosuch.key", "scenario", "a.b.c.d", "events.7.t")
    return argv, invalid


BUNDLED = SCENARIOS_DIR  # through the package: the same in an editable and a wheel install


@st.composite
def file_case(draw, tmp: Path) -> tuple[list[str], bool]:
    """(argv, invalid by construction) for a mutated bundled scenario file."""
    src = draw(st.sampled_from(sorted(BUNDLED.glob("*.toml"))))
    lines = src.read_text().splitlines()
    how = draw(st.sampled_from(["drop", "junk", "bytes", "dup", "value"]))
    invalid = False
    i = draw(st.integers(0, len(lines) - 1))
    if how == "drop":
        del lines[i]
    elif how == "dup":
        lines.insert(i, lines[i])
    elif how == "junk":
        lines.insert(i, draw(st.text(max_size=30).filter(lambda s: "\n" not in s)))
    elif how == "value" and "=" in lines[i] and not lines[i].lstrip().startswith("#"):
        key = lines[i].split("=", 1)[0]
        lines[i] = f"{key}= {draw(st.sampled_from(INVALID_TEXT[:8]))}"
        invalid = key.strip() != "duration"  # the --set below replaces the duration
    data = "\n".join(lines).encode()
    if how == "bytes":
        data = draw(st.binary(min_size=1, max_size=64)) + data
    path = tmp / f"case_{abs(hash(data)) % 10**12}.toml"
    path.write_bytes(data)
    return ["run", str(path), "--quiet", "--set", "scenario.duration=0.2"], invalid


def run_cli(argv: list[str]) -> tuple[int, str]:
    """Exit status and stderr of `rimp-arm ARGV` run in-process; an exception that gets out
    of main is a failure of the CLI (returned as status -1 with its type)."""
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = rimp_arm.cli.main(argv)
    except SystemExit as exc:  # argparse's own usage errors exit 2
        code = exc.code if isinstance(exc.code, int) else 2
    except BaseException as exc:  # noqa: BLE001 - exactly what the fuzz test looks for
        return -1, f"{type(exc).__name__}: {exc}"
    text = err.getvalue()
    if "the run failed:" in text:  # main's last resort: an exception no check anticipated
        return -1, text
    return code, text


def exit_problem(code: int, err: str, invalid: bool, key: str | None = None) -> str | None:
    """What is wrong with `rimp-arm run --quiet`'s exit for a case, or None. Each case must
    give one of: 2 with a "rimp-arm: error:" line (naming the --set key when one was set),
    always so for input invalid by construction; 1 with a reason line "rimp-arm: <why>"
    (diverged, tracking lost, a problem) and no error line; 0 with nothing on stderr."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if invalid and code != 2:
        return f"invalid by construction, exit {code} instead of 2"
    if code == 2:
        if not any(ln.startswith("rimp-arm: error:") for ln in lines):
            return "exit 2 without a 'rimp-arm: error:' message"
        if key is not None and key.split(".")[0] not in err:
            return f"exit 2, but the message does not name {key!r}"
        return None
    if code == 1:
        reasons = [ln for ln in lines if ln.startswith("rimp-arm: ") and "error:" not in ln]
        return None if reasons else "exit 1 without a reason line"
    if code == 0:
        return None if not lines else f"exit 0 with stderr {lines[:2]}"
    return f"exit {code}: not 0, 1 or 2"
