"""Atomic writes: an interrupt during a write takes effect once the file is in place."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from rimp_arm import files


def _interrupted_write(path: Path) -> None:
    def write(tmp: str) -> None:
        Path(tmp).write_text("half")
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of the write
        Path(tmp).write_text("whole")

    files.write_atomic(path, write)


def test_an_interrupt_waits_for_the_file():
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "out.json"
        with pytest.raises(KeyboardInterrupt):
            _interrupted_write(path)
        assert path.read_text() == "whole"  # in place, then the interrupt
        assert [p.name for p in Path(d).iterdir()] == ["out.json"]  # no temporary file


def test_without_holding_the_interrupt_lands_in_the_write(monkeypatch):
    """Negative control: with the signals not held, the interrupt stops the write; the
    temporary file is removed and no file is written."""
    import tempfile

    monkeypatch.setattr(files, "_HELD", set())
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "out.json"
        with pytest.raises(KeyboardInterrupt):
            _interrupted_write(path)
        assert list(Path(d).iterdir()) == []
