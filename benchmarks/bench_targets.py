"""Issue 30's speed targets, each printed beside its goal (figures, not a timed test).

    .venv/bin/python benchmarks/bench_targets.py            # about 3 minutes on 2 cores
    .venv/bin/python benchmarks/bench_targets.py --quick    # the 1000-run sweep left out

1. per step: the lean default arm against the probe arm with the same joint friction
   (benchmarks/bench_lean.py's models, CPU time, medians, interleaved): goal <= 1.3x;
2. a single 20 s `painting_line` run (`rimp_arm.run`, setup and metrics included; and the
   whole `rimp-arm run` command, process start included) in physics steps per second,
   against the probe's steps per second: goal >= 0.5x;
3. a small sweep, 200 x 12 s `painting_line` (payload 20 x supply 10) on a LocalCluster
   of one worker per core, cluster start included, in simulated seconds per wall second
   per core, against a single 12 s run's: goal >= 1.5x;
4. `python benchmarks/bench_sweep.py`'s 1000 x 20 s sweep (payload x supply x the five
   section-4 laws): goal <= 60 s on an idle 2-core machine, with its throughput per core
   against the probe's;
5. the hydraulic vector env (VecEnv, N = 64) against the engine's Batch of 64 of the same
   scenario (`rimp_arm.run(..., per_sim=...)`), simulated seconds per wall second.

Wall-clock figures vary by about +-20% on a shared machine; CPU-time ratios (1) do not.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_lean  # noqa: E402  (the probe arms, in this folder)
from bench_sweep import GRID_SCENARIO as SCENARIO  # noqa: E402  (its sweep's scenario, laws)
from bench_sweep import LAWS  # noqa: E402

import rimp_arm  # noqa: E402


def verdict(value: float, goal: float, most: bool) -> str:
    ok = value <= goal if most else value >= goal
    return f"goal {'<=' if most else '>='} {goal:g}: {'met' if ok else 'NOT met'}"


def per_step(nstep: int, repeats: int) -> tuple[float, float, float]:
    """CPU us per step (lean, full, probe_friction), medians of interleaved rollouts."""
    runs = bench_lean.build(nstep)
    cpu = {k: [] for k in ("lean", "full", "probe_friction")}
    for _ in range(repeats):
        for k in cpu:
            cpu[k].append(bench_lean.time_rollout(runs[k])[0] / nstep * 1e6)
    return tuple(float(np.median(cpu[k])) for k in ("lean", "full", "probe_friction"))


def single_run(duration: float, repeats: int = 5) -> float:
    """Wall s of `rimp_arm.run(SCENARIO)` of `duration` s (best of repeats, warm)."""
    rimp_arm.run(SCENARIO, scenario__duration=duration)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        rimp_arm.run(SCENARIO, scenario__duration=duration)
        best = min(best, time.perf_counter() - t0)
    return float(best)


def cli_run(duration: float) -> float:
    """Wall s of the whole `rimp-arm run` command (a new process: imports and compile)."""
    exe = shutil.which("rimp-arm") or str(Path(sys.executable).with_name("rimp-arm"))
    t0 = time.perf_counter()
    subprocess.run(
        [exe, "run", SCENARIO, "--set", f"scenario.duration={duration}", "--quiet"],
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - t0


def small_sweep(workers: int) -> tuple[float, int]:
    grid = {
        "plant.payload_mass": [round(float(x), 3) for x in np.linspace(5.0, 40.0, 20)],
        "plant.supply_pressure": [float(x) for x in np.linspace(11.2e6, 14e6, 10)],
    }
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        df = rimp_arm.sweep(SCENARIO, grid=grid, out=out, workers=workers, progress=False)
        wall = time.perf_counter() - t0
    assert len(df) == 200 and not df.attrs["failed"]
    return wall, len(df)


def big_sweep(workers: int, duration: float = 20.0) -> tuple[float, int]:
    grid = {
        "plant.payload_mass": [round(float(x), 3) for x in np.linspace(5.0, 40.0, 20)],
        "plant.supply_pressure": [float(x) for x in np.linspace(11.2e6, 14e6, 10)],
    }
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        df = rimp_arm.sweep(
            SCENARIO,
            controllers=list(LAWS),
            grid=grid,
            overrides={"scenario.duration": duration},
            out=out,
            workers=workers,
            progress=False,
        )
        wall = time.perf_counter() - t0
    assert len(df) == 1000 and not df.attrs["failed"]
    return wall, len(df)


def vec_env_against_batch(n: int = 64, steps: int = 200) -> tuple[float, float]:
    """Simulated s per wall s: VecEnv(n) stepped with uniform random actions (the steps
    of 10 s of its 12 s episodes: a sub-environment resets only where it terminates)
    against `rimp_arm.run` of a Batch of n of the same scenario."""
    import rimp_arm.env as renv

    scenario = "pressure_drop"
    vec = renv.VecEnv(scenario, n)
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(steps, n, 3))
    vec.step(actions[0])
    t0 = time.perf_counter()
    for k in range(1, steps):
        vec.step(actions[k])
    period = 0.05
    vec_rate = n * (steps - 1) * period / (time.perf_counter() - t0)
    vec.close()
    duration = 10.0
    masses = list(np.linspace(10.0, 40.0, n))
    rimp_arm.run(scenario, scenario__duration=6.0)  # compile and warm (its event at 5 s)
    t0 = time.perf_counter()
    rimp_arm.run(scenario, per_sim={"plant.payload_mass": masses}, scenario__duration=duration)
    batch_rate = n * duration / (time.perf_counter() - t0)
    return vec_rate, batch_rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="leave the 1000-run sweep out")
    ap.add_argument("--workers", type=int, default=None, help="sweep workers (default: cores)")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    workers = args.workers or cores
    print(f"command: python benchmarks/bench_targets.py{' --quick' if args.quick else ''}")
    print(bench_lean.machine())

    lean, full, probe = per_step(20000, 7)
    print(
        f"\n1. per step (CPU): lean {lean:.2f} us, full {full:.2f} us, probe with the same "
        f"joint friction {probe:.2f} us; lean / probe {lean / probe:.2f} "
        f"({verdict(lean / probe, 1.3, most=True)}); lean / full {lean / full:.2f}"
    )

    probe_rate = 1e6 / probe
    wall = single_run(20.0)
    rate = 20000 / wall
    cli = cli_run(20.0)
    print(
        f"2. single 20 s {SCENARIO} run: {wall:.3f} s ({20.0 / wall:.0f}x real time), "
        f"{rate:,.0f} steps/s against the probe's {probe_rate:,.0f}: {rate / probe_rate:.2f} "
        f"({verdict(rate / probe_rate, 0.5, most=False)}); the whole `rimp-arm run` "
        f"command {cli:.2f} s (process start, imports and compile included): "
        f"{20000 / cli / probe_rate:.3f}"
    )

    single12 = 12.0 / single_run(12.0)
    wall, n = small_sweep(workers)
    per_core = n * 12.0 / wall / workers
    print(
        f"3. small sweep {n} x 12 s {SCENARIO} (payload 20 x supply 10), {workers} workers: "
        f"{wall:.1f} s, {per_core:.0f} sim-s/wall-s per core against a single run's "
        f"{single12:.0f}: {per_core / single12:.2f} ({verdict(per_core / single12, 1.5, False)})"
    )

    if not args.quick:
        wall, n = big_sweep(workers)
        per_core = n * 20.0 / wall / workers
        probe_per_core = probe_rate / 1000.0  # sim-s per wall-s of the probe's steps
        print(
            f"4. sweep {n} x 20 s {SCENARIO} (payload 20 x supply 10 x {len(LAWS)} laws), "
            f"{workers} workers: {wall:.1f} s ({verdict(wall, 60.0, most=True)}), "
            f"{per_core:.0f} sim-s/wall-s per core, {per_core / probe_per_core:.2f} of the "
            "probe's per-step throughput"
        )
    else:
        print("4. the 1000-run sweep: left out (--quick)")

    vec, batch = vec_env_against_batch()
    print(
        f"5. VecEnv(64) pressure_drop (random actions): {vec:.0f} sim-s per "
        f"wall s; the engine's Batch of 64 of it: {batch:.0f}; ratio {vec / batch:.2f}"
    )


if __name__ == "__main__":  # the sweeps' Dask workers are spawned: they import this file
    main()
