"""Sweep throughput: Batch size per chunk, and a 1000-simulation Monte Carlo on all cores.

    .venv/bin/python benchmarks/bench_sweep.py                # both parts (~3 min, 2 cores)
    .venv/bin/python benchmarks/bench_sweep.py --chunks ""    # only the 1000-run sweep

1. Throughput per core (one process, Batch nthread 1, as a Dask worker runs a chunk) of
   one single run against Batches of 8..128 simulations of the same 20 s scenario, model
   compile and setup included: what DEFAULT_CHUNK in rimp_arm/studies/sweep.py is chosen from.
2. One chunk's time split into Batch.rollout (the physics) and the rest, and a
   `rimp_arm.sweep` of about --nsim runs of `painting_line` over a payload x supply x law
   grid on a LocalCluster with one worker per core: wall time (cluster start included),
   sim-s per wall-s per core, and the share of the wall time that is not the chunks' work.
Prints figures; not a timed test.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

import rimp_arm
from rimp_arm.engine.runner import load_batch, load_for_run
from rimp_arm.studies.sweep import DEFAULT_CHUNK, run_chunk

SCENARIO = "pressure_drop"  # supply -20% at 5 s
#: part 2, as issue 21 asks: the painting line over payload x supply x the section-4 laws
GRID_SCENARIO = "painting_line"
LAWS = (
    "sampled_proportional",
    "sampled_velocity_profile",
    "sampled_table",
    "fixed_p",
    "classical_p",
)


def rollout_share(n: int, duration: float, scenario: str) -> tuple[float, float]:
    """(wall s, share of it inside Batch.rollout) of one chunk of n simulations run here,
    model compile (cached after the first) and setup included: where a worker's time goes."""
    from rimp_arm.sim import Simulator

    inside = [0.0]
    rollout = Simulator.rollout

    def timed(self, control):
        t = time.perf_counter()
        try:
            return rollout(self, control)
        finally:
            inside[0] += time.perf_counter() - t

    masses = list(np.linspace(10.0, 60.0, n))
    scns = load_batch(
        scenario, {"scenario.duration": duration}, None, {"plant.payload_mass": masses}
    )
    Simulator.rollout = timed
    try:
        t0 = time.perf_counter()
        run_chunk(scns, nthread=1)
        wall = time.perf_counter() - t0
    finally:
        Simulator.rollout = rollout
    return wall, inside[0] / wall


def per_core(n: int, duration: float) -> float:
    """Simulated seconds per wall second of one Batch of n (n = 1: a single run)."""
    over = {"scenario.duration": duration}
    t0 = time.perf_counter()
    if n == 1:
        scns = [load_for_run(SCENARIO, over, None)]
    else:
        masses = list(np.linspace(10.0, 60.0, n))
        scns = load_batch(SCENARIO, over, None, {"plant.payload_mass": masses})
    run_chunk(scns, nthread=1)
    return n * duration / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="scenario duration (s)")
    ap.add_argument("--chunks", default="8,32,64,128", help="Batch sizes of part 1 ('' = skip)")
    ap.add_argument("--nsim", type=int, default=1000, help="simulations of part 2 (0 = skip)")
    ap.add_argument("--workers", type=int, default=None, help="part 2 workers (default: cores)")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    print(f"{SCENARIO}, {args.duration:g} s simulated per run, {cores} cores")
    single = per_core(1, args.duration)
    print(f"single run:        {single:7.1f} sim-s/wall-s per core")
    for n in [int(x) for x in args.chunks.split(",") if x.strip()]:
        r = per_core(n, args.duration)
        print(f"Batch of {n:4d}:     {r:7.1f} sim-s/wall-s per core  ({r / single:.2f}x)")
    if args.nsim <= 0:
        return
    workers = args.workers or cores
    chunk_wall, share = rollout_share(DEFAULT_CHUNK, args.duration, GRID_SCENARIO)
    print(
        f"one chunk of {DEFAULT_CHUNK} x {args.duration:g} s {GRID_SCENARIO} here: "
        f"{chunk_wall:.1f} s, {100 * share:.0f}% inside Batch.rollout (the physics), "
        f"{100 * (1 - share):.0f}% outside (reset and hold solve, the laws, the metrics)"
    )
    nlaw = len(LAWS)
    npay = max(1, args.nsim // (nlaw * 10))
    grid = {
        "plant.payload_mass": [round(float(x), 3) for x in np.linspace(5.0, 40.0, npay)],
        "plant.supply_pressure": [float(x) for x in np.linspace(11.2e6, 14e6, 10)],
    }
    n = npay * 10 * nlaw
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        df = rimp_arm.sweep(
            GRID_SCENARIO,
            controllers=list(LAWS),
            grid=grid,
            overrides={"scenario.duration": args.duration},
            out=out,
            workers=workers,
        )
        wall = time.perf_counter() - t0
    assert len(df) == n and not df.attrs["failed"]
    rate = n * args.duration / wall
    work = n * args.duration / (DEFAULT_CHUNK * args.duration / chunk_wall) / workers
    print(
        f"sweep of {n} x {args.duration:g} s {GRID_SCENARIO} (payload {npay} x supply 10 x "
        f"{nlaw} laws, chunks of <= {DEFAULT_CHUNK}, {workers} workers): {wall:.1f} s wall "
        f"(goal 60 s, aim 30 s), {rate:.1f} sim-s/wall-s, {rate / workers:.1f} per core; "
        f"the chunks' own work at the rate above is {work:.1f} s per worker, so "
        f"{wall - work:.1f} s ({100 * (wall - work) / wall:.0f}%) is the cluster (start, "
        "scheduling, two workers sharing the machine's memory bandwidth)"
    )


if __name__ == "__main__":  # Dask's worker processes are spawned: they import this file
    main()
