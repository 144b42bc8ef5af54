"""Cost of full-rate logging: one 20 s scenario with no logs, MCAP only, RRD only and both,
in one process (goal: both <= 2x the unlogged run).

    python benchmarks/bench_logging.py [SCENARIO] [--repeat N] [--duration S]
        [--compression zstd|lz4|none] [--out DIR] [--encoders]

Each configuration runs N times, interleaved (none, mcap, rrd, both, none, ...), after one
warm-up run; the table gives the best and the median wall time of `run_scenario` (model
compile, IK and metrics included), the time spent inside the sinks' methods on the
calling thread, the process CPU time (all threads: the writers' background threads
included) and the file sizes. --encoders also times the ways of encoding and writing the
two 1 kHz MCAP channels that were weighed (us per physics step, 20 000 steps).
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import sys
import tempfile
import time
from pathlib import Path

from rimp_arm.engine.runner import load_for_run, run_scenario
from rimp_arm.logs import McapSink, RerunSink


class Timed:
    """Wraps a sink; adds up the wall time of its calls on the calling thread."""

    def __init__(self, sink) -> None:
        self.sink = sink
        self.fields = getattr(sink, "fields", ())
        self.seconds = 0.0

    def _call(self, name, *args):
        t0 = time.perf_counter()
        try:
            return getattr(self.sink, name)(*args)
        finally:
            self.seconds += time.perf_counter() - t0

    def start(self, run):
        self._call("start", run)

    def physics(self, *a):
        self._call("physics", *a)

    def sample(self, *a):
        self._call("sample", *a)

    def event(self, *a):
        self._call("event", *a)

    def close(self):
        self._call("close")


def compare_encoders(n: int = 20000) -> None:
    """us per physics step to encode (and write) the two 1 kHz channels, several ways."""
    import io
    import json

    import numpy as np
    from foxglove import Channel, Context, Schema, open_mcap
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions
    from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3
    from mcap.writer import CompressionType, Writer

    from rimp_arm.logs import protopack
    from rimp_arm.logs.mcap_writer import BlockWriter, message_dtype

    t = np.arange(n) * 1e-3
    pos = np.stack([np.sin(t * (k + 1)) for k in range(15)], axis=1).reshape(n, 5, 3)
    quat = np.stack([np.cos(t * (k + 1)) for k in range(20)], axis=1).reshape(n, 5, 4)
    joint = np.stack([np.sin(t * (k + 1)) for k in range(21)], axis=1).reshape(n, 7, 3)
    ns = np.arange(n, dtype=np.int64) * 1_000_000
    bodies = ["base", "turret", "upper_arm", "forearm", "payload"]
    rows: list[tuple[str, float]] = []

    def timed(label, fn):
        t0 = time.perf_counter()
        fn()
        rows.append((label, (time.perf_counter() - t0) / n * 1e6))

    def json_joint_states():
        js = joint.tolist()
        for i in range(n):
            j = js[i]
            json.dumps({"t": int(ns[i]), "position": j[0], "velocity": j[1], "current": j[2],
                        "spool": j[3], "p_a": j[4], "p_b": j[5], "force": j[6]})  # fmt: skip

    def foxglove_typed_tf():
        p, q = pos.tolist(), quat.tolist()
        for i in range(n):
            ts = Timestamp(i // 1000, (i % 1000) * 1_000_000)
            FrameTransforms(
                transforms=[
                    FrameTransform(
                        timestamp=ts,
                        parent_frame_id="world",
                        child_frame_id=b,
                        translation=Vector3(x=p[i][k][0], y=p[i][k][1], z=p[i][k][2]),
                        rotation=Quaternion(x=q[i][k][1], y=q[i][k][2], z=q[i][k][3], w=q[i][k][0]),
                    )
                    for k, b in enumerate(bodies)
                ]
            ).encode()

    def upb_tf():
        FT = protopack.message_class(FrameTransforms.get_schema().data, "foxglove.FrameTransforms")
        p, q = pos.tolist(), quat.tolist()
        for i in range(n):
            m = FT()
            for k, b in enumerate(bodies):
                x = m.transforms.add(parent_frame_id="world", child_frame_id=b)
                x.timestamp.seconds, x.timestamp.nanos = divmod(int(ns[i]), 10**9)
                x.translation.x, x.translation.y, x.translation.z = p[i][k]
                x.rotation.w, x.rotation.x, x.rotation.y, x.rotation.z = q[i][k]
            m.SerializeToString()

    from rimp_arm.plants import HydraulicArm

    js_fields = protopack.joint_fields(HydraulicArm)
    js_layout = protopack.joint_states_layout(HydraulicArm.joints, js_fields)
    tf_layout = protopack.frame_transforms_layout("world", bodies)

    def values(lo, hi):
        v = protopack.timestamp_values(ns[lo:hi])
        w = dict(v)
        for k, (field, _) in enumerate(js_fields):
            for j in range(3):
                v[f"{field}{j}"] = joint[lo:hi, k, j]
        for b in range(5):
            for c, axis in enumerate("xyz"):
                w[f"t{b}{axis}"] = pos[lo:hi, b, c]
            for c, axis in enumerate("wxyz"):
                w[f"q{b}{axis}"] = quat[lo:hi, b, c]
        return v, w

    def protopack_both():
        for lo in range(0, n, 1000):
            v, w = values(lo, lo + 1000)
            js_layout.split(js_layout.pack(1000, v))
            tf_layout.split(tf_layout.pack(1000, w))

    timed("encode /arm/joint_states only: json.dumps, one call per step", json_joint_states)
    timed("encode /tf only: foxglove-sdk typed FrameTransforms, one per step", foxglove_typed_tf)
    timed("encode /tf only: protobuf runtime (upb), one per step", upb_tf)
    timed("encode both: protopack (numpy), 1000-step blocks", protopack_both)

    payloads = [(a, b) for lo in range(0, n, 1000) for a, b in zip(
        js_layout.split(js_layout.pack(1000, values(lo, lo + 1000)[0])),
        tf_layout.split(tf_layout.pack(1000, values(lo, lo + 1000)[1])), strict=True)]  # fmt: skip

    def mcap_python():
        w = Writer(io.BytesIO(), compression=CompressionType.ZSTD)
        w.start()
        s = w.register_schema("x", "protobuf", b"")
        a, b = w.register_channel("/js", "protobuf", s), w.register_channel("/tf", "protobuf", s)
        for i, (pa, pb) in enumerate(payloads):
            w.add_message(a, int(ns[i]), pa, int(ns[i]))
            w.add_message(b, int(ns[i]), pb, int(ns[i]))
        w.finish()

    def foxglove_writer():
        with tempfile.TemporaryDirectory() as d:
            ctx = Context()
            opts = MCAPWriteOptions(compression=MCAPCompression.Zstd, compression_threads=0)
            w = open_mcap(Path(d) / "f.mcap", context=ctx, writer_options=opts)
            sc = Schema(name="x", encoding="protobuf", data=b"")
            a = Channel("/js", schema=sc, message_encoding="protobuf", context=ctx).base
            b = Channel("/tf", schema=sc, message_encoding="protobuf", context=ctx).base
            for i, (pa, pb) in enumerate(payloads):
                a.log(pa, int(ns[i]), None)
                b.log(pb, int(ns[i]), None)
                if i % 1000 == 999:
                    w.flush()
            w.close()

    def block_writer():
        with tempfile.TemporaryDirectory() as d:
            w = BlockWriter(Path(d) / "b.mcap", compression="zstd", level=1)
            a, b = w.add_channel("/js", "protobuf", 0), w.add_channel("/tf", "protobuf", 0)
            dt = np.dtype(
                [("js", message_dtype(js_layout.dtype)), ("tf", message_dtype(tf_layout.dtype))]
            )
            for lo in range(0, n, 1000):
                r = np.empty(1000, dtype=dt)
                w.fill_headers(r["js"], a, ns[lo : lo + 1000])
                w.fill_headers(r["tf"], b, ns[lo : lo + 1000])
                v, x = values(lo, lo + 1000)
                js_layout.fill(r["js"]["data"], v)
                tf_layout.fill(r["tf"]["data"], x)
                w.write_chunk(r, [("js", a), ("tf", b)], ns[lo : lo + 1000])
            w.close()

    timed("write both (payloads ready): mcap Writer, zstd, 2 add_message per step", mcap_python)
    timed(
        "write both (payloads ready): foxglove-sdk MCAP writer, zstd, 2 log per step",
        foxglove_writer,
    )
    timed(
        "encode + write both: protopack + BlockWriter, zstd level 1 (what McapSink does)",
        block_writer,
    )
    print("\n| encoding or writer, two 1 kHz channels | us per physics step |")
    print("|---|---|")
    for label, us in rows:
        print(f"| {label} | {us:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="payload_drop")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--compression", default="zstd", choices=("zstd", "lz4", "none"))
    ap.add_argument("--out", help="where the files go (default: a temporary folder)")
    ap.add_argument("--encoders", action="store_true", help="also time the encoding options")
    args = ap.parse_args()

    legs = max(2, int(args.duration // 4))
    overrides = {"scenario.duration": args.duration, "reference.legs": legs}
    try:
        scn = load_for_run(args.scenario, overrides, None)
    except Exception:  # not a Cartesian path: no legs key
        overrides.pop("reference.legs")
        scn = load_for_run(args.scenario, overrides, None)
    tmp = tempfile.TemporaryDirectory() if args.out is None else None
    out = Path(args.out or tmp.name)
    out.mkdir(parents=True, exist_ok=True)
    mcap, rrd = out / "bench.mcap", out / "bench.rrd"

    def sinks(config: str) -> list:
        s = []
        if config in ("mcap", "both"):
            s.append(McapSink(mcap, compression=args.compression))
        if config in ("rrd", "both"):
            s.append(RerunSink(rrd))
        return [Timed(x) for x in s]

    configs = ("none", "mcap", "rrd", "both")
    wall: dict[str, list[float]] = {c: [] for c in configs}
    cpu: dict[str, list[float]] = {c: [] for c in configs}
    inside: dict[str, list[float]] = {c: [] for c in configs}
    sizes: dict[str, str] = {}
    run_scenario(scn)  # warm-up (imports, caches)
    for _ in range(args.repeat):
        for c in configs:
            ss = sinks(c)
            c0, t0 = time.process_time(), time.perf_counter()
            result = run_scenario(scn, ss)
            wall[c].append(time.perf_counter() - t0)
            cpu[c].append(time.process_time() - c0)
            inside[c].append(sum(s.seconds for s in ss))
            parts = []
            if c in ("mcap", "both"):
                parts.append(f"mcap {mcap.stat().st_size / 1e6:.1f} MB")
            if c in ("rrd", "both"):
                parts.append(f"rrd {rrd.stat().st_size / 1e6:.1f} MB")
            sizes[c] = ", ".join(parts) or "-"
    nstep = int(round(result.metrics["sim_time_s"] * 1000))

    cmd = " ".join(shlex.quote(a) for a in ["python", "benchmarks/bench_logging.py", *sys.argv[1:]])
    print(f"command: {cmd}")
    print(
        f"scenario {scn.name}, {args.duration:g} s simulated ({nstep} physics steps, 1 kHz), "
        f"controller {scn['controller']['name']} at {scn['controller']['period'] * 1e3:g} ms; "
        f"MCAP compression {args.compression}; best and median of {args.repeat}"
    )
    base = min(wall["none"])
    print(
        "| logs | wall best (s) | wall median (s) | x unlogged | in sinks (s) | us/step "
        "| CPU all threads (s) | files |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for c in configs:
        best, med = min(wall[c]), statistics.median(wall[c])
        extra = (best - base) / nstep * 1e6
        print(
            f"| {c} | {best:.3f} | {med:.3f} | {best / base:.2f}x | "
            f"{statistics.median(inside[c]):.3f} | {extra:+.1f} | {statistics.median(cpu[c]):.3f} "
            f"| {sizes[c]} |"
        )
    print("us/step: extra wall time per physics step against the unlogged run (best of each)")
    if tmp is not None:
        tmp.cleanup()
    if args.encoders:
        compare_encoders()


if __name__ == "__main__":
    main()
