"""Fingerprints of every bundled scenario's run: a SHA-256 of its metrics (wall-clock figures
left out) and of its arrays at the sampling instants, per scenario. A refactoring that must
not change behaviour prints the same lines before and after:

    python benchmarks/scenario_fingerprints.py > before.txt   # on the old commit
    python benchmarks/scenario_fingerprints.py | diff before.txt -

`--without NAME` leaves the internal or the metric NAME out (a change that adds a recorded
quantity or a reported figure and no physics compares the rest).
"""

from __future__ import annotations

import hashlib
import json
import sys

import rimp_arm
from rimp_arm.config.scenario import bundled

WALL = {"wall_time_s", "real_time_factor", "sim_seconds_per_wall_second"}


def _clean(x, drop=WALL):
    if isinstance(x, dict):
        return {k: _clean(v, drop) for k, v in x.items() if k not in drop}
    if isinstance(x, list):
        return [_clean(v, drop) for v in x]
    return x


def fingerprint(name: str, without: tuple[str, ...] = ()) -> str:
    res = rimp_arm.run(name)
    metrics = _clean(res.metrics, WALL | set(without))
    h = hashlib.sha256(json.dumps(metrics, sort_keys=True).encode())
    for a in (
        res.t,
        res.ref,
        res.psi,
        res.err_lsb,
        *(res.internals[k] for k in sorted(res.internals) if k not in without),
    ):
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def main() -> int:
    args, without = sys.argv[1:], []
    while "--without" in args:
        i = args.index("--without")
        without.append(args[i + 1])
        del args[i : i + 2]
    for name in args or list(bundled()):
        print(f"{name:28s} {fingerprint(name, tuple(without))}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
