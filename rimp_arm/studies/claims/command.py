"""`rimp-arm judge FILE.toml`: judge a user's declared claims (`declare`) with the judge
(`judge`), print a verdict line per claim and write DIR/report.md and DIR/verdicts.json.

The output folder behaves as `rimp-arm reproduce`'s: checked before any work, an earlier
judge in it refused unless --resume or --overwrite; each finished claim is kept at once as
DIR/claims/<slug>-<hash of its declaration>.json, so a Ctrl-C (exit 130) keeps the finished
claims (the report then says what finished) and --resume judges only the rest.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import shutil
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rimp_arm.errors import ScenarioError

if TYPE_CHECKING:
    from rimp_arm.studies.claims.declare import Claim
    from rimp_arm.studies.claims.judge import ClaimResult, Judgement

_KIND = {"paper": "paper's claim", "observation": "testbed observation"}
#: what a judge keeps in its folder
CLAIMS_DIR, REPORT, VERDICTS = "claims", "report.md", "verdicts.json"


def judge_file(
    path: str | Path,
    out: str | Path = "out/judge",
    *,
    quick: bool = False,
    resume: bool = False,
    overwrite: bool = False,
    echo: Callable[[str], None] | None = None,
    workers: int = 0,
    scheduler: str | None = None,
    variants: bool = True,
) -> list[ClaimResult]:
    """Judge every claim of a claims file; write out/report.md and out/verdicts.json;
    return the results in the file's order. Every check (the file, its claims against the
    engine, --out) comes before any run (ScenarioError). On KeyboardInterrupt the report
    holds the finished claims, marked interrupted, and it is raised; resume=True reuses
    the kept results of unchanged claims. workers > 0 (or a scheduler) judges the claims
    as jobs on a Dask cluster (`studies.cluster.run_jobs`), each kept as it finishes; the
    verdicts are those of workers = 0, claim for claim (each claim is deterministic)."""
    from rimp_arm.files import write_json_atomic
    from rimp_arm.signals import interrupt_behind
    from rimp_arm.studies.claims.declare import parse_claims
    from rimp_arm.studies.claims.judge import conditions, judge_claim, load_result, result_path

    echo = echo or (lambda s: None)
    from rimp_arm.studies.claims.declare import resolve_claims

    path, out = resolve_claims(path), Path(out)
    claims = parse_claims(path)
    if not variants:  # the declared claims only, their sensitivity rows left out
        claims = [c for c in claims if not c.variant_of]
    from rimp_arm.studies.cluster import check_workers

    check_workers(scheduler, None if scheduler and not workers else workers, allowed_min=0)
    check_out(out, resume, overwrite)
    folder = _start(out, overwrite)
    done: dict[int, ClaimResult] = {}

    def finished() -> list[ClaimResult]:
        return [done[i] for i in sorted(done)]

    def keep(i: int, result: ClaimResult) -> None:
        write_json_atomic(result_path(folder, claims[i], quick), result.to_json())
        done[i] = result
        echo(
            f"rimp-arm judge: claim {i + 1}/{len(claims)} {claims[i].name!r}: {result.verdict}"
            + (f" ({result.reason})" if result.reason else "")
        )

    try:
        todo = {}
        for i, claim in enumerate(claims):
            where = result_path(folder, claim, quick)
            kept = load_result(where, claim.key(quick)) if resume else None
            head = f"rimp-arm judge: claim {i + 1}/{len(claims)} {claim.name!r}"
            if kept is not None:
                echo(f"{head}: kept from {where}")
                done[i] = kept
            elif workers or scheduler:
                todo[i] = (_judge_job, claim, quick)
            else:
                echo(
                    f"{head}: {claim.law} on {claim.scenario}, the nominal condition and "
                    f"{conditions(claim, quick)} held-out conditions"
                    + (" (and again under the control)" if claim.control else "")
                )
                result = judge_claim(claim, quick, echo)
                write_json_atomic(where, result.to_json())
                done[i] = result
                echo(f"  {result.verdict}" + (f" ({result.reason})" if result.reason else ""))
        if todo:
            from rimp_arm.studies.cluster import run_jobs

            echo(f"rimp-arm judge: {len(todo)} claims on the cluster")
            run_jobs(todo, None if scheduler else workers, scheduler=scheduler, on_result=keep)
    except BaseException as exc:
        if not interrupt_behind(exc):
            raise
        write_report(out, path, claims, finished(), quick, interrupted=True)
        raise KeyboardInterrupt from exc
    results = finished()
    write_report(out, path, claims, results, quick)
    current = {result_path(folder, c, quick).name for c in claims}
    for f in folder.glob("*.json"):  # results of declarations no longer in the file
        if f.name not in current:
            f.unlink(missing_ok=True)
    return results


def _judge_job(claim: Claim, quick: bool) -> ClaimResult:
    """One claim judged on a worker (its law file, if any, imported there by validation)."""
    from rimp_arm.studies.claims.judge import judge_claim

    return judge_claim(claim, quick)


def check_out(out: Path, resume: bool, overwrite: bool) -> None:
    """Refuse before any work: --resume with --overwrite, an --out that cannot be a
    writable directory, and an --out with an earlier judge unless --resume or --overwrite."""
    from rimp_arm.config.options import check_out_dir

    if resume and overwrite:
        raise ScenarioError(
            "--resume and --overwrite: give one (reuse the earlier judge's finished claims, "
            "or replace it)"
        )
    check_out_dir("--out", out)
    earlier = [n for n in (REPORT, VERDICTS, CLAIMS_DIR) if (out / n).exists()]
    if earlier and not resume and not overwrite:
        raise ScenarioError(
            f"--out {out}: holds an earlier judge ({', '.join(earlier)}); give --resume to "
            "reuse its finished claims, --overwrite to replace it, or another --out"
        )


def _start(out: Path, overwrite: bool) -> Path:
    if overwrite:
        shutil.rmtree(out / CLAIMS_DIR, ignore_errors=True)
        for name in (REPORT, VERDICTS):
            (out / name).unlink(missing_ok=True)
    folder = out / CLAIMS_DIR
    folder.mkdir(parents=True, exist_ok=True)
    return folder


# --------------------------------------------------------------------------- the lines


def _f(x: Any, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def _interval(d: dict[str, Any]) -> str:
    if not (math.isfinite(d["lo"]) and math.isfinite(d["hi"])):
        return f"{_f(d['value'])} (no interval)"
    return f"{_f(d['value'])} [{_f(d['lo'])}, {_f(d['hi'])}]"


def _share(fam: dict[str, Any]) -> str:
    return f"{fam['k']}/{fam['n']} = {fam['share']:.3f} [{fam['lo']:.3f}, {fam['hi']:.3f}]"


def _control_word(r: ClaimResult) -> str:
    if r.control is None:
        return "none declared"
    return f"{r.control.verdict}" + (" (not rejected)" if r.control.verdict != "FAILS" else "")


def verdict_line(r: ClaimResult) -> str:
    """One claim's verdict for stdout: name, verdict, the nominal value with its interval,
    the family's share with its interval, the conditions."""
    d = r.declaration
    thr = next(iter(d["threshold"].items()))
    j = r.judgement
    line = (
        f"{r.name}: {r.verdict}{' (quick)' if r.quick else ''}"
        + (f" ({r.reason})" if r.reason else "")
        + f"; nominal {_interval(j.nominal)} {thr[0].replace('_', ' ')} {thr[1]:g}"
        + f"; family {_share(j.family)} passing, needs >= {d['family_share']:g}"
        + f"; {j.family['n']} conditions"
    )
    if r.control is not None:
        line += f"; control {_control_word(r)}"
    return line


# --------------------------------------------------------------------------- the report


def write_report(
    out: Path,
    path: Path,
    claims: Sequence[Claim],
    results: Sequence[ClaimResult],
    quick: bool,
    interrupted: bool = False,
) -> None:
    """out/report.md (atomically) and out/verdicts.json: the verdicts table, how to read
    it, and per claim its declaration, nominal interval, family and control."""
    import mujoco

    from rimp_arm._version import __version__
    from rimp_arm.files import write_atomic, write_json_atomic
    from rimp_arm.studies.claims import stats

    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    cmd = f"rimp-arm judge {path} --out {out}" + (" --quick" if quick else "")
    lines = [f"# rimp-arm judge: {path.name}", ""]
    if interrupted:
        done = {r.name for r in results}
        left = [c.name for c in claims if c.name not in done]
        lines += [
            f"**Interrupted** after {len(results)} of {len(claims)} claims: not judged: "
            + ", ".join(f"{n!r}" for n in left)
            + f". `{cmd} --resume` judges the rest (the finished ones are kept in "
            f"`{CLAIMS_DIR}/`).",
            "",
        ]
    if quick:
        lines += [
            "**Quick** (`--quick`): at most 4 held-out conditions per claim, the scenarios "
            "and their events unchanged; fewer conditions give wider intervals and more "
            "UNDECIDED verdicts. These verdicts are marked quick.",
            "",
        ]
    lines += [
        f"From `{path}` (SHA-256 {sha[:16]}...); rimp-arm {__version__}, MuJoCo "
        f"{mujoco.__version__}. Command: `{cmd}`.",
        "",
        "## Verdicts",
        "",
        *verdict_table(results, conditions=True),
    ]
    headline = [r for r in results if not r.declaration.get("variant_of")]
    lines += [
        "",
        "## How to read the verdicts",
        "",
        "HOLDS: the statistic's 95% interval at the nominal condition (the scenario as given, "
        "with the claim's overrides and its `nominal` keys) lies on the passing side of the "
        "threshold, and the 95% "
        "Clopper-Pearson interval of the share of held-out conditions where the statistic "
        "passes lies at or above the declared share (`family_share`, default 0.9: the "
        'paper\'s "very rarely" read as "in at most 1 condition in 10"). FAILS: the '
        "nominal interval lies on the failing side, or the family's interval below the "
        "declared share. UNDECIDED: anything else, and a claim that would HOLD but whose "
        'negative control did not come out FAILS ("control not rejected"; a claim that '
        "FAILS keeps FAILS, the reason said). A verdict is never rounded into a pass.",
        "",
        "The nominal interval resamples the sampling instants of the judged window in "
        "blocks (a circular block bootstrap, block length by Politis-White estimated on "
        f"the per-instant indicator or squared error, {stats.REPS} resamples, percentile, "
        "the claim's seed): consecutive instants are autocorrelated, so a binomial interval "
        "over them would be too narrow. A maximum, or a figure of the 1 kHz steps, has no "
        f"interval: it is decided only {stats.FAR:.0%} of the threshold away from it. Every joint "
        "is judged: the one least favourable to the claim decides (the smallest value for "
        "`at least`, the largest for `at most`). A run that diverged or lost tracking fails "
        "its condition.",
        "",
    ]
    lines += sensitivity_lines(results)
    by_name = {c.name: c for c in claims}
    for r in headline:
        lines += _claim_lines(r, by_name.get(r.name))
    write_atomic(out / REPORT, lambda tmp: Path(tmp).write_text("\n".join(lines)))
    blob = {
        "claims_file": str(path),
        "claims_sha256": sha,
        "quick": quick,
        "interrupted": interrupted,
        "rimp_arm_version": __version__,
        "mujoco_version": mujoco.__version__,
        "results": [r.to_json() for r in results],
    }
    write_json_atomic(out / VERDICTS, blob)


def verdict_table(results: Sequence[ClaimResult], conditions: bool = False) -> list[str]:
    """The verdicts of the declared claims (not their sensitivity rows) as a Markdown table,
    with a column of the conditions judged when `conditions`; no wall times, so that a report
    quoting it is the same however it was run."""
    n_head, n_sep = (" conditions |", "---|") if conditions else ("", "")
    lines = [
        "| claim | kind | verdict | nominal (95% interval) | threshold | family: passing "
        f"(95% interval) | needs |{n_head} control |",
        f"|---|---|---|---|---|---|---|{n_sep}---|",
    ]
    for r in results:
        if r.declaration.get("variant_of"):
            continue
        d, j = r.declaration, r.judgement
        op, x = next(iter(d["threshold"].items()))
        verdict = f"**{r.verdict}**" + (" (quick)" if r.quick else "")
        verdict += f" ({r.reason})" if r.reason else ""
        n = f" {j.family['n']} |" if conditions else ""
        lines.append(
            f"| {r.name} | {_KIND[d['kind']]} | {verdict} | {_interval(j.nominal)} "
            f"| {op.replace('_', ' ')} {x:g} | {_share(j.family)} | >= {d['family_share']:g} "
            f"|{n} {_control_word(r)} |"
        )
    return lines


def sensitivity_lines(results: Sequence[ClaimResult]) -> list[str]:
    """## Sensitivity: per claim with [claim.sensitivity], each declared choice's verdict
    beside the claim's own, and whether it moved the verdict."""
    by_parent: dict[str, list[ClaimResult]] = {}
    for r in results:
        if parent := r.declaration.get("variant_of"):
            by_parent.setdefault(parent, []).append(r)
    if not by_parent:
        return []
    own = {r.name: r for r in results if not r.declaration.get("variant_of")}
    lines = [
        "## Sensitivity",
        "",
        "Each row is the claim judged again with one declared choice changed (its negative "
        "control is the claim's own, not repeated); **moved** marks a verdict other than "
        "the claim's.",
        "",
        "| claim | choice | value | verdict | nominal (95% interval) | family: passing | moved |",
        "|---|---|---|---|---|---|---|",
    ]
    for parent, variants in by_parent.items():
        head = own.get(parent)
        if head is not None:
            lines.append(
                f"| {parent} | (as declared) | | {head.verdict} | "
                f"{_interval(head.judgement.nominal)} | {_share(head.judgement.family)} | |"
            )
        for r in variants:
            choice, value = r.declaration["variant"]
            moved = head is not None and r.verdict != head.verdict
            lines.append(
                f"| {parent} | `{choice}` | {value} | {r.verdict} | "
                f"{_interval(r.judgement.nominal)} | {_share(r.judgement.family)} | "
                f"{'**moved**' if moved else 'no'} |"
            )
    moved = [
        f"{r.declaration['variant'][0]} = {r.declaration['variant'][1]}"
        for rs in by_parent.values()
        for r in rs
        if r.declaration["variant_of"] in own
        and r.verdict != own[r.declaration["variant_of"]].verdict
    ]
    lines += ["", f"Choices that move a verdict: {', '.join(moved) if moved else 'none'}.", ""]
    return lines


def _claim_lines(r: ClaimResult, claim: Claim | None) -> list[str]:
    d, j = r.declaration, r.judgement
    op, x = next(iter(d["threshold"].items()))
    lines = [f"## {r.name}", ""]
    if d["quote"]:
        lines += [f"> {d['quote']}", ""]
    kind = "a claim of the paper" if d["kind"] == "paper" else "an observation of the testbed"
    lines.append(f"- {kind}" + (f"; {d['source']}" if d["source"] else ""))
    stat = claim.statistic.describe() if claim else str(d["statistic"])
    lines += [
        f"- law `{d['law']}`, scenario `{d['scenario']}`"
        + (
            "; overrides: " + ", ".join(f"`{k} = {v!r}`" for k, v in d["overrides"].items())
            if d["overrides"]
            else ""
        ),
        f"- statistic: {stat}, {_joints_word(d)}; threshold: {op.replace('_', ' ')} {x:g}",
        *_relative_lines(d),
        f"- verdict: **{r.verdict}**"
        + (" (quick)" if r.quick else "")
        + (f" ({r.reason})" if r.reason else "")
        + f"; judged in {r.wall_s:.1f} s",
        "",
        "### Nominal condition",
        "",
        _nominal_text(j),
        "",
        "### Held-out family",
        "",
    ]
    lines += _family_lines(r, j)
    if r.control is not None:
        c = d["control"]
        what = ", ".join(
            ([f"law `{c['law']}`"] if c["law"] else [])
            + [f"`{k} = {v!r}`" for k, v in c["overrides"].items()]
        )
        if c.get("swap"):
            what = "the comparison reversed (the reference's run over the claim's)"
        cj = r.control
        did = "it did" if cj.verdict == "FAILS" else "it did not: control not rejected"
        lines += [
            "### Negative control",
            "",
            f"The claim judged again with {what}, on the same conditions: **{cj.verdict}** "
            f"(it must come out FAILS; {did}). "
            f"Nominal {_interval(cj.nominal)} ({cj.nominal['side']}); family "
            f"{_share(cj.family)} passing ({cj.family['side']}).",
            "",
        ]
    if r.notes:
        lines += ["Notes:", "", *(f"- {n}" for n in r.notes), ""]
    return lines


def _joints_word(d: dict[str, Any]) -> str:
    rule = d["statistic"].get("joints", "worst")
    if d["statistic"]["metric"] == "tool_path_rms_mm":
        return "one figure of the run"
    return {"worst": "every joint (the least favourable decides)", "most": "on most joints "
            "(more than half)", "any": "on any joint (the most favourable decides)"}.get(
        rule, f"the {rule} joint")  # fmt: skip


def _relative_lines(d: dict[str, Any]) -> list[str]:
    """The reference of a relative claim, and K(0), as the report states them."""
    out = []
    ref = d.get("relative_to")
    if ref:
        what = [f"law `{ref['law']}`"] if ref["law"] else ["the claim's own run"]
        what += [f"`{k} = {v!r}`" for k, v in ref["overrides"].items()]
        if ref.get("window") is not None:
            what.append(f"window {ref['window']}")
        out.append(
            "- relative to: " + ", ".join(what) + " at the same condition: the figure is "
            "the ratio of the claim's run's to this one's, joint by joint"
        )
    if d.get("start_gains") is not None:
        out.append(f"- K(0) = {d['start_gains']:g} K* for every model-reference law")
    if d.get("scenarios"):
        out.append("- the family's paths, in turn: " + ", ".join(f"`{x}`" for x in d["scenarios"]))
    if d.get("nominal"):
        out.append(
            "- the nominal condition: "
            + ", ".join(f"`{k} = {v!r}`" for k, v in d["nominal"].items())
            + " (inside the family; the scenario's own value lies outside it)"
        )
    return out


def _nominal_text(j: Judgement) -> str:
    n = j.nominal
    joint = f" ({n['joint']})" if n.get("joint") else ""
    where = {"pass": "on the passing side", "fail": "on the failing side"}.get(
        n["side"], "across the threshold"
    )
    text = f"{_interval(n)}{joint}: {where}. Interval: {n['method']}"
    if n["n"]:
        text += f"; {n['n']} sampling instants"
    return text + "."


def _family_lines(r: ClaimResult, j: Judgement) -> list[str]:
    d, fam = r.declaration, j.family
    drawn = d["family"]
    where = {"pass": "at or above", "fail": "below"}.get(fam["side"], "across")
    lines = [
        (
            "Drawn uniformly, seed "
            f"{d['seed']}: "
            + ", ".join(
                f"`{k}` in [{b[0]:g}, {b[1]:g}]" + (" (integers)" if len(b) > 2 else "")
                for k, b in drawn.items()
            )
            if drawn
            else "Nothing drawn: every condition is the nominal one"
        )
        + f". {fam.get('drawn', fam['n'])} of the declared {d['conditions']} conditions "
        f"judged, {fam['n']} distinct (conditions drawn alike count once: runs are "
        "deterministic).",
        "",
        f"Passing: {_share(fam)} (Clopper-Pearson 95%), {where} the declared share "
        f"{d['family_share']:g}.",
        "",
    ]
    keys = list(drawn)
    path = bool(d.get("scenarios"))
    lines += [
        "| # | " + ("scenario | " if path else "") + "".join(f"`{k}` | " for k in keys)
        + "statistic | joint | passes |",
        "|---" * (len(keys) + 4 + path) + "|",
    ]  # fmt: skip
    for i, row in enumerate(fam["conditions"]):
        vals = (f"{row.get('scenario')} | " if path else "") + " | ".join(
            _f(row["values"][k], 5) for k in keys
        )
        ok = "yes" if row["holds"] else ("no" + (f" ({row['problem']})" if row["problem"] else ""))
        ok += f" ({row['note']})" if row.get("note") else ""
        lines.append(
            f"| {i} | {vals}{' | ' if keys else ''}{_f(row['value'])} | {row['joint']} | {ok} |"
        )
    lines.append("")
    return lines


# --------------------------------------------------------------------------- CLI


def add_parsers(sub) -> None:
    """Register `rimp-arm judge` on the CLI's subparsers."""
    from rimp_arm.config.options import command

    j = command(
        sub,
        "judge",
        "judge declared claims about a law: nominal interval, held-out family, verdict",
        "rimp-arm judge my_claims.toml --out out/judge --quick",
    )
    j.add_argument(
        "file",
        metavar="FILE.toml",
        help="a claims file ([[claim]] tables), or a bundled one by name (scenarios/claims): "
        "section4, section3 (the paper's claims), map (where the sampled laws hold), "
        "learned (the learned laws beside the paper's), plant_terms",
    )
    j.add_argument("--out", default="out/judge", help="report directory")
    j.add_argument(
        "--quick",
        action="store_true",
        help="at most 4 held-out conditions per claim (the scenarios unchanged); the "
        "verdicts are marked quick",
    )
    j.add_argument(
        "--resume",
        action="store_true",
        help="reuse the finished claims kept in --out (those whose declaration is unchanged)",
    )
    j.add_argument("--overwrite", action="store_true", help="replace an earlier judge in --out")
    j.add_argument(
        "--workers",
        type=int,
        default=0,
        help="judge the claims on a Dask LocalCluster of N worker processes (0: here, in "
        "order; the verdicts are the same)",
    )
    j.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="judge the claims on a running Dask cluster instead",
    )
    j.add_argument("--quiet", action="store_true", help="print only the verdicts")
    j.set_defaults(func=cmd_judge)


def cmd_judge(args: argparse.Namespace) -> int:
    """0 when the claims were judged (whatever the verdicts), 2 (ScenarioError, raised
    to the CLI) for a bad file or option before any work, 130 on Ctrl-C."""
    from rimp_arm.signals import Interrupted

    out = Path(args.out)

    def echo(s: str) -> None:
        if not args.quiet:
            print(s, file=sys.stderr, flush=True)

    with Interrupted() as interrupted:
        try:
            results = judge_file(
                args.file,
                out,
                quick=args.quick,
                resume=args.resume,
                overwrite=args.overwrite,
                echo=echo,
                workers=args.workers,
                scheduler=args.scheduler,
            )
        except KeyboardInterrupt:
            name = signal.Signals(interrupted.signal or signal.SIGINT).name
            print(
                f"\nrimp-arm judge: {name}: interrupted; the finished claims are in "
                f"{out / REPORT}; --resume judges the rest",
                file=sys.stderr,
            )
            return 130
    for r in results:
        print(verdict_line(r))
    print(f"report: {out / REPORT}")
    return 0
