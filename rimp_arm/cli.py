"""The `rimp-arm` command: run scenarios, list what is bundled."""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

from rimp_arm.config.options import add_set, check_outputs, command, parse_sets
from rimp_arm.config.scenario import ScenarioError, bundled
from rimp_arm.files import write_json_atomic
from rimp_arm.signals import Interrupted

EXIT_USAGE = 2


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    import mujoco

    try:
        own = version("rimp-arm")
    except PackageNotFoundError:
        own = "(not installed)"
    return f"{own} (MuJoCo {mujoco.__version__})"


def _progress_printer():
    if not sys.stderr.isatty():
        return None
    last = [-1]

    def show(frac: float) -> None:
        pct = int(100 * frac)
        if pct != last[0]:
            last[0] = pct
            bar = "#" * (pct // 4)
            sys.stderr.write(f"\r[{bar:25s}] {pct:3d}%")
            sys.stderr.flush()
            if pct >= 100:
                sys.stderr.write("\n")

    return show


def _log_sinks(args: argparse.Namespace) -> tuple[list, list[str]]:
    """The sinks asked for on the command line, and a line per file for people."""
    sinks: list = []
    where: list[str] = []
    if args.plot and Path(args.plot).suffix.lower() != ".png":
        raise ScenarioError(f"--plot {args.plot}: the figure is a PNG; give a path ending in .png")
    if args.rrd and Path(args.rrd).suffix.lower() != ".rrd":  # `view` opens .rrd files only
        raise ScenarioError(
            f"--rrd {args.rrd}: a Rerun recording; give a path ending in .rrd (an MCAP log "
            "is --mcap)"
        )
    if args.mcap or args.rrd or args.spawn or args.connect is not None or args.plot:
        from rimp_arm import logs
    if args.mcap:
        sinks.append(logs.McapSink(args.mcap))
        where.append(f"MCAP (Foxglove): {args.mcap}")
    if args.spawn and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ScenarioError(
            "--spawn: no display to start a Rerun viewer on (DISPLAY is not set); write a "
            "recording with --rrd PATH and open it where there is one"
        )
    if args.rrd or args.spawn or args.connect is not None:
        url = args.connect or logs.rerun_sink.DEFAULT_URL
        if args.connect is not None and not args.spawn and not logs.rerun_sink.reachable(url):
            raise ScenarioError(
                f"--connect {url}: no Rerun viewer listens there (start one with `rerun`, "
                "or use --spawn)"
            )
        sinks.append(logs.RerunSink(args.rrd, spawn=args.spawn, connect=args.connect))
        if args.rrd:
            where.append(f"Rerun recording: {args.rrd}  (open it: rimp-arm view {args.rrd})")
        if args.spawn or args.connect is not None:
            where.append(f"Rerun viewer: {args.connect or logs.rerun_sink.DEFAULT_URL}")
    if args.plot:
        sinks.append(logs.PlotSink(args.plot))
        where.append(f"plot: {args.plot}")
    return sinks, where


def cmd_run(args: argparse.Namespace) -> int:
    from rimp_arm.engine.runner import load_for_run, run_scenario

    def note(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr)

    with Interrupted() as interrupted:
        scn = load_for_run(args.scenario, parse_sets(args.set), args.controller, note)
        check_outputs(
            [
                ("--metrics", args.metrics),
                ("--plot", args.plot),
                ("--mcap", args.mcap),
                ("--rrd", args.rrd),
            ]
        )
        sinks, where = _log_sinks(args)
        printer = None if args.quiet else _progress_printer()

        def progress(frac: float) -> None:  # always given: the run reports as it goes
            if printer is not None:
                printer(frac)

        try:
            result = run_scenario(scn, sinks, progress=progress, keep_partial=True)
        except ConnectionError as exc:  # a Rerun viewer that went away or never started
            print(f"rimp-arm: error: the Rerun viewer: {exc}", file=sys.stderr)
            return 1
        m = result.metrics
        if m.get("interrupted"):
            return _report_interrupted(args, m, where, interrupted.signal)
    return _report_run(args, m, where)


def _report_interrupted(args: argparse.Namespace, m: dict, where: list[str], sig) -> int:
    """The part that ran: its metrics (marked "interrupted": true) and the finished logs."""
    name = signal.Signals(sig).name if sig else "SIGINT"
    print(f"\nrimp-arm: {name}: stopped at t = {m['sim_time_s']:.2f} s simulated", file=sys.stderr)
    if args.metrics:
        write_json_atomic(Path(args.metrics), m)
        print(f"  written metrics (interrupted): {args.metrics}", file=sys.stderr)
    for line in where:
        print(f"  finished {line}", file=sys.stderr)
    return 130


def _report_run(args: argparse.Namespace, m: dict, where: list[str]) -> int:
    """The table, the metrics file and the outputs written; 1 for a run not to be trusted
    or a file that failed."""
    from rimp_arm.engine.runner import format_table

    # the table first: a failing file must not lose the results
    if not args.quiet:
        print(format_table(m))
    failed = False
    if args.metrics:
        try:
            write_json_atomic(Path(args.metrics), m)
            if not args.quiet:
                print(f"metrics written to {args.metrics}")
        except OSError as exc:
            print(f"rimp-arm: error: --metrics {args.metrics}: {exc.strerror}", file=sys.stderr)
            failed = True
    if not args.quiet:
        for line in where:
            print(f"written {line}")
    for problem in m["problems"]:
        if args.quiet:
            print(f"rimp-arm: {problem}", file=sys.stderr)
    return 1 if failed or m["diverged"] or m["lost_tracking"] or m["problems"] else 0


def cmd_view(args: argparse.Namespace) -> int:
    """Open a .rrd in the Rerun viewer (the one shipped with rerun-sdk)."""
    path = Path(args.path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such file")
    if path.suffix.lower() != ".rrd":
        raise ScenarioError(f"{path}: not a Rerun recording; allowed: a .rrd file")
    cmd = [sys.executable, "-m", "rerun_cli", str(path)]
    if args.print_command:
        print(shlex.join(cmd))
        return 0
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print(
            "rimp-arm: error: no display (DISPLAY is not set) for the Rerun viewer; on a "
            f"machine with one, run: {shlex.join(cmd)}",
            file=sys.stderr,
        )
        return 1
    try:
        rc = subprocess.call(cmd)
    except KeyboardInterrupt:
        return 130
    except OSError as exc:
        print(f"rimp-arm: error: cannot start the Rerun viewer: {exc}", file=sys.stderr)
        return 1
    if rc != 0:
        print(f"rimp-arm: error: the Rerun viewer exited with status {rc}", file=sys.stderr)
        return 1
    return 0


def _shown(value) -> str:
    """A default as people read it: floats to 4 significant digits (no float noise such
    as 7.199999999999999), lists of them likewise."""
    if isinstance(value, bool) or not isinstance(value, float | int | list | tuple):
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_shown(v) for v in value) + "]"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _summary(doc: str | None) -> str:
    """A docstring's first paragraph, on one line (its first line alone may stop mid-way)."""
    text = (doc or "").strip().split("\n\n")[0]
    return " ".join(text.split())


def list_defaults(model: str) -> dict[str, dict[str, object]]:
    """Each law's parameter defaults as the runs of `model` use them: a default that follows
    the plant takes the model's measured value (`Plant.nominal` of its default [plant]
    table, through `Controller.followed_defaults`, as the law built for a run does)."""
    from rimp_arm.controllers import REGISTRY
    from rimp_arm.plants import get_plant

    nominal = get_plant(model).nominal({})
    out: dict[str, dict[str, object]] = {}
    for name, cls in REGISTRY.items():
        followed = cls.followed_defaults(nominal)
        out[name] = {key: followed.get(key, p.default) for key, p in cls.params.items()}
    return out


def _list_learned(w: int) -> None:
    """The shipped learned laws (controllers/policies), with their training record."""
    from rimp_arm.config.learned import read_policy, shipped

    print("learned laws (--controller learned:NAME, or learned:PATH.json of `rimp-arm train`):")
    for name, path in shipped().items():
        label = f"learned:{name}"
        try:
            data = read_policy(path)
        except ScenarioError as exc:
            print(f"  {label:{w}s} (invalid: {exc})")
            continue
        rec = data.get("record", {})
        r, b = rec.get("reward", {}), rec.get("budget", {})
        print(
            f"  {label:{w}s} a {data['kind']} per-joint policy for the {data['model']} arm at "
            f"{data['period_s']:g} s, {b.get('episodes', '?')} training episodes"
        )
        if {"train", "held_out", "law24_held_out"} <= set(r):
            print(
                f"      reward per step: training {r['train']:.4f}, held-out {r['held_out']:.4f}"
                f" (law (24) at nominal K_p: {r['law24_train']:.4f}, {r['law24_held_out']:.4f})"
            )
        if "trained_by" in rec:
            print(f"      trained by: {rec['trained_by']}")


def cmd_list(args: argparse.Namespace) -> int:
    from rimp_arm.config.scenario import load
    from rimp_arm.controllers import REGISTRY
    from rimp_arm.model import canonical_variant
    from rimp_arm.plants import PLANTS

    try:
        model = canonical_variant(args.model)
    except ValueError as exc:
        raise ScenarioError(f"--model {args.model}: {exc}") from None
    defaults = list_defaults(model)
    names = [*bundled(), *REGISTRY, *PLANTS]
    w = max(len(n) for n in names) + 2
    print("scenarios:")
    for name, path in bundled().items():
        try:
            desc = load(str(path))["scenario"]["description"]
        except ScenarioError as exc:
            desc = f"(invalid: {exc})"
        print(f"  {name:{w}s} {desc}")
    print(f"controllers (defaults as runs on the {model} arm use them; --model for another):")
    for name, cls in REGISTRY.items():
        print(f"  {name:{w}s} {_summary(cls.__doc__)}")
        for key, p in cls.params.items():
            value = defaults[name][key]
            measured = p.nominal is not None and value is not p.default
            note = f" (this arm's; without a plant {_shown(p.default)})" if measured else ""
            print(f"      {key} = {_shown(value)}{note}: {p.doc}")
    _list_learned(w)
    print("models ([scenario] model):")
    for name, cls in PLANTS.items():
        print(f"  {name:{w}s} {cls.description}")
        print(f"      channels: {', '.join(c.name for c in cls.channels) or '(none)'}")
        print(f"      command: {cls.command[0]} ({cls.command[1]})")
        print(f"      events: {', '.join(cls.events)}")
        print(f"      per-simulation [plant] keys: {', '.join(cls.per_sim_params)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rimp-arm", description=__doc__)
    p.add_argument("--version", action="version", version=f"rimp-arm {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    r = command(
        sub,
        "run",
        "run a scenario (bundled name or TOML path)",
        "rimp-arm run pressure_drop --controller fixed_p --set plant.payload_mass=30 "
        "--metrics out/m.json --plot out/m.png",
    )
    r.add_argument("scenario")
    r.add_argument("--controller", help="replace [controller].name")
    add_set(r, "override a scenario key (repeatable); VALUE is TOML")
    r.add_argument("--metrics", metavar="PATH", help="write the metrics as JSON")
    r.add_argument("--quiet", action="store_true", help="print nothing but errors")
    r.add_argument(
        "--mcap", metavar="PATH", help="write an MCAP log for Foxglove (1 kHz state, 3D arm)"
    )
    r.add_argument("--rrd", metavar="PATH", help="write a Rerun recording (.rrd)")
    r.add_argument("--spawn", action="store_true", help="stream to a Rerun viewer it starts")
    r.add_argument(
        "--connect",
        metavar="URL",
        nargs="?",
        const="",
        help="stream to a running Rerun viewer (default rerun+http://127.0.0.1:9876/proxy)",
    )
    r.add_argument(
        "--plot", metavar="PATH.png", help="write a figure: error in LSB, gains, pressures"
    )
    r.set_defaults(func=cmd_run)
    ls = command(
        sub,
        "list",
        "list bundled scenarios, controllers (with the defaults runs use) and models",
        "rimp-arm list --model electric",
    )
    ls.add_argument(
        "--model",
        default="rimp1000",
        help="the arm whose measured values the laws' defaults follow (default rimp1000)",
    )
    ls.set_defaults(func=cmd_list)
    v = command(
        sub,
        "view",
        "open a Rerun recording (.rrd) in the Rerun viewer",
        "rimp-arm view out/payload_drop.rrd",
    )
    v.add_argument("path", metavar="PATH.rrd")
    v.add_argument("--print-command", action="store_true", help=argparse.SUPPRESS)
    v.set_defaults(func=cmd_view)
    from rimp_arm.studies.reproduce import add_parsers

    add_parsers(sub)  # reproduce, identify
    from rimp_arm.studies.sweep import add_parsers as _sweep

    _sweep(sub)
    from rimp_arm.studies.tune import add_parsers as _tune

    _tune(sub)
    from rimp_arm.studies.claims.command import add_parsers as _judge

    _judge(sub)
    from rimp_arm.studies.train import add_parsers as _train

    _train(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"rimp-arm: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        cause = exc.__cause__  # an error after the signal (`signals.Interrupted`): say it
        then = f" (then: {type(cause).__name__}: {cause})" if cause is not None else ""
        print(f"rimp-arm: interrupted{then}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `rimp-arm list | head`: the reader left, nothing to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a file that cannot be written, a full disk
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"rimp-arm: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a run that failed: one line, never a traceback
        print(f"rimp-arm: error: the run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        if os.environ.get("RIMP_ARM_TRACEBACK"):
            raise
        return 1


if __name__ == "__main__":
    sys.exit(main())
