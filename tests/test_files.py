"""Atomic writes: an interrupt during a write takes effect once the file is in place.
Each case runs in a fresh process, whose main thread gets the signal (as a command's does;
under pytest-xdist a test may not run on the main thread)."""

from __future__ import annotations

import subprocess
import sys

CASE = """
import os, signal, sys
from pathlib import Path
from rimp_arm import files, signals
# Python's own Ctrl-C handler: a parent that ignores SIGINT (an earlier test's cluster, or
# `nohup`) hands the ignoring on to its children
signal.signal(signal.SIGINT, signal.default_int_handler)
if sys.argv[2] == "unheld":
    signals._HELD = ()
path = Path(sys.argv[1]) / "out.json"

def write(tmp):
    Path(tmp).write_text("half")
    os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of the write
    Path(tmp).write_text("whole")

try:
    files.write_atomic(path, write)
    print("no interrupt")
except KeyboardInterrupt:
    print("interrupted", sorted(p.name for p in path.parent.iterdir()),
          path.read_text() if path.exists() else None)
"""


def _case(tmp_path, mode: str) -> str:
    p = subprocess.run(
        [sys.executable, "-c", CASE, str(tmp_path), mode], capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def test_an_interrupt_waits_for_the_file(tmp_path):
    assert _case(tmp_path, "held") == "interrupted ['out.json'] whole"


def test_without_holding_the_interrupt_lands_in_the_write(tmp_path):
    """Negative control: with the signals not held, the interrupt stops the write; the
    temporary file is removed and no file is written."""
    assert _case(tmp_path, "unheld") == "interrupted [] None"
