"""Sweep throughput: Batch size per chunk, and a 1000-simulation Monte Carlo on all cores.

    .venv/bin/python benchmarks/bench_sweep.py                # both parts (~3 min, 2 cores)
    .venv/bin/python benchmarks/bench_sweep.py --chunks ""    # only the 1000-run sweep

1. Throughput per core (one process, Batch nthread 1, as a Dask worker runs a chunk) of
   one single run against Batches of 8..128 simulations of the same 20 s scenario, model
   compile and setup included: what DEFAULT_CHUNK in rimp_arm/studies/sweep.py is chosen from.
2. `rimp_arm.sweep` of --nsim simulations (payload and supply drawn at random) on a
   LocalCluster with one worker per core: wall time (cluster start included) and the
   throughput per core against the single run of part 1.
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
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        df = rimp_arm.sweep(
            SCENARIO,
            random={
                "plant.payload_mass": "uniform(10, 60)",
                "plant.supply_pressure": "uniform(11.2e6, 14e6)",
            },
            samples=args.nsim,
            seed=0,
            overrides={"scenario.duration": args.duration},
            out=out,
            workers=workers,
        )
        wall = time.perf_counter() - t0
    assert len(df) == args.nsim and not df.attrs["failed"]
    rate = args.nsim * args.duration / wall
    print(
        f"sweep of {args.nsim} x {args.duration:g} s (chunks of <= {DEFAULT_CHUNK}, {workers} "
        f"workers): {wall:.1f} s wall (goal 60 s), {rate:.1f} sim-s/wall-s, "
        f"{rate / workers:.1f} per core = {rate / workers / single:.2f}x the single run "
        "(goal 1.5x)"
    )


if __name__ == "__main__":  # Dask's worker processes are spawned: they import this file
    main()
