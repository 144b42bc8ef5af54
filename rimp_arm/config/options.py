"""What the commands share (`run`, `sweep`, `reproduce`, `identify`): --set values, output
paths checked before any work, --help with defaults (SIGINT/SIGTERM: `rimp_arm.signals`). Below
the commands that use it, so that none imports another (or the CLI) for these."""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rimp_arm.config.scenario import parse_value
from rimp_arm.errors import ScenarioError


def is_value_list(values: Any) -> bool:
    """Whether a Python-API value is a list of values (list, tuple, numpy array), not one
    value, a string or a table."""
    return not isinstance(values, str | bytes | Mapping) and hasattr(values, "__len__")


def parse_sets(items: list[str]) -> dict:
    """--set SECTION.KEY=VALUE items as overrides (VALUE is TOML, else a string)."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ScenarioError(f"--set {item}: use section.key=value")
        key, value = item.split("=", 1)
        if len(value) > 10_000:
            raise ScenarioError(f"--set {key}: a value of {len(value)} characters; at most 10000")
        out[key.strip()] = parse_value(value.strip(), key.strip())
    return out


def check_outputs(pairs: list[tuple[str, str | None]]) -> None:
    """Refuse, before any work, output paths that cannot be written: a directory, a parent
    that is a file or where nothing can be written (a missing folder is fine: it is made when
    the output is written, and nothing is made here), or one file named for two outputs,
    also where the names differ only in case (one file on a case-insensitive file system:
    macOS's and Windows' defaults). The one rule for every output, the command line's and
    the Python API's sinks alike."""
    seen: dict[str, str] = {}
    for option, value in pairs:
        if not value:
            continue
        path = Path(value)
        if path.is_dir():
            raise ScenarioError(f"{option} {value}: is a directory; give a file path")
        parent = path.absolute().parent
        base = parent
        while not base.exists():
            base = base.parent
        if not base.is_dir():
            raise ScenarioError(f"{option} {value}: {base} is a file, not a folder")
        try:
            _probe(base)
        except OSError as exc:
            raise ScenarioError(
                f"{option} {value}: cannot write in {parent}: {exc.strerror}"
            ) from None
        key = str(path.resolve()).casefold()
        if key in seen:
            raise ScenarioError(f"{option} {value}: the same file as {seen[key]}; give another")
        seen[key] = f"{option} {value}"


def _probe(directory: Path) -> None:
    """Write and remove a probe file in directory (OSError if that fails): os.access says
    yes to root even where nothing can be written."""
    fd, probe = tempfile.mkstemp(dir=directory, prefix=".rimp-arm-probe.")
    os.close(fd)
    os.unlink(probe)


def check_out_dir(option: str, value: str | os.PathLike) -> Path:
    """Refuse, before any work and without creating it, an output directory that cannot be
    made or written: an existing file, a parent that is a file, or a first existing
    ancestor where nothing can be written (checked with a probe file). Returns the path."""
    path = Path(value)
    if path.exists() and not path.is_dir():
        raise ScenarioError(f"{option} {value}: is a file; give a directory")
    base = path.absolute()
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise ScenarioError(f"{option} {value}: {base} is a file, not a directory")
    try:
        _probe(base)
    except OSError as exc:
        raise ScenarioError(
            f"{option} {value}: cannot write in {base} ({exc.strerror}); give a directory "
            "where files can be written"
        ) from None
    return path


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """--help that shows each option's default (where it has a real one) and keeps the
    examples of the epilog as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        empty = default is None or default is False or default == [] or default is argparse.SUPPRESS
        if "%(default)" not in text and not empty and action.option_strings:
            text += " (default: %(default)s)"
        return text


def add_set(parser: argparse.ArgumentParser, help: str) -> None:
    """The repeatable --set SECTION.KEY=VALUE option (read with `parse_sets`)."""
    parser.add_argument(
        "--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help=help
    )


def command(sub, name: str, help: str, example: str, **kwargs) -> argparse.ArgumentParser:
    """A subcommand with its defaults shown and one example in its --help."""
    return sub.add_parser(
        name,
        help=help,
        description=help,
        epilog=f"example:\n  {example}",
        formatter_class=HelpFormatter,
        **kwargs,
    )
