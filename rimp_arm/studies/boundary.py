"""Where the sampled laws hold (beyond the paper): the hydraulic arm re-sized from soft to
stiff, times the sampling period, times the payload, for laws (i), (ii) and the fixed-gain
(24); the figure of merit is the worst joint's fraction of sampling instants within 1 LSB
after settle on `pressure_drop` (the paper's case (i), whose claim is "very rarely exceeded
one bit"), plotted against the arm's lowest oil-column mode and the sampling period.

The re-sizing is `[plant].actuator_scale` (piston areas and valve flow together, so the
arm keeps its speed and only its stiffness changes: with the hose volume fixed the
oil-column stiffness grows with the square of the area, the mode about with the area).
The runs go through the sweep machinery (`rimp_arm.studies.sweep.sweep`); the lowest mode of each
sizing and payload is the analytic one (`sizing.lowest_mode_on_paths`) over the poses of
the scenario's path.

The hypothesis judged (an independent review fitted it to its runs): "(24) meets the
1-LSB claim only when the lowest mode is at or above the sampling Nyquist frequency
1/(2T)". It is refuted by any cell that meets the claim below the Nyquist frequency, and
untested when no cell lies below it. Its negative control is the same test with the
threshold at 4x the Nyquist frequency, which the map must refute for the test to mean
anything (a cell meeting the claim between f_N and 4 f_N).

Cells whose highest oil-column mode the physics step does not resolve are marked and left
out of the verdicts: MuJoCo's semi-implicit step couples the valve's pressures (advanced
by the plugin with the step's new velocity) and the joint's velocity like a symplectic
Euler step of the oil spring, stable for omega h < 2. At omega h = 1.70 (scale 1.6, empty)
the results at 1 ms equal those at 0.25 ms within 1 point; at 2.3 (scale 2.24, empty) the
waist keeps 81% instead of 94% (tests/test_boundary.py checks both).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.model import JOINTS

SCENARIO = "pressure_drop"
#: (label, controller): the laws mapped
LAWS = (
    ("(i) (22)+(23)", "sampled_velocity_profile"),
    ("(ii) (24)+(23)", "sampled_proportional"),
    ("fixed-gain (24)", "fixed_p"),
)
LAW_OF = {ctrl: label for label, ctrl in LAWS}
#: actuator_scale of rimp1000: lowest mode on the path about 6-50 Hz at the rated 40 kg,
#: 13-100 Hz empty; below 0.1 the arm cannot hold 40 kg after the supply drop
SCALES = (0.1, 0.14, 0.2, 0.28, 0.4, 0.56, 0.8, 1.12, 1.6, 2.24, 3.2, 4.5)
PERIODS = (0.01, 0.025, 0.05, 0.1)  # s
QUICK_SCALES = (0.14, 0.4, 1.12, 2.24)
QUICK_PERIODS = (0.025, 0.1)
EMPTY_KG = 1e-3  # MuJoCo needs a mass > 0: 1 g is "empty"
VERY_RARELY = 0.95  # the 1-LSB claim: at least 95% of instants within 1 LSB
#: the largest omega_max h (highest oil-column mode, rad/s, times the physics step) at which
#: a cell counts as resolved: 90% of the symplectic-Euler limit 2
RESOLVED_OMEGA_H = 1.8


@dataclass
class BoundaryMap:
    """The map's cells (one row per law x sizing x period x payload) and its verdicts."""

    cells: list[dict[str, Any]]
    verdicts: dict[str, dict[str, Any]]
    quick: bool
    duration_s: float


def _modes(scales: Sequence[float], payloads: Sequence[float]) -> dict:
    """(scale, payload) -> (lowest mode Hz, highest mode Hz, physics step s) on the path."""
    from rimp_arm.model import Sizing, load_model
    from rimp_arm.studies.sizing import modes_on_paths

    out = {}
    for s in scales:
        for kg in payloads:
            model = load_model("rimp1000", payload_mass=kg, sizing=Sizing(actuator_scale=s))
            low, _, high = modes_on_paths(model, [SCENARIO])
            out[(s, kg)] = (low, high, float(model.opt.timestep))
    return out


def judge_nyquist(cells: Sequence[dict[str, Any]], law: str, factor: float = 1.0) -> dict:
    """The hypothesis "law meets the 1-LSB claim only when the lowest mode >= factor x the
    Nyquist frequency": refuted by a cell that meets it below; how often the converse (the
    claim met at or above) holds is reported too."""
    mine = [c for c in cells if c["law"] == law and c["resolved"]]
    met = [c["lowest_mode_hz"] / c["nyquist_hz"] for c in mine if c["meets"]]
    below = [c for c in mine if c["lowest_mode_hz"] < factor * c["nyquist_hz"]]
    above = [c for c in mine if c["lowest_mode_hz"] >= factor * c["nyquist_hz"]]
    exceptions = [c for c in below if c["meets"]]
    return {
        "law": law,
        "factor": factor,
        "cells_below": len(below),
        "cells_above": len(above),
        "met_below": len(exceptions),
        "met_above": sum(c["meets"] for c in above),
        "holds": None if not below else not exceptions,
        "lowest_ratio_met": min(met) if met else None,
        "exceptions": [
            (c["actuator_scale"], c["payload_kg"], c["period_s"], c["lowest_mode_hz"])
            for c in exceptions
        ],
    }


def boundary_frequency(cells: Sequence[dict[str, Any]], law: str, period: float) -> float | None:
    """The lowest mode (Hz) above which every cell of law at period meets the claim (the
    lowest passing mode such that no failing cell lies above it); None if none does."""
    mine = sorted(
        (c for c in cells if c["law"] == law and c["period_s"] == period and c["resolved"]),
        key=lambda c: c["lowest_mode_hz"],
    )
    best = None
    for i in range(len(mine) - 1, -1, -1):
        if not mine[i]["meets"]:
            break
        best = mine[i]["lowest_mode_hz"]
    return best


def _axes(quick: bool) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """The map's sizings, periods (s) and payloads (kg)."""
    from rimp_arm.model import RATED_PAYLOAD

    if quick:
        return QUICK_SCALES, QUICK_PERIODS, (RATED_PAYLOAD["rimp1000"],)
    return SCALES, PERIODS, (EMPTY_KG, RATED_PAYLOAD["rimp1000"])


def map_size(quick: bool = False) -> int:
    """The map's simulations: laws x sizings x periods x payloads."""
    scales, periods, payloads = _axes(quick)
    return len(LAWS) * len(scales) * len(periods) * len(payloads)


def run_map(
    quick: bool = False,
    workers: int | None = None,
    out: Path | None = None,
    note: Callable[[str], None] | None = None,
    *,
    resume: bool = False,
    progress: bool | None = False,
) -> BoundaryMap:
    """Run the map on the sweep machinery (a Dask LocalCluster of `workers` processes, None:
    one per core). out: the sweep's directory (results.parquet), None for none kept; an
    earlier map there is replaced, or with resume finished (its chunks kept). progress:
    the sweep's."""
    from rimp_arm.studies.sweep import sweep

    scales, periods, payloads = _axes(quick)
    duration = 8.0 if quick else 12.0
    modes = _modes(scales, payloads)
    # a run that fails (a law unstable at a soft sizing) is frozen in its batch alone
    df = sweep(
        SCENARIO,
        controllers=[c for _, c in LAWS],
        grid={
            "plant.actuator_scale": list(scales),
            "controller.period": list(periods),
            "plant.payload_mass": list(payloads),
        },
        overrides={"scenario.model": "rimp1000", "scenario.duration": duration},
        out=out,
        overwrite=not resume,  # the map's own folder of the report: a rerun replaces it
        resume=resume,
        workers=workers,
        progress=progress,
        note=note,
    )
    cells = [_cell(row, modes) for row in df.to_dict("records")]
    return BoundaryMap(cells, judge_map(cells, periods), quick, duration)


def _cell(row: dict[str, Any], modes: dict) -> dict[str, Any]:
    """One cell of the map from a sweep row: its law, sizing, period, payload, modes and
    worst-joint within-1-LSB (0 for a run that failed)."""
    s, kg, per = row["plant.actuator_scale"], row["plant.payload_mass"], row["controller.period"]
    within = [row[f"joints.{j}.within_1lsb_after_settle"] for j in JOINTS]
    bad = bool(row["diverged"]) or bool(row["lost_tracking"]) or not np.all(np.isfinite(within))
    worst = 0.0 if bad else float(min(within))
    low, high, h = modes[(s, kg)]
    return {
        "law": LAW_OF[row["controller"]],
        "actuator_scale": float(s),
        "payload_kg": float(kg),
        "period_s": float(per),
        "nyquist_hz": 0.5 / float(per),
        "lowest_mode_hz": low,
        "highest_mode_hz": high,
        "omega_h": 2 * np.pi * high * h,
        "resolved": 2 * np.pi * high * h <= RESOLVED_OMEGA_H,
        "worst_within_1lsb": worst,
        "within_1lsb": [float(x) for x in within],
        "failed": bad,
        "meets": worst >= VERY_RARELY,
    }


def judge_map(cells: Sequence[dict[str, Any]], periods: Sequence[float]) -> dict[str, dict]:
    """Per law: the Nyquist hypothesis and its 4 f_N control, the boundary mode and the
    share of cells at or above f_N that meet the claim, per period."""
    return {
        label: {
            "nyquist": judge_nyquist(cells, label),
            "control_4x": judge_nyquist(cells, label, factor=4.0),
            "boundary_hz": {
                f"{1e3 * p:g} ms": boundary_frequency(cells, label, p) for p in periods
            },
            "met_at_or_above_nyquist": {
                f"{1e3 * p:g} ms": _share(cells, label, p) for p in periods
            },
        }
        for label, _ in LAWS
    }


def _share(cells: Sequence[dict[str, Any]], law: str, period: float) -> list[int]:
    """[met, of]: resolved cells of law at period with the lowest mode at or above f_N."""
    mine = [
        c
        for c in cells
        if c["law"] == law
        and c["period_s"] == period
        and c["resolved"]
        and c["lowest_mode_hz"] >= c["nyquist_hz"]
    ]
    return [sum(c["meets"] for c in mine), len(mine)]


def map_plot(bm: BoundaryMap, out: Path) -> str:
    """boundary_map.png: per law, worst-joint within-1-LSB over lowest mode x period, with
    the Nyquist frequency of each period marked; cells the physics step does not resolve
    as grey crosses."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rimp_arm.files import write_atomic

    axes = plt.subplots(
        1, len(LAWS), figsize=(4.4 * len(LAWS), 4.2), sharey=True, constrained_layout=True
    )[1]
    fig = axes[0].figure
    periods = sorted({c["period_s"] for c in bm.cells})
    payloads = sorted({c["payload_kg"] for c in bm.cells})
    sc = None
    for ax, (label, _) in zip(np.atleast_1d(axes), LAWS, strict=True):
        sc = _law_panel(ax, [c for c in bm.cells if c["law"] == label], periods, payloads)
        ax.set_title(label)
    first = np.atleast_1d(axes)[0]
    first.set_ylabel("sampling period (blue bar: its f_N)")
    fig.legend(*first.get_legend_handles_labels(), loc="upper left", fontsize=7)
    fig.colorbar(sc, ax=list(np.atleast_1d(axes)), label="worst joint within 1 LSB (%)")
    fig.suptitle(
        f"{SCENARIO}: black edge = at least {100 * VERY_RARELY:g}% within 1 LSB; "
        "grey x = not resolved by the physics step",
        fontsize=9,
    )
    name = "boundary_map.png"
    write_atomic(out / name, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
    return name


def _law_panel(ax, cells: Sequence[dict[str, Any]], periods: list[float], payloads: list[float]):
    """One law's panel of the map: its resolved cells coloured (a marker per payload, a
    black edge where the claim is met), the unresolved ones as grey crosses, each period's
    f_N as a blue bar. Returns the coloured scatter (for the colour bar)."""
    ypos = {p: i for i, p in enumerate(periods)}
    markers = dict(zip(payloads, ("o", "s"), strict=False))
    sc = None
    for kg in payloads:
        off = 0.14 * (payloads.index(kg) - (len(payloads) - 1) / 2)
        mine = [c for c in cells if c["payload_kg"] == kg]
        ok = [c for c in mine if c["resolved"]]
        sc = ax.scatter(
            [c["lowest_mode_hz"] for c in ok],
            [ypos[c["period_s"]] + off for c in ok],
            c=[100 * c["worst_within_1lsb"] for c in ok],
            cmap="RdYlGn",
            vmin=50,
            vmax=100,
            marker=markers[kg],
            edgecolors=["k" if c["meets"] else "none" for c in ok],
            s=46,
            label=f"{kg:g} kg" if kg >= 1 else "empty",
        )
        bad = [c for c in mine if not c["resolved"]]
        ax.scatter(
            [c["lowest_mode_hz"] for c in bad],
            [ypos[c["period_s"]] + off for c in bad],
            c="0.6",
            marker="x",
            s=30,
        )
    for p in periods:
        ax.plot([0.5 / p] * 2, [ypos[p] - 0.4, ypos[p] + 0.4], "b-", lw=2)
    ax.set_xscale("log")
    ax.set_xlabel("lowest oil-column mode on the path (Hz)")
    ax.set_yticks(range(len(periods)), [f"{1e3 * p:g} ms" for p in periods])
    ax.grid(alpha=0.3)
    return sc


def _who(kg: float) -> str:
    return "empty" if kg < 1 else f"{kg:g} kg"


def _method_lines(bm: BoundaryMap) -> list[str]:
    """What was run, what meeting the claim means, which cells are left out and why."""
    scales = sorted({c["actuator_scale"] for c in bm.cells})
    periods = sorted({c["period_s"] for c in bm.cells})
    payloads = sorted({c["payload_kg"] for c in bm.cells})
    unresolved = [c for c in bm.cells if not c["resolved"]]
    which = sorted({f"scale {c['actuator_scale']:g} {_who(c['payload_kg'])}" for c in unresolved})
    return [
        "## Where the sampled laws hold (beyond the paper)",
        "",
        f"`{SCENARIO}` ({bm.duration_s:g} s) on `rimp1000` re-sized by `plant.actuator_scale` "
        f"({', '.join(f'{s:g}' for s in scales)}: piston areas and valve flow together, so "
        "only the stiffness changes) x sampling period "
        f"({', '.join(f'{1e3 * p:g}' for p in periods)} ms) x payload "
        f"({', '.join(_who(kg) for kg in payloads)}), laws "
        f"{', '.join(label for label, _ in LAWS)} at their defaults (gains from each sizing's "
        "measured velocity gain), on the sweep machinery (`rimp_arm.studies.boundary`). A cell "
        f"meets the claim when the worst joint has at least {100 * VERY_RARELY:g}% of its sampling "
        "instants after settle within 1 LSB; a run that diverged or lost tracking counts as "
        "0%. The modes are the analytic ones over the path's poses.",
        "",
        f"Cells whose highest oil-column mode the 1 ms physics step does not resolve "
        f"(omega_max h > {RESOLVED_OMEGA_H:g}; the step acts like a symplectic Euler step of "
        "the oil spring, stable below 2) are marked `x` and left out of the verdicts: "
        f"{len(unresolved)} of {len(bm.cells)} cells"
        + (" (" + ", ".join(which) + ")" if unresolved else "")
        + ". This is a limit of the testbed at 1 kHz, not of the laws.",
        "",
    ]


def report_lines(bm: BoundaryMap, plot: str | None = None) -> list[str]:
    """The report's section: the method, the verdicts, the table of cells."""
    lines = [
        *_method_lines(bm),
        "Hypothesis (an independent review's fit): a law meets the 1-LSB claim only when the "
        "lowest mode is at or above the sampling Nyquist frequency f_N = 1/(2T). Refuted by "
        "a cell meeting the claim below f_N. Negative control: the same test at 4 f_N, which "
        "a map that can tell the two apart refutes.",
        "",
        "| law | cells below f_N (met) | at/above f_N (met) | only when >= f_N | lowest f/f_N "
        "met | control at 4 f_N | met at/above f_N, per period | lowest mode from which "
        "every cell meets it, per period |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def word(v: dict) -> str:
        if v["holds"] is None:
            return "untested (no cell below)"
        return "holds" if v["holds"] else f"refuted ({v['met_below']} cells)"

    for label, _ in LAWS:
        v = bm.verdicts[label]
        ny, ctl = v["nyquist"], v["control_4x"]
        bnd = "; ".join(
            f"{k}: {'none' if f is None else f'{f:.1f} Hz'}" for k, f in v["boundary_hz"].items()
        )
        share = "; ".join(f"{k}: {a}/{b}" for k, (a, b) in v["met_at_or_above_nyquist"].items())
        ratio = "-" if ny["lowest_ratio_met"] is None else f"{ny['lowest_ratio_met']:.2f}"
        lines.append(
            f"| {label} | {ny['cells_below']} ({ny['met_below']}) | {ny['cells_above']} "
            f"({ny['met_above']}) | {word(ny)} | {ratio} | {word(ctl)} | {share} | {bnd} |"
        )
    lines += ["", *statement(bm), ""]
    if plot:
        lines += [f"![{plot}]({plot})", ""]
    return lines + _cell_table(bm) + [""]


def _cell_table(bm: BoundaryMap) -> list[str]:
    """Worst joint within 1 LSB per law, period and payload (rows) over the sizings."""
    scales = sorted({c["actuator_scale"] for c in bm.cells})
    periods = sorted({c["period_s"] for c in bm.cells})
    payloads = sorted({c["payload_kg"] for c in bm.cells})
    lines = [
        "Worst joint within 1 LSB after settle (%, rounded down), per law, period and "
        "payload, over the sizings (column: actuator_scale; in brackets the lowest mode in "
        "Hz):",
        "",
        "| law | period | payload | " + " | ".join(f"{s:g}" for s in scales) + " |",
        "|" + "---|" * (3 + len(scales)),
    ]
    for label, _ in LAWS:
        for p in periods:
            for kg in payloads:
                row = {
                    c["actuator_scale"]: c
                    for c in bm.cells
                    if c["law"] == label and c["period_s"] == p and c["payload_kg"] == kg
                }
                cells = [_cell_text(row.get(sc)) for sc in scales]
                lines.append(
                    f"| {label} | {1e3 * p:g} ms | {_who(kg)} | " + " | ".join(cells) + " |"
                )
    return [
        *lines,
        "",
        "`*`: meets the claim (at least 95%); `x`: not resolved by the physics step.",
    ]


def _cell_text(c: dict[str, Any] | None) -> str:
    if c is None:
        return "-"
    from rimp_arm.studies.sweep import pct_label

    mark = ("*" if c["meets"] else "") + ("" if c["resolved"] else " x")
    # rounded down: a cell reads 95 or more only when it meets the claim
    return f"{pct_label(c['worst_within_1lsb'])[:-1]}{mark} ({c['lowest_mode_hz']:.0f})"


def statement(bm: BoundaryMap) -> list[str]:
    """The boundary the map finds, in words, from its verdicts (nothing hard-coded)."""
    out = []
    for label, _ in LAWS:
        v = bm.verdicts[label]
        ny, ctl = v["nyquist"], v["control_4x"]
        shares = v["met_at_or_above_nyquist"]
        never = [k for k, (a, b) in shares.items() if b and a == 0]
        tail = (
            f" At {', '.join(never)} no cell meets it even above f_N: there something "
            "other than the mode limits the law."
            if never
            else ""
        )
        if ny["holds"] is None:
            out.append(f"- {label}: no resolved cell below f_N; the hypothesis is untested.{tail}")
            continue
        ctl_txt = (
            "the 4 f_N control is refuted, so the boundary lies near f_N, not above 4 f_N"
            if ctl["holds"] is False
            else "the 4 f_N control holds too, so the map cannot tell f_N from 4 f_N"
        )
        if ny["holds"]:
            out.append(
                f"- {label}: **confirmed**: none of the {ny['cells_below']} cells below f_N "
                f"meets the claim, {ny['met_above']} of {ny['cells_above']} at or above f_N do; "
                f"{ctl_txt}.{tail}"
            )
        else:
            ex = ", ".join(
                f"scale {s:g} {_who(kg)} at {1e3 * p:g} ms ({f:.1f} Hz, f_N {0.5 / p:g} Hz)"
                for s, kg, p, f in ny["exceptions"][:4]
            )
            out.append(
                f"- {label}: **refuted as stated**: {ny['met_below']} of {ny['cells_below']} "
                f"cells below f_N meet the claim ({ex}); the lowest mode at which a cell meets "
                f"it is {ny['lowest_ratio_met']:.2f} f_N; {ctl_txt}.{tail}"
            )
    return out
