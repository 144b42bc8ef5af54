"""`rimp-arm reproduce` (the paper's section-4 claims in one command) and
`rimp-arm identify` (the conceptual-model check of model (3)/(5) along a path)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.config.options import check_out_dir
from rimp_arm.controllers import Controller
from rimp_arm.engine.runner import RunResult, SinkBase, load_for_run, run_scenario
from rimp_arm.errors import ScenarioError
from rimp_arm.files import write_atomic, write_json_atomic
from rimp_arm.identify import PathIdentification, identify_path
from rimp_arm.model import HYDRAULIC_SCENES, JOINTS, physics_timestep
from rimp_arm.plants import get_plant
from rimp_arm.signals import interrupt_behind
from rimp_arm.studies.cluster import JobStore, check_workers, run_jobs
from rimp_arm.studies.reproduce3 import MISMATCH, claim_lines
from rimp_arm.studies.section4 import (  # noqa: F401  (the names users import from here)
    CONDITIONS,
    LAWS,
    SIGN_PAIRS,
    VERY_RARELY,
    _fmt3,
    _mx,
    _run,
    _w,
    _worst,
    evaluate_claims,
)
from rimp_arm.studies.tuned4 import GROUP_RUNS, GROUP_TUNING

#: the payload experiment repeated on the soft variant, at its own rated payload
VARIANT = "rimp1000_rated60"
VARIANT_CONDITIONS = ("payload change", "payload pickup")


def _plots(out: Path, runs: Mapping[str, Mapping[str, RunResult]], events) -> list[str]:
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    show = ["classical P", "fixed-gain (24)", "(i) (22)+(23)", "(ii) (24)+(23)", "(iii) (25)+(26)"]
    # one colour per law in every panel; in the gains' panel the joint is the line style
    colours = ("tab:gray", "tab:orange", "tab:green", "tab:red", "tab:purple")
    colour = dict(zip(show, colours, strict=True))
    style = dict(zip(JOINTS, ("-", "--", ":"), strict=True))
    for cond, by_law in runs.items():
        fig, axes = plt.subplots(4, 1, figsize=(11, 11), sharex=True, layout="constrained")
        for j, name in enumerate(JOINTS):
            ax = axes[j]
            ax.axhspan(-1, 1, color="0.85")
            for law in show:
                r = by_law[law]
                ax.plot(r.t, r.err_lsb[0, :, j], lw=0.8, label=law, color=colour[law])
            ax.set_ylabel(f"{name} error (LSB)")
            lim = max(
                4.0,
                min(60.0, 1.1 * max(np.abs(by_law[law].err_lsb[0, :, j]).max() for law in show)),
            )
            ax.set_ylim(-lim, lim)
        for law in ("(ii) (24)+(23)", "(i) (22)+(23)"):
            r = by_law[law]
            if "kp" in r.internals:
                for j, name in enumerate(JOINTS):
                    kp = r.internals["kp"][0, :, j]
                    axes[3].plot(
                        r.t,
                        kp / kp[0],
                        lw=1.0,
                        ls=style[name],
                        color=colour[law],
                        label=f"{law} {name}",
                    )
        axes[3].set_ylabel("adapted K_p / K_p(0) (-)")
        axes[3].set_title("gains of (i) and (ii): colour the law, line style the joint", fontsize=9)
        axes[3].set_xlabel("time (s)")
        for ax in axes:
            for ev in events[cond]:
                ax.axvline(ev["t"], color="k", ls="--", lw=0.8)
        handles, labels = axes[0].get_legend_handles_labels()
        handles.insert(0, plt.Rectangle((0, 0), 1, 1, color="0.85"))
        labels.insert(0, "+-1 LSB")
        fig.legend(handles, labels, loc="outside lower center", ncol=6, fontsize=8)
        axes[3].legend(loc="upper left", fontsize=6, ncol=2, framealpha=0.6)
        fig.suptitle(f"{cond}: error at sampling instants (encoder LSB), events dashed")
        name = f"errors_{cond.replace(' ', '_').replace('%', 'pct').replace('-', 'minus')}.png"
        write_atomic(out / name, lambda tmp, fig=fig: fig.savefig(tmp, format="png", dpi=110))
        plt.close(fig)
        files.append(name)
    return files


class _Excited(Controller):
    """Open loop u = K_p0 dr/dt (the wrapped law's nominal gains, psi unused) plus a random
    excitation of +-`excitation` held 50-150 steps, independent per joint, from `rng`."""

    name = "open_loop+excitation"

    def __init__(self, inner: Controller, excitation: float, rng: np.random.Generator) -> None:
        self.inner, self.excitation, self.rng = inner, excitation, rng
        self.period, self.njoint, self.lsb = inner.period, inner.njoint, inner.lsb
        self.preview = inner.preview
        self.values = inner.values
        self.level = np.zeros(inner.njoint)
        self.left = np.zeros(inner.njoint, dtype=int)

    def reset(self, nsim: int) -> None:
        self.inner.reset(nsim)
        self.nsim = nsim

    def step(self, psi, ref, nstep):
        kp = np.broadcast_to(self.inner.values["kp"], psi.shape)
        ff = kp * (ref[..., 1] - ref[..., 0]) / self.period  # open loop: psi unused
        u = np.repeat(ff[:, None, :], nstep, axis=1)
        for k in range(nstep):
            for j in range(self.njoint):
                if self.left[j] <= 0:
                    self.level[j] = self.excitation * self.rng.choice([-1.0, 1.0])
                    self.left[j] = self.rng.integers(50, 151)
                self.left[j] -= 1
            u[:, k, :] += self.level
        return np.clip(u, -1.0, 1.0)

    def state(self):
        return self.inner.state()


class _Collect(SinkBase):
    """The applied command and the joint velocities after every physics step."""

    fields = ("qvel",)

    def start(self, run):
        self.dofs = run.sim.arm_dof_adr
        self.u, self.v = [], []

    def physics(self, step0, records, control):
        self.u.append(control[0].copy())
        self.v.append(records["qvel"][0][:, self.dofs].copy())


def identify(
    scenario: str = "painting_line",
    excitation: float = 0.1,
    window_s: float = 1.0,
    seed: int | None = None,
    duration: float | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> PathIdentification:
    """Drive the scenario's path open loop, u = K_p0 dr/dt (the nominal gains of fixed_p, no
    feedback), plus a random valve-current excitation (amplitude `excitation`, steps held
    50-150 ms, independent per joint, drawn from `seed`, by default the scenario's
    [scenario].seed), and fit model (3) per joint in windows along the path. Model (3) does
    not describe the oil-column modes (periods 35-230 ms on this plant, model README): the
    fit averages them."""
    overrides = dict(overrides or {})
    if duration is not None:
        overrides["scenario.duration"] = duration
    scn = load_for_run(scenario, overrides, "fixed_p")
    rng = np.random.default_rng(scn["scenario"]["seed"] if seed is None else seed)
    sink = _Collect()
    run_scenario(scn, sinks=[sink], wrap_controller=lambda c: _Excited(c, excitation, rng))
    u, v = np.concatenate(sink.u), np.concatenate(sink.v)
    step = physics_timestep(scn["scenario"]["model"])
    return identify_path(
        u, v, step, window_s, scenario=scn.name, excitation=excitation, joints=JOINTS
    )


def _identify_table(s: Mapping[str, Any]) -> list[str]:
    lines = [
        "| joint | J/g median (ms) | J/g max (ms) | velocity gain 1/g min..max (rad/s per unit) "
        "| max/min | RMS(g psi') / RMS(J psi'') |",
        "|---|---|---|---|---|---|",
    ]
    for name, j in s["joints"].items():
        lines.append(
            f"| {name} | {j['tau_median_ms']:.2f} | {j['tau_max_ms']:.2f} | "
            f"{j['gain_min']:.3f}..{j['gain_max']:.3f} | {j['gain_variation']:.2f} | "
            f"{j['g_dominance']:.1f} |"
        )
    return lines


def _table_convergence(quick: bool) -> dict[str, Any]:
    """Case (iii) on a long painting run: within-1-LSB fraction per block of time."""
    duration, legs = (24.0, 6) if quick else (45.0, 12)
    r = run_scenario(
        load_for_run(
            "painting_line",
            {"scenario.duration": duration, "reference.legs": legs},
            "sampled_table",
        )
    )
    e = np.abs(r.err_lsb[0])
    edges = np.linspace(1.0, duration, 5)
    blocks = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sel = (r.t > a) & (r.t <= b)
        frac = (e[sel] <= 1.0).mean(axis=0)
        blocks.append(
            (round(float(a), 1), round(float(b), 1), " / ".join(f"{100 * x:.1f}%" for x in frac))
        )
    return {"duration": duration, "blocks": blocks}


def _payload_tables(arm: str, runs: Mapping[str, Mapping[str, RunResult]]) -> list[str]:
    """One arm's payload experiment: the plant's velocity gain empty vs rated (steps of
    +-0.3 at `home`), and per law the errors before -> after the drop and the pick-up."""
    from rimp_arm.model import RATED_PAYLOAD, load_model
    from rimp_arm.studies.sizing import velocity_gains

    rated_kg = RATED_PAYLOAD[arm]
    empty = velocity_gains(load_model(arm, payload_mass=1e-6), currents=(0.3, -0.3))
    rated = velocity_gains(load_model(arm, payload_mass=rated_kg), currents=(0.3, -0.3))
    lines = [
        f"Velocity gain of model (5) measured on `{arm}` (steps of +-0.3 from the holding "
        f"currents at `home`), empty -> rated {rated_kg:g} kg (rad/s per unit current):",
        "",
        "| joint | up (+0.3) | down (-0.3) |",
        "|---|---|---|",
    ]
    change = []
    for j in JOINTS:
        cells = []
        for u in (0.3, -0.3):
            a, b = empty[(j, u)].gain, rated[(j, u)].gain
            change.append(abs(b / a - 1))
            cells.append(f"{a:.3f} -> {b:.3f} ({100 * (b / a - 1):+.1f}%)")
        lines.append(f"| {j} | {cells[0]} | {cells[1]} |")
    lines += [
        "",
        f"The rated payload moves the velocity gain by at most {100 * max(change):.1f}%.",
        "",
        "| event | law | within 1 LSB before -> after (%) | max abs error before -> after "
        "(LSB) | (ii) K_p after / before |",
        "|---|---|---|---|---|",
    ]
    for cond in ("payload change", "payload pickup"):
        for label, _, _ in LAWS:
            r = runs[cond][label]
            m = r.metrics
            ev = m["events"][0]
            b, a = ev["before"], ev["after"]
            if not b.get("n") or not a.get("n"):
                continue
            within = (
                "/".join(f"{100 * x:.0f}" for x in b["within_1lsb"])
                + " -> "
                + "/".join(f"{100 * x:.0f}" for x in a["within_1lsb"])
            )
            mx = (
                "/".join(f"{x:.1f}" for x in b["max_abs_error_lsb"])
                + " -> "
                + "/".join(f"{x:.1f}" for x in a["max_abs_error_lsb"])
            )
            kp = "-"
            if label == "(ii) (24)+(23)" and "kp" in r.internals:
                k_before = r.internals["kp"][0, r.t <= ev["t"]][-1]
                k_after = r.internals["kp"][0, r.t <= ev["t"] + m["window_s"]][-1]
                kp = " / ".join(f"{x:.2f}" for x in k_after / k_before)
            lines.append(f"| {ev['type']} {ev['t']:g} s | {label} | {within} | {mx} | {kp} |")
    return lines + [""]


def _payload_experiment(
    metrics: Mapping[str, Mapping[str, Any]], runs, variant_runs=None
) -> list[str]:
    """The rated payload dropped and picked up, on the default arm and on the variant: per
    law, the fraction within 1 LSB and the max |error| in the window before -> after the
    event, and how far (ii) moved K_p (the gain the adaptation found, relative to before)."""
    from rimp_arm.model import DEFAULT_VARIANT

    lines = [
        "## Payload experiment: the rated payload dropped and picked up",
        "",
        "Per law, the fraction of sampling instants within 1 LSB and the max |error| in the "
        "window before -> after the event (waist / shoulder / elbow); for (ii) also K_p just "
        "before the event and at the end of the window after it, relative to before. On the "
        "paper's stiff arm the payload hardly changes the plant (the physics of a stiff "
        "valve-driven arm bounds it, model README 'Sizing'): there the experiment shows that "
        "nothing is lost, not that the adaptation has work to do. The same experiment on the "
        f"soft `{VARIANT}` at its rated payload shows a payload that does change the gain.",
        "",
        f"### `{DEFAULT_VARIANT}`",
        "",
        *_payload_tables(DEFAULT_VARIANT, runs),
    ]
    if variant_runs is not None:
        lines += [f"### `{VARIANT}`", "", *_payload_tables(VARIANT, variant_runs)]
    return lines


def _summary_of_identify(quick: bool) -> dict[str, Any]:
    return identify(duration=8.0 if quick else None).summary()


def _map_section(
    out: Path, quick: bool, workers: int | None, resume: bool = False, progress: bool | None = False
) -> tuple[list[str], dict]:
    """The boundary map's report lines and its cells and verdicts (rimp_arm.studies.boundary);
    its sweep table goes to out/boundary/results.parquet (resume: the sweep's finished chunks
    there are kept). The map always runs on a Dask cluster (the sweep's), of `workers`
    processes or one per core."""
    from rimp_arm.studies.boundary import map_plot, report_lines, run_map

    bm = run_map(quick, workers or None, out / "boundary", resume=resume, progress=progress)
    blob = {"cells": bm.cells, "verdicts": bm.verdicts, "duration_s": bm.duration_s}
    return report_lines(bm, map_plot(bm, out)), blob


@dataclass
class Section4:
    """Section 4 as run and judged: per condition and law the run and its metrics, the same
    payload events on the variant, the claims' verdicts, the slow-update table, the fit of
    model (3) and the arm's lowest modes."""

    runs: dict[str, dict[str, RunResult]]
    metrics: dict[str, dict[str, Any]]
    variant: dict[str, dict[str, RunResult]]
    claims: list[dict]
    slow: dict[str, Any]
    ident: dict[str, Any]
    modes: dict[float, Any]


def run_section4(
    quick: bool,
    workers: int | None,
    echo: Callable[[str], None] = print,
    store: JobStore | None = None,
    progress: bool | None = False,
) -> Section4:
    """Run every law in every condition (and the payload events on the variant), the slow
    update of (26) and the fit of model (3); judge the claims. Nothing is written but the
    finished runs, into `store` (`cluster.run_jobs`) when given."""
    from rimp_arm.model import HOME_QPOS, RATED_PAYLOAD, RATED_PAYLOAD_KG, load_model
    from rimp_arm.studies.sizing import hydraulic_modes

    jobs: dict[Any, tuple] = {
        (cond, label): (_run, scenario, ctrl, params, quick)
        for cond, scenario in CONDITIONS.items()
        for label, ctrl, params in LAWS
    }
    on_variant = {"scenario.model": VARIANT, "plant.payload_mass": RATED_PAYLOAD[VARIANT]}
    for cond in VARIANT_CONDITIONS:
        for label, ctrl, params in LAWS:
            jobs[(VARIANT, cond, label)] = (_run, CONDITIONS[cond], ctrl, params, quick, on_variant)
    jobs["table"] = (_table_convergence, quick)
    jobs["identify"] = (_summary_of_identify, quick)
    done = run_jobs(jobs, workers, store, GROUPS["4"][0], progress)
    runs = {cond: {label: done[(cond, label)] for label, _, _ in LAWS} for cond in CONDITIONS}
    metrics = {c: {label: r.metrics for label, r in rs.items()} for c, rs in runs.items()}
    for cond, rs in runs.items():
        for label, r in rs.items():
            w = _fmt3(r.metrics, "within_1lsb", 100)
            echo(f"  {cond:15s} {label:20s} within 1 LSB (whole run) {w} %")
    variant = {
        cond: {label: done[(VARIANT, cond, label)] for label, _, _ in LAWS}
        for cond in VARIANT_CONDITIONS
    }
    modes = {
        kg: hydraulic_modes(load_model(payload_mass=kg), HOME_QPOS)[0]  # lowest first
        for kg in (RATED_PAYLOAD_KG / 2, RATED_PAYLOAD_KG)
    }
    return Section4(
        runs, metrics, variant, evaluate_claims(metrics), done["table"], done["identify"], modes
    )


def _intro_lines(s4: Section4, quick: bool) -> list[str]:
    from rimp_arm.model import RATED_PAYLOAD_KG

    half, full = sorted(s4.modes)
    nyquist = 0.5 / 0.05
    low = min(m.simulated_hz for m in s4.modes.values())
    premise = (
        f"{low / nyquist:.1f}x the {nyquist:g} Hz Nyquist frequency of the 50 ms sampling, "
        "as the paper's premise (model (5), time constants of 1-2 ms) needs"
        if low >= nyquist
        else f"below the {nyquist:g} Hz Nyquist frequency of the 50 ms sampling, where the "
        "paper's premise (model (5), time constants of 1-2 ms) does not hold"
    )
    return [
        "# rimp-arm: reproduction of the paper's section-4 claims",
        "",
        f"{'Quick version (8 s runs). ' if quick else ''}Plant: the RIMP-1000 arm of "
        "`models/rimp1000` (`rimp1000`) with its README parameters (fixed before any law was "
        "run, not tuned for this report); 12-bit encoders (1 LSB = 1.534 mrad); sampling "
        "period 50 ms; physics 1 kHz. Errors are r(t_k) minus the encoder reading at the "
        "sampling instants, in LSB. Per-joint columns are waist / shoulder / elbow; 'after "
        "settle' excludes the first second.",
        "",
        f"The actuators are sized stiff, as the paper describes its arm (rated payload "
        f"{RATED_PAYLOAD_KG:g} kg, model README 'Sizing'). The plant has the sourced seal "
        "and motor friction, the shared pump-and-accumulator supply and the waist's compliant "
        "reducer with its backlash (model README 'Friction, drivetrain, supply'). Its lowest "
        f"mode (the {s4.modes[half].joint}'s) is "
        f"{s4.modes[half].simulated_hz:.1f} Hz (damping {s4.modes[half].simulated_zeta:.2f}) "
        f"at `home` with {half:g} kg and {s4.modes[full].simulated_hz:.1f} Hz with "
        f"{full:g} kg: {premise}. The soft arm sized for 60 kg "
        f"(`{VARIANT}`) is where the laws stop holding: the payload experiment below is "
        "repeated on it, and the last section maps the boundary between the two.",
        "",
        "Conditions: " + "; ".join(f"**{c}** = `{s}`" for c, s in CONDITIONS.items()) + ".",
        "",
    ]


def _claims_lines(s4: Section4) -> list[str]:
    slow = s4.slow
    return [
        "## Claims",
        "",
        *claim_lines(s4.claims),
        "",
        "How slow the update of (26) is: case (iii) on the painting stroke run for "
        f"{slow['duration']:g} s, fraction of sampling instants within 1 LSB per block "
        "(waist / shoulder / elbow): "
        + "; ".join(f"{a:g}-{b:g} s: {v}" for a, b, v in slow["blocks"])
        + ". The misses fall at the highest commanded displacements per interval, whose "
        "table entries are visited a few times per stroke and adapt one step per visit.",
        "",
    ]


def _results_lines(metrics: Mapping[str, Mapping[str, Any]]) -> list[str]:
    lines = [
        "## Results",
        "",
        "| condition | law | within 1 LSB after settle (%) | max abs error (LSB) | "
        "RMS (LSB) | tool path RMS (mm) | events: within 1 LSB before -> after (%) |",
        "|---|---|---|---|---|---|---|",
    ]
    for cond in CONDITIONS:
        for label, _, _ in LAWS:
            m = metrics[cond][label]
            evs = (
                "; ".join(
                    f"{e['type']} {e['t']:g} s: "
                    + "/".join(f"{100 * x:.0f}" for x in e["before"].get("within_1lsb", []))
                    + " -> "
                    + "/".join(f"{100 * x:.0f}" for x in e["after"].get("within_1lsb", []))
                    for e in m["events"]
                )
                or "-"
            )
            lines.append(
                f"| {cond} | {label} | {_fmt3(m, 'within_1lsb_after_settle', 100)} | "
                f"{_fmt3(m, 'max_abs_error_lsb', f='.2f')} | {_fmt3(m, 'rms_error_lsb', f='.2f')} "
                f"| {m['tool_path_rms_mm']:.2f} | {evs} |"
            )
    return [*lines, ""]


def _identify_lines(ident: Mapping[str, Any]) -> list[str]:
    dom = min(j["g_dominance"] for j in ident["joints"].values())
    var = max(j["gain_variation"] for j in ident["joints"].values())
    taus = max(j["tau_max_ms"] for j in ident["joints"].values())
    return [
        "## Conceptual model (3)/(5) along the painting path",
        "",
        f"Open-loop drive of `{ident['scenario']}` (u = K_p0 dr/dt, no feedback) plus a "
        f"random valve-current excitation of ±{ident['excitation_current']:g} (steps "
        "held 50-150 ms); model (3) "
        f"J psi'' + g psi' = u fitted in {ident['window_s']:g} s windows.",
        "",
        *_identify_table(ident),
        "",
        f"g psi' dominates J psi'' by a factor of at least {dom:.1f} on every joint "
        f"({'as' if dom > 3 else 'unlike what'} the paper found for RIMP-1000); the fitted "
        f"time constants are at most {taus:.1f} ms (paper: at most 1-2 ms); the velocity "
        f"gain varies by up to a factor {var:.2f} along the path.",
        "",
    ]


def section4_lines(
    s4: Section4, quick: bool, plots: list[str], tuned: Sequence[str] = ()
) -> list[str]:
    """The report's section 4, written from what `run_section4` gave (and the lines of
    `--tuned`, `tuned4.tuned_lines`, before the plots)."""
    return [
        *_intro_lines(s4, quick),
        *_claims_lines(s4),
        *_results_lines(s4.metrics),
        *_payload_experiment(s4.metrics, s4.runs, s4.variant),
        *_identify_lines(s4.ident),
        *tuned,
        "## Plots",
        "",
        *(f"![{p}]({p})" for p in plots),
        "",
    ]


TITLES = {
    "3": "# rimp-arm: reproduction of the paper's section-3 claims",
    "map": "# rimp-arm: where the sampled laws hold",
    "learned": "# rimp-arm: the learned laws beside the paper's",
}
#: section -> its groups of jobs (`cluster.run_jobs`), as the interrupted report names them
GROUPS = {
    "4": ("section 4", GROUP_TUNING, GROUP_RUNS),
    "3": ("section 3", "section 3 as printed", "section 3 tuning"),
    "map": (),
    "learned": (),
}
#: the groups that only `--tuned` runs
TUNED_GROUPS = (GROUP_TUNING, GROUP_RUNS, "section 3 tuning")
#: what `reproduce` keeps in --out besides the report: each finished job, and the options
#: of the run (--resume needs the same)
JOBS_DIR, MANIFEST = "jobs", "reproduce.json"


@dataclass(frozen=True)
class Options:
    """What a reproduction's report depends on (kept in reproduce.json)."""

    quick: bool = False
    section: str = "all"
    mismatch: float = MISMATCH
    tuned: bool = False

    def flags(self) -> str:
        """The options as `rimp-arm reproduce` takes them, defaults left out."""
        f = " --quick" if self.quick else ""
        f += f" --section {self.section}" if self.section != "all" else ""
        f += f" --mismatch {self.mismatch:g}" if self.mismatch != MISMATCH else ""
        return f + (" --tuned" if self.tuned else "")


@dataclass
class _Study:
    """A reproduction under way: where and how it runs, its finished jobs, and the report so
    far (lines, metrics.json's content, the printed summary) of the sections finished."""

    out: Path
    opts: Options
    workers: int | None
    echo: Callable[[str], None]
    progress: bool | None
    resume: bool
    store: JobStore
    lines: list[str] = field(default_factory=list)
    blob: dict[str, Any] = field(default_factory=dict)
    summary: list[str] = field(default_factory=list)
    finished: list[str] = field(default_factory=list)


def _section4(st: _Study) -> None:
    s4 = run_section4(st.opts.quick, st.workers, st.echo, st.store, st.progress)
    st.blob.update(claims=s4.claims, identify=s4.ident, table_convergence=s4.slow)
    st.blob["results"] = s4.metrics
    st.summary += [*_intro_lines(s4, st.opts.quick), *_claims_lines(s4)]
    tuned_part: list[str] = []
    if st.opts.tuned:
        from rimp_arm.studies.tuned4 import run_tuned, tuned_lines, verdict_table

        st.echo("  section 4 --tuned: every law tuned under one budget")
        tuned = run_tuned(st.out, st.opts.quick, st.workers, st.echo, st.store, st.progress)
        default = {"metrics": s4.metrics, "claims": s4.claims}
        tuned_part = tuned_lines(tuned, default, st.opts.quick)
        st.blob["tuned"] = tuned
        st.summary += ["Verdicts with the gains tuned under one budget (`--tuned`):", ""]
        st.summary += [*verdict_table(tuned, default), ""]
    declared = _declared(st, "4")
    plots = _plots(st.out, s4.runs, _events_of(s4))
    st.lines += section4_lines(s4, st.opts.quick, plots, [*declared, *tuned_part])


def _without_wall(x: Any) -> Any:
    """A judged claim's record without its wall times: metrics.json is the same however
    and wherever the claims were judged (declared/ keeps them)."""
    if isinstance(x, dict):
        return {k: _without_wall(v) for k, v in x.items() if k != "wall_s"}
    if isinstance(x, list):
        return [_without_wall(v) for v in x]
    return x


#: each section's claims as declarations (`rimp-arm judge NAME`), judged inside reproduce,
#: and the folder that keeps them
DECLARED = {
    "4": ("section4", "declared"),
    "3": ("section3", "declared3"),
    "map": ("map", "declared_map"),
    "learned": ("learned", "declared_learned"),
}


def _declared(st: _Study, section: str) -> list[str]:
    """A section's declared claims judged over their held-out family with intervals (and,
    without --quick, their sensitivity rows), kept in out/<folder>/ (its own --resume); the
    report's lines. --quick: 4 conditions per claim, no sensitivity rows."""
    from rimp_arm.studies.claims.command import judge_file, sensitivity_lines, verdict_table
    from rimp_arm.studies.claims.declare import resolve_claims

    name, folder = DECLARED[section]
    quick = st.opts.quick
    what = {"map": "the map's", "learned": "the learned laws'"}.get(section, f"section {section}'s")
    st.echo(f"  {what} declared claims (`rimp-arm judge {name}`)")
    results = judge_file(
        resolve_claims(name),
        st.out / folder,
        quick=quick,
        resume=True,  # kept claims are keyed by their declaration, --quick and the versions
        echo=None,
        workers=st.workers or 0,
        variants=not quick,
    )
    st.blob[folder] = [_without_wall(r.to_json()) for r in results]
    for r in results:
        if not r.declaration.get("variant_of"):
            fam = r.judgement.family
            st.summary.append(
                f"- **{r.verdict}** (declared): {r.name}; {fam['k']}/{fam['n']} held-out "
                "conditions pass"
            )
    return [
        f"{'##' if section in ('4', 'learned') else '###'} The claims declared: held-out families, "
        "intervals, sensitivity",
        "",
        f"The claims of `scenarios/claims/{name}.toml` (the paper's words and their "
        "reading, the laws as printed, a family of conditions drawn with a recorded seed, a "
        "negative control each), judged as `rimp-arm judge` judges them"
        + (" (--quick: 4 conditions per claim, no sensitivity rows)" if quick else "")
        + ". The verdicts above are one run each; these are the ones to trust. Each claim's "
        f"conditions: `{folder}/report.md`.",
        "",
        *verdict_table(results),
        "",
        *sensitivity_lines(results),
    ]


def _section3(st: _Study) -> None:
    from rimp_arm.studies.reproduce3 import plots3, section3

    o = st.opts
    tuned_out = st.out if o.tuned else None
    s3 = section3(o.quick, st.echo, st.workers, o.mismatch, tuned_out, st.store, st.progress)
    s3_lines = s3["lines"] + [f"![{p}]({p})" for p in plots3(st.out, s3)] + [""]
    st.blob["section3"] = {"claims": s3["claims"], "results": s3["results"]}
    st.summary += s3_lines[: s3_lines.index("### Results")] if "### Results" in s3_lines else []
    s3_lines += [*_declared(st, "3"), ""]
    st.lines += s3_lines if st.lines else [TITLES["3"], "", *s3_lines]


def _section_map(st: _Study) -> None:
    st.echo("  the boundary map (on the sweep machinery)")
    map_lines, st.blob["boundary"] = _map_section(
        st.out, st.opts.quick, st.workers, st.resume, st.progress
    )
    st.summary += [ln for ln in map_lines if ln.startswith("- ")]
    map_lines += ["", *_declared(st, "map"), ""]
    st.lines += map_lines if st.lines else [TITLES["map"], "", *map_lines]


def _section_learned(st: _Study) -> None:
    """The shipped learned laws judged beside the paper's on held-out paths
    (`scenarios/claims/learned.toml`), with what training cost against tuning."""
    lines = [
        "## The learned laws beside the paper's",
        "",
        "Per-joint policies trained through the vector environment (`rimp-arm train`, "
        "`scenarios/training/`: the hydraulic arm's on the painting line's combined fault, "
        "the electric arm's on its payload-drop swing), then judged with the paper's laws "
        "and the baselines on paths none of them saw. What each cost:",
        "",
        *budget_lines(),
        "",
    ]
    lines += [*_declared(st, "learned"), ""]
    st.lines += lines if st.lines else [TITLES["learned"], "", *lines]


def budget_lines() -> list[str]:
    """A table: the shipped learned laws' training budget (their files' records) against
    the tuning budget of the paper's laws (`reproduce --tuned`, `rimp-arm tune`)."""
    from rimp_arm.config.learned import read_policy, shipped
    from rimp_arm.studies.reproduce3 import TUNE_BUDGET
    from rimp_arm.studies.tuned4 import TRAIN

    rows = ["| law | search | episodes | simulated s | wall s |", "|---|---|---|---|---|"]
    for name, path in shipped().items():
        rec = read_policy(path).get("record", {})
        b = rec.get("budget", {})
        rows.append(
            f"| learned:{name} | {rec.get('optimizer', '?')}, {b.get('generations', '?')} "
            f"generations x {b.get('popsize', '?')} | {b.get('episodes', '?')} | "
            f"{b.get('simulated_s', 0):.0f} | {b.get('wall_s', '?')} |"
        )
    from rimp_arm.config.scenario import load, resolve

    n = TUNE_BUDGET["trials"]
    sim_s = n * sum(load(str(resolve(t)))["scenario"]["duration"] for t in TRAIN)
    rows.append(
        f"| each paper's law, `--tuned` | Optuna TPE, {n} trials on {', '.join(TRAIN)} | "
        f"{n * len(TRAIN)} | {sim_s:.0f} | (the tuned report's) |"
    )
    rows.append("| the paper's laws as printed, baselines | none: the defaults | 0 | 0 | 0 |")
    return rows


#: the sections in the order of the report
SECTIONS: dict[str, Callable[[_Study], None]] = {
    "4": _section4,
    "3": _section3,
    "map": _section_map,
    "learned": _section_learned,
}


def reproduce(
    out: str | os.PathLike,
    quick: bool = False,
    echo: Callable[[str], None] = print,
    workers: int | None = 0,
    section: str = "all",
    mismatch: float = MISMATCH,
    tuned: bool = False,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Run every law in every condition, one after another here (workers = 0), or in
    parallel on the sweeps' Dask LocalCluster with `workers` processes (None: one per core);
    write report.md, metrics.json and PNGs into out. The report is the same either way.
    section: "4" (the hydraulic arm's sampled-data laws), "map" (where they hold,
    `rimp_arm.studies.boundary`, on the sweep's cluster), "3" (the model-reference laws on
    the electric arm, `rimp_arm.studies.reproduce3`), "learned" (the shipped learned laws
    beside the paper's, `scenarios/claims/learned.toml`) or "all".
    mismatch: K(0)/K* of section 3's adaptive laws; tuned: also tune every law of sections 3
    and 4 under one budget (`reproduce3.tuned_laws`, `tuned4.run_tuned`) and report default
    and tuned side by side.
    Each finished run is kept in out/jobs/ as it completes (the map's in out/boundary/), until
    the report is written; on KeyboardInterrupt report.md and metrics.json say what
    finished, marked interrupted, and it is raised; resume=True runs only the rest and gives
    the uninterrupted report (nothing when the earlier one finished). An out holding an
    earlier reproduce is refused unless resume or overwrite; every check comes before any
    work (ScenarioError). progress: None a bar on a terminal, lines elsewhere.
    Returns metrics.json's content; its "summary" holds the lines `rimp-arm reproduce`
    prints (the claims of each section run)."""
    out, opts = Path(out), Options(quick, section, mismatch, tuned)
    check_reproduce(out, opts, workers, resume, overwrite)
    earlier = _manifest(out) if resume else None
    if earlier is not None and earlier.get("state") == "done":  # nothing left to run
        shutil.rmtree(out / JOBS_DIR, ignore_errors=True)
        blob = json.loads((out / "metrics.json").read_text())
        return {**blob, "summary": earlier.get("summary", [])}
    st = _Study(out, opts, workers, echo, progress, resume, _start(out, opts, overwrite))
    st.blob["quick"] = quick
    try:
        for name, run in SECTIONS.items():
            if section in (name, "all"):
                run(st)
                st.finished.append(name)
    except BaseException as exc:
        if not interrupt_behind(exc):
            raise
        _write_interrupted(st)
        raise KeyboardInterrupt from exc
    _write_report(st)
    return {**st.blob, "summary": st.summary}


# --- the output folder: checks, the kept state, the reports ----------------------------------


def check_reproduce(
    out: Path, opts: Options, workers: int | None, resume: bool, overwrite: bool
) -> None:
    """Refuse before any work (ScenarioError naming the option and what is allowed): an
    unknown section, a mismatch outside (0, 10], --tuned without section 3 or 4, a worker count
    below 0, --resume with --overwrite, an --out that cannot be a writable directory, and
    an --out with an earlier reproduce unless --resume (with the same options) or
    --overwrite."""
    if opts.section not in SECTIONS and opts.section != "all":
        raise ScenarioError(f"--section {opts.section!r}: allowed: {', '.join(SECTIONS)}, all")
    try:
        m = float(opts.mismatch)
    except (TypeError, ValueError):
        m = float("nan")
    if not 0.0 < m <= 10.0:  # NaN fails too
        raise ScenarioError(f"--mismatch {opts.mismatch!r}: allowed: a number in (0, 10]")
    if opts.tuned and opts.section not in ("3", "4", "all"):
        raise ScenarioError(
            "--tuned: tunes the laws of sections 3 and 4; give it with --section 3, 4 or all"
        )
    check_workers(None, workers, allowed_min=0)
    if resume and overwrite:
        raise ScenarioError(
            "--resume and --overwrite: give one (finish the earlier reproduce, or replace it)"
        )
    check_out_dir("--out", out)
    earlier = _manifest(out)
    kept = ("report.md", "metrics.json", JOBS_DIR, MANIFEST)
    if not any((out / name).exists() for name in kept) or overwrite:
        return
    if not resume:
        state = earlier.get("state", "unknown") if earlier else "finished"
        raise ScenarioError(
            f"--out {out}: holds an earlier reproduce ({state}); give --resume to finish it, "
            "--overwrite to replace it, or another --out"
        )
    if earlier is not None and earlier.get("options") != asdict(opts):
        was = Options(**earlier["options"]).flags() or " the default options"
        raise ScenarioError(
            f"--resume: {out} holds a reproduce run with{was}; resume it with the same "
            "options, or give --overwrite to replace it"
        )


def _manifest(out: Path) -> dict[str, Any] | None:
    try:
        return json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        return None


def _write_manifest(out: Path, opts: Options, state: str, **more: Any) -> None:
    write_json_atomic(out / MANIFEST, {"options": asdict(opts), "state": state, **more})


def _start(out: Path, opts: Options, overwrite: bool) -> JobStore:
    """The output folder made ready (on overwrite without the earlier run's report and
    kept jobs; the map's folder is replaced by its sweep); the store of finished jobs."""
    if overwrite:
        shutil.rmtree(out / JOBS_DIR, ignore_errors=True)
        for name in ("report.md", "metrics.json"):
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    _write_manifest(out, opts, "running")
    return JobStore(out / JOBS_DIR)


def _write_text(path: Path, text: str) -> None:
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))


def _write_report(st: _Study) -> None:
    lines = [
        *st.lines,
        f"Every metric: `metrics.json`. Command: `rimp-arm reproduce{st.opts.flags()} "
        f"--out {st.out}`.",
        "",
    ]
    _write_text(st.out / "report.md", "\n".join(lines))
    write_json_atomic(st.out / "metrics.json", st.blob)
    _write_manifest(st.out, st.opts, "done", summary=st.summary)
    # the report holds it all now: the kept runs (tens of MB) were for a resume
    shutil.rmtree(st.out / JOBS_DIR, ignore_errors=True)


def _label(key: Any) -> str:
    return " / ".join(map(str, key)) if isinstance(key, tuple) else str(key)


def _parts(st: _Study) -> list[tuple[str, str]]:
    """(part, how much of it finished) for each section asked for."""
    from rimp_arm.studies.boundary import map_size

    rows = []
    for name in SECTIONS:
        if st.opts.section not in (name, "all"):
            continue
        if name in st.finished:
            rows.append((f"section {name}", "all (its report below)"))
            continue
        for group in GROUPS[name]:
            if group in TUNED_GROUPS and not st.opts.tuned:
                continue
            planned = st.store.planned.get(group)
            got = len(st.store.finished.get(group, {}))
            rows.append((group, "not started" if planned is None else f"{got} of {len(planned)}"))
        if name == "map":
            table = st.out / "boundary" / "results.parquet"
            n = len(_read_parquet(table)) if table.is_file() else None
            total = map_size(st.opts.quick)
            state = "not started" if n is None else f"{n} of {total} simulations"
            rows.append(("map (`boundary/results.parquet`)", state))
    return rows


def _read_parquet(path: Path):
    import pandas as pd

    return pd.read_parquet(path)


def _finished_runs(st: _Study) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """Table rows and metrics of the finished jobs of the sections that did not finish."""
    rows: list[str] = []
    blob: dict[str, dict[str, Any]] = {}
    for name, groups in GROUPS.items():
        for group in groups if name not in st.finished else ():
            for key, result in st.store.finished.get(group, {}).items():
                runs = result if isinstance(result, list) else [result]
                for i, r in enumerate(runs):
                    label = _label(key) + (f" [{i}]" if len(runs) > 1 else "")
                    m = getattr(r, "metrics", None)
                    if isinstance(r, dict) and "joints" in r:  # a tuned run keeps its metrics
                        m = r
                    blob.setdefault(group, {})[label] = m if m is not None else "finished"
                    rows.append(f"| {group} | {label} | {_run_cells(m)} |")
    return rows, blob


def _run_cells(m: Mapping[str, Any] | None) -> str:
    if m is None:
        return "- | - | -"

    def f3(key: str, scale: float, f: str) -> str:
        vals = [m["joints"][j].get(key) for j in JOINTS]
        return " / ".join("n/a" if v is None else format(v * scale, f) for v in vals)

    tool = m.get("tool_path_rms_mm")
    tool_s = "n/a" if tool is None else f"{tool:.2f}"
    within = f3("within_1lsb_after_settle", 100, ".1f")
    return f"{within} | {f3('rms_error_lsb', 1, '.2f')} | {tool_s}"


def _write_interrupted(st: _Study) -> None:
    """report.md and metrics.json of what finished, marked interrupted: the sections that
    finished in full, and the finished runs of the others (no claim of theirs judged)."""
    rows, partial = _finished_runs(st)
    lines = [
        "# rimp-arm: reproduction interrupted",
        "",
        "**Interrupted** before it finished: this report holds what finished and judges no "
        f"claim of a section that did not. `rimp-arm reproduce{st.opts.flags()} --resume "
        f"--out {st.out}` runs the rest (the runs kept in `{JOBS_DIR}/` are not run again) "
        "and writes the whole report.",
        "",
        "| part | finished |",
        "|---|---|",
        *(f"| {part} | {state} |" for part, state in _parts(st)),
        "",
        *st.lines,
    ]
    if rows:
        lines += [
            "## Finished runs of the sections that did not finish",
            "",
            "| part | run | within 1 LSB after settle (%) | RMS (LSB) | tool path RMS (mm) |",
            "|---|---|---|---|---|",
            *rows,
            "",
        ]
    _write_text(st.out / "report.md", "\n".join(lines))
    blob = {**st.blob, "interrupted": True, "finished": partial}
    write_json_atomic(st.out / "metrics.json", blob)
    _write_manifest(st.out, st.opts, "interrupted")


def _events_of(s4: Section4) -> dict[str, list]:
    return {cond: next(iter(rs.values())).metrics["events"] for cond, rs in s4.runs.items()}


def cmd_reproduce(args: argparse.Namespace) -> int:
    from rimp_arm.signals import Interrupted

    out = Path(args.out)
    echo = (lambda *a: None) if args.quiet else (lambda s: print(s, file=sys.stderr))
    opts = (args.quick, echo, args.workers, args.section, args.mismatch, args.tuned)
    with Interrupted() as interrupted:
        try:
            blob = reproduce(
                out,
                *opts,
                resume=args.resume,
                overwrite=args.overwrite,
                progress=False if args.quiet else None,
            )
        except KeyboardInterrupt:
            name = signal.Signals(interrupted.signal or signal.SIGINT).name
            print(
                f"\nrimp-arm reproduce: {name}: interrupted; what finished is in "
                f"{out / 'report.md'}; --resume runs the rest",
                file=sys.stderr,
            )
            return 130
    print("\n".join(blob["summary"]).strip())
    print(f"\nreport: {out / 'report.md'}")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    import math

    from rimp_arm.config.scenario import ScenarioError

    if not (math.isfinite(args.excitation) and 0.0 < args.excitation <= 1.0):
        raise ScenarioError(
            f"--excitation {args.excitation}: must be a valve current in (0, 1] "
            "(the fit needs excitation: 0.05-0.2 is typical)"
        )
    from rimp_arm.config.options import parse_sets

    overrides = parse_sets(args.set)
    scn = load_for_run(args.scenario, overrides, "fixed_p")
    if get_plant(scn["scenario"]["model"]).torque_driven:
        raise ScenarioError(
            f"{scn.path}: identify fits model (3)/(5) of a valve-driven arm; the scenario's "
            f"model {scn['scenario']['model']!r} is torque-driven (allowed: "
            f"{', '.join(HYDRAULIC_SCENES)}, e.g. --set scenario.model=rimp1000)"
        )
    duration = scn["scenario"]["duration"]
    if not (math.isfinite(args.window) and 0.1 <= args.window <= duration / 2):
        raise ScenarioError(
            f"--window {args.window}: must be a fit window in s in [0.1, {duration / 2:g}] "
            f"(at least 100 physics steps; at most half of the {duration:g} s path, so that "
            "there are at least two windows)"
        )
    if args.json:
        from rimp_arm.config.options import check_outputs

        check_outputs([("--json", args.json)])
    res = identify(
        args.scenario, excitation=args.excitation, window_s=args.window, overrides=overrides
    )
    s = res.summary()
    print(
        f"model (3) along `{s['scenario']}`: open loop u = K_p0 dr/dt plus a random "
        f"excitation of +-{args.excitation:g} held 50-150 ms (seed {scn['scenario']['seed']}), "
        f"fitted in {args.window:g} s windows"
    )
    print("\n".join(_identify_table(s)))
    print(
        "note: the fitted J/g depends on the excitation level (the orifice law and the "
        "oil-column modes are not model (3)); compare fits at one level"
    )
    if args.json:
        from rimp_arm.files import write_json_atomic

        write_json_atomic(Path(args.json), s)
    return 0


def _mismatch(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not 0.0 < v <= 10.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"{text!r}: allowed: a number in (0, 10]")
    return v


def add_parsers(sub) -> None:
    """Register `rimp-arm reproduce` and `rimp-arm identify` on the CLI's subparsers."""
    _add_reproduce(sub)
    _add_identify(sub)


def _add_reproduce(sub) -> None:
    from rimp_arm.config.options import command

    r = command(
        sub,
        "reproduce",
        "the paper's section-3 and section-4 claims and the boundary map: run, judge, report",
        "rimp-arm reproduce --quick --out out/reproduce",
    )
    r.add_argument("--out", default="out/reproduce", help="report directory")
    r.add_argument("--quick", action="store_true", help="8 s runs (for CI)")
    r.add_argument(
        "--workers",
        type=int,
        default=0,
        help="run on a Dask LocalCluster of N worker processes, as sweeps do (0: here, in "
        "order; the cluster's start costs more than the 40 short runs save)",
    )
    r.add_argument(
        "--section",
        choices=("3", "4", "map", "learned", "all"),
        default="all",
        help="3: the model-reference laws on the electric arm; 4: the sampled-data laws on "
        "the hydraulic arm; map: where the sampled laws hold (the hydraulic arm re-sized x "
        "sampling period x payload, on the sweep machinery); learned: the shipped learned "
        "laws beside the paper's on held-out paths; all: all four",
    )
    r.add_argument(
        "--mismatch",
        type=_mismatch,
        default=MISMATCH,
        help="section 3: every adaptive law starts from K(0) = MISMATCH x K* (K* = J phi_0 "
        "at home); allowed: a number in (0, 10]",
    )
    r.add_argument(
        "--tuned",
        action="store_true",
        help="sections 3 and 4: also tune every law under one budget (Optuna) and report "
        "default and tuned side by side (section 4: the claims judged again)",
    )
    r.add_argument(
        "--resume",
        action="store_true",
        help="finish an interrupted reproduce in --out: run only what is not in its jobs/ "
        "folder (the same options are needed); the report is that of an uninterrupted run",
    )
    r.add_argument("--overwrite", action="store_true", help="replace an earlier reproduce in --out")
    r.add_argument(
        "--quiet", action="store_true", help="print only the claims: no progress on stderr"
    )
    r.set_defaults(func=cmd_reproduce)


def _add_identify(sub) -> None:
    from rimp_arm.config.options import add_set, command

    i = command(
        sub,
        "identify",
        "fit model (3) along a scenario's path (J/g, the velocity gain, g psi' dominance)",
        "rimp-arm identify painting_line --set plant.payload_mass=40 --json out/id.json",
    )
    i.add_argument("scenario", nargs="?", default="painting_line")
    i.add_argument("--excitation", type=float, default=0.1, help="valve-current amplitude")
    i.add_argument("--window", type=float, default=1.0, help="fit window (s)")
    i.add_argument("--json", metavar="PATH", help="write the summary as JSON")
    add_set(
        i,
        "override a scenario key (repeatable), e.g. plant.area_scale=2 or "
        "scenario.model=rimp1000_rated60",
    )
    i.set_defaults(func=cmd_identify)
