"""A Ctrl-C that lands inside a C solver's Python callback (scipy's MINPACK, used for the
valves' rest state) must still end a run as an interrupt. Each case runs in a fresh process,
whose main thread gets the signal (as a command's does)."""

from __future__ import annotations

import subprocess
import sys

from rimp_arm.signals import Interrupted, interrupt_behind

CASE = """
import signal, sys
import numpy as np
import scipy.optimize
from rimp_arm import signals
from rimp_arm.plants.hydraulic import valves
from rimp_arm.model import load_model, valve_params
signal.signal(signal.SIGINT, signal.default_int_handler)
if sys.argv[1] == "unheld":
    signals._HELD = ()
p = valve_params(load_model())[1]  # the shoulder: internal leakage, so fsolve is used
expected = valves._valve_rest_state(p, 3000.0, None)

class Late:  # a value whose conversion to float is where the signal is handled
    def __init__(self, v):
        self.v = v
    def __float__(self):
        signal.raise_signal(signal.SIGINT)
        return float(self.v)

real, calls = scipy.optimize.fsolve, []
def fsolve(f, x0, **kw):
    def g(z):
        calls.append(1)
        r = list(f(z))
        return [Late(r[0]), r[1]] if len(calls) == 3 else r
    out = real(g, x0, **kw)
    calls.append("done")
    return out
scipy.optimize.fsolve = fsolve
with signals.Interrupted() as block:
    try:
        valves.valve_rest_state(p, 3000.0)
        print("no interrupt")
    except BaseException as exc:
        kept = valves._REST_STATES.get((valves._key(p), 3000.0, None))
        print(type(exc).__name__, "done" in calls, signals.interrupt_behind(exc),
              kept is not None and bool(np.allclose(kept, expected, rtol=0, atol=1e-6)))
"""


def _case(mode: str) -> str:
    p = subprocess.run([sys.executable, "-c", CASE, mode], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return p.stdout.split()


def test_a_signal_in_minpacks_callback_waits_for_the_solve():
    """Held: the solve finishes (its rest state kept, equal to an uninterrupted solve),
    then the interrupt is a KeyboardInterrupt."""
    assert _case("held") == ["KeyboardInterrupt", "True", "True", "True"]


def test_unheld_minpack_rewords_the_interrupt():
    """Negative control: not held, MINPACK cuts the solve and raises its own error with no
    trace of the interrupt; only the Interrupted block tells it was one."""
    assert _case("unheld") == ["error", "False", "True", "False"]


def test_interrupt_behind():
    assert interrupt_behind(KeyboardInterrupt())
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ValueError("reworded") from None  # context kept, cause suppressed
    except ValueError as exc:
        assert interrupt_behind(exc)
    assert not interrupt_behind(ValueError("a run that failed"))  # negative control
    with Interrupted() as block:
        assert not interrupt_behind(ValueError("x"))
        block.signal = 2  # as the handler records a Ctrl-C
        assert interrupt_behind(ValueError("x"))
    assert not interrupt_behind(ValueError("x"))  # the block is left


def test_an_error_after_the_signal_leaves_the_block_as_an_interrupt(monkeypatch, capsys):
    """`rimp-arm`: exit 130 and "interrupted" for an error raised after the command's block
    took its signal (as MINPACK's is); the same error without a signal stays exit 1, "the
    run failed" (the negative control)."""
    import argparse

    from rimp_arm import cli

    for after_signal, code, says in ((True, 130, "interrupted"), (False, 1, "the run failed")):

        def func(args, after_signal=after_signal):
            with Interrupted() as block:
                if after_signal:
                    block.signal = 2  # as the handler records a Ctrl-C
                raise RuntimeError("Result from function call is not a proper array of floats.")

        parser = type(
            "P", (), {"parse_args": lambda self, argv, f=func: argparse.Namespace(func=f)}
        )
        monkeypatch.setattr(cli, "build_parser", parser)
        assert cli.main([]) == code
        assert says in capsys.readouterr().err
