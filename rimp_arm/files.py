"""Writing output files so that an interrupted run never leaves a half-written one."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from rimp_arm.signals import held_signals


def write_atomic(path: str | Path, write: Callable[[str], None], suffix: str = ".tmp") -> Path:
    """write(tmp) into a temporary file beside `path`, then rename it to `path`. The file
    gets the mode open() would give it (mkstemp makes it 0600; an output is for others to
    read too). The temporary file is removed if writing fails; SIGINT and SIGTERM wait
    until the file is in place (a run interrupted then stops right after)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with held_signals():
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
        try:
            umask = os.umask(0)
            os.umask(umask)
            os.fchmod(fd, 0o666 & ~umask)
            os.close(fd)
            write(tmp)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return path


def write_json_atomic(path: str | Path, obj) -> None:
    """Write JSON so that an interrupted run never leaves a half-written file."""

    def write(tmp: str) -> None:
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2, allow_nan=True)
            f.write("\n")

    write_atomic(path, write)
