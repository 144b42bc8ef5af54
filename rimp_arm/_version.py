"""The package's version: pyproject.toml's, as installed (one source)."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rimp-arm")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
