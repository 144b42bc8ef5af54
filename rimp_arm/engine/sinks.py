"""The sink interface the engine drives (logs, plots, collectors), and closing them safely."""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from rimp_arm.engine.results import (
    RunContext,
)


@runtime_checkable
class Sink(Protocol):
    """Receives the run as it happens (loggers implement this; the engine never imports
    them). Arrays passed in are reused by the engine: copy what you keep.

    A sink may also have a `fields` attribute: mjData fields it needs in `records` beyond
    the engine's (sim.RECORD: qpos and site_xpos), e.g. ("qvel", "act", "xpos",
    "xquat"); runs without such a sink record nothing extra. close() is called once
    whatever happens after start() (an exception, KeyboardInterrupt, divergence)."""

    def start(self, run: RunContext) -> None: ...

    def physics(
        self, step0: int, records: Mapping[str, np.ndarray], control: np.ndarray
    ) -> None: ...

    def sample(
        self,
        k: int,
        t: float,
        ref: np.ndarray,
        psi: np.ndarray,
        internals: Mapping[str, np.ndarray],
        profile: np.ndarray,
    ) -> None: ...

    def event(self, step: int, event: Mapping[str, Any]) -> None: ...

    def close(self) -> None: ...


class SinkBase:
    """A Sink that ignores everything: subclass it and override only the callbacks you
    need (a probe that watches physics records, a recorder of controls, ...)."""

    def start(self, run: RunContext) -> None:
        pass

    def physics(self, step0: int, records: Mapping[str, np.ndarray], control: np.ndarray) -> None:
        pass

    def sample(
        self,
        k: int,
        t: float,
        ref: np.ndarray,
        psi: np.ndarray,
        internals: Mapping[str, np.ndarray],
        profile: np.ndarray,
    ) -> None:
        pass

    def event(self, step: int, event: Mapping[str, Any]) -> None:
        pass

    def close(self) -> None:
        pass


def close_sinks(
    sinks: Sequence[Sink], keep_going: bool = False, collect: bool = False
) -> list[tuple[Sink, Exception]]:
    """Close every sink even if one fails; the first failure is raised afterwards, or
    only reported when another exception is already on its way (keep_going), or
    returned as (sink, error) pairs (collect)."""
    first: BaseException | None = None
    failed: list[tuple[Sink, Exception]] = []
    for s in sinks:
        try:
            s.close()
        except Exception as exc:
            if keep_going:
                print(f"rimp-arm: closing {type(s).__name__} failed: {exc!r}", file=sys.stderr)
            elif collect:
                failed.append((s, exc))
            elif first is None:
                first = exc
        except BaseException as exc:  # KeyboardInterrupt while finishing: finish the rest
            if keep_going:
                print(f"rimp-arm: closing {type(s).__name__} interrupted: {exc!r}", file=sys.stderr)
            elif first is None:
                first = exc
    if first is not None:
        raise first
    return failed
