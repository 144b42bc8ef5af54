"""The `rimp-arm` command: run scenarios, list what is bundled."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from rimp_arm.scenario import ScenarioError, bundled, parse_value

EXIT_USAGE = 2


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


def write_json_atomic(path: Path, obj) -> None:
    """Write JSON so that an interrupted run never leaves a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2, allow_nan=True)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _parse_sets(items: list[str]) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise ScenarioError(f"--set {item}: use section.key=value")
        key, value = item.split("=", 1)
        out[key.strip()] = parse_value(value.strip())
    return out


def cmd_run(args: argparse.Namespace) -> int:
    from rimp_arm.runner import format_table, load_for_run, run_scenario

    def note(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr)

    scn = load_for_run(args.scenario, _parse_sets(args.set), args.controller, note)
    progress = None if args.quiet else _progress_printer()
    result = run_scenario(scn, progress=progress)
    if args.metrics:
        write_json_atomic(Path(args.metrics), result.metrics)
    if not args.quiet:
        print(format_table(result.metrics))
        if args.metrics:
            print(f"metrics written to {args.metrics}")
    return 1 if result.metrics["diverged"] else 0


def cmd_list(args: argparse.Namespace) -> int:
    from rimp_arm.controllers import REGISTRY
    from rimp_arm.model import VARIANTS
    from rimp_arm.scenario import load

    print("scenarios:")
    for name, path in bundled().items():
        try:
            desc = load(str(path))["scenario"]["description"]
        except ScenarioError as exc:
            desc = f"(invalid: {exc})"
        print(f"  {name:22s} {desc}")
    print("controllers:")
    for name, cls in REGISTRY.items():
        doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
        print(f"  {name:22s} {doc}")
        for key, p in cls.params.items():
            print(f"      {key} = {p.default!r}: {p.doc}")
    print("models:")
    for v in VARIANTS:
        print(f"  {v}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rimp-arm", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scenario (bundled name or TOML path)")
    r.add_argument("scenario")
    r.add_argument("--controller", help="replace [controller].name")
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a scenario key (repeatable); VALUE is TOML",
    )
    r.add_argument("--metrics", metavar="PATH", help="write the metrics as JSON")
    r.add_argument("--quiet", action="store_true", help="print nothing but errors")
    r.set_defaults(func=cmd_run)
    ls = sub.add_parser("list", help="list bundled scenarios, controllers and models")
    ls.set_defaults(func=cmd_list)
    from rimp_arm.reproduce import add_parsers

    add_parsers(sub)  # reproduce, identify
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"rimp-arm: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("rimp-arm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
