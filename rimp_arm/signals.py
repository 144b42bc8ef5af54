"""Ctrl-C and SIGTERM around code that must not be cut: held back while it runs and
delivered right after, and told apart when some C code turned them into another error."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import ClassVar

#: the signals held: a Ctrl-C (or a scheduler's SIGTERM) takes effect once the block is over
_HELD = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def held_signals():
    """SIGINT and SIGTERM recorded while the block runs, then delivered to their own
    handlers. Python runs signal handlers on the main thread only, so only there (a
    thread is not interrupted by them anyway)."""
    if threading.current_thread() is not threading.main_thread() or not _HELD:
        yield
        return
    pending: list[int] = []
    # a handler installed from C (getsignal None) could not be put back: leave it alone
    held = [s for s in _HELD if signal.getsignal(s) is not None]
    old = {s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in held}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for s in pending:
            signal.raise_signal(s)


class Interrupted:
    """SIGINT and SIGTERM raise KeyboardInterrupt once; repeats are ignored while the files
    are finished (a second Ctrl-C must not cut the MCAP summary short). An error leaving
    the block after the signal leaves it as a KeyboardInterrupt (`interrupt_behind`)."""

    #: the blocks entered and not left, innermost last (`interrupt_behind` asks them)
    active: ClassVar[list[Interrupted]] = []

    def __init__(self) -> None:
        self.signal: int | None = None
        self._old: dict[int, object] = {}

    def __enter__(self) -> Interrupted:
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is None:  # installed from C: could not be put back
                continue
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread: leave signals alone
                pass
        Interrupted.active.append(self)
        return self

    def _handle(self, signum, frame) -> None:
        if self.signal is not None:
            return
        self.signal = signum
        raise KeyboardInterrupt

    def __exit__(self, exc_type, exc, tb) -> None:
        Interrupted.active.remove(self)
        for sig, old in self._old.items():
            signal.signal(sig, old)
        if self.signal is not None and exc is not None and not isinstance(exc, KeyboardInterrupt):
            raise KeyboardInterrupt from exc  # what failed after the signal failed because of it


def interrupt_behind(exc: BaseException) -> bool:
    """True if `exc` is a KeyboardInterrupt, was raised while handling one, or came after
    an `Interrupted` block took its signal. A C solver calling back into Python (scipy's
    MINPACK) replaces an interrupt that lands in its callback by an error of its own
    ("Result from function call is not a proper array of floats.") and drops the
    KeyboardInterrupt; the solves of this package hold the signals (`held_signals`), this
    is the net for any other."""
    if any(block.signal is not None for block in Interrupted.active):
        return True
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False
