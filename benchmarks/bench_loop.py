"""Engine overhead: a 20 s scenario through the runner against one raw `Batch.rollout` of
the same model over the same steps with the same controls, in one process.

    python benchmarks/bench_loop.py [SCENARIO] [--period S] [--controller NAME]

With --period 0.001 (one controller interval per physics step, as the continuous-time laws
of sections 2-3 run) it reports the loop's cost per interval.

The raw rollout replays the valve currents the runner applied (recorded by a sink) and
records the same fields, so the difference is the loop's own cost: controller, reference,
metrics and one rollout call per 50 ms interval.
"""

import argparse
import time

import numpy as np

from rimp_arm.engine.runner import Episode, SinkBase, load_for_run, run_scenario
from rimp_arm.sim import RECORD


class ControlRecorder(SinkBase):
    def __init__(self):
        self.chunks = []

    def start(self, run):
        self.model = run.model
        self.sim = run.sim
        self.t_start = time.perf_counter()

    def physics(self, step0, records, control):
        self.chunks.append(control.copy())

    def close(self):
        self.t_end = time.perf_counter()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="painting_line")
    ap.add_argument("--period", type=float, default=None, help="controller period (s)")
    ap.add_argument("--controller", default=None)
    args = ap.parse_args()
    name = args.scenario
    over = {"scenario.duration": 20.0, "reference.legs": 5}
    if args.period is not None:
        over["controller.period"] = args.period
    scn = load_for_run(name, over, args.controller)
    rec = ControlRecorder()
    run_scenario(scn, sinks=[rec])  # warm-up, and the controls to replay
    control = np.concatenate(rec.chunks, axis=1)
    nstep = control.shape[1]

    loop, inner, raw = [], [], []
    for _ in range(3):
        timer = ControlRecorder()
        t0 = time.perf_counter()
        run_scenario(load_for_run(name, over, args.controller), sinks=[timer])
        loop.append(time.perf_counter() - t0)
        inner.append(timer.t_end - timer.t_start)
        # the same physics as the run: the runner's setup and reset (the payload held as
        # the run holds it), then one raw Batch.rollout of the replayed controls
        batch = Episode([load_for_run(name, over, args.controller)]).sim.batch
        t0 = time.perf_counter()
        batch.rollout(nstep, control=control, record=RECORD)
        raw.append(time.perf_counter() - t0)
    lo, li, ra = min(loop), min(inner), min(raw)
    nint = len(rec.chunks)
    period = scn["controller"]["period"]
    print(f"command: python benchmarks/bench_loop.py {name} --period {period:g}")
    print(f"{nstep} physics steps ({nstep / 1000:.1f} s simulated), best of 3")
    print(f"  rimp-arm loop (20 s scenario)   {lo * 1e3:8.1f} ms  {lo / nstep * 1e6:6.2f} us/step")
    print(
        f"  of which the interval loop       {li * 1e3:8.1f} ms  {li / nstep * 1e6:6.2f} us/step"
        "  (the rest: model compile, IK, metrics)"
    )
    print(f"  raw Batch.rollout, same controls {ra * 1e3:8.1f} ms  {ra / nstep * 1e6:6.2f} us/step")
    print(f"  overhead ratio, end to end       {lo / ra:8.2f}x   (goal <= 1.25x)")
    print(f"  overhead ratio, interval loop    {li / ra:8.2f}x")
    print(
        f"  loop overhead per interval       {(li - ra) / nint * 1e6:8.1f} us  "
        f"({nint} intervals of {period * 1e3:g} ms)"
    )
    print(f"  real-time factor, end to end     {nstep / 1000 / lo:8.1f}x  (goal >= 200x)")


if __name__ == "__main__":
    main()
