"""`rimp-arm reproduce --section 3`: the paper's section-3 claims (model-reference laws on
the d-c motor arm of model (4)) in one command, each with numbers, held or not.

The figure of merit of section 3 is the model-following error e = y - psi (y the output of
the reference model (7) inside the law), in encoder counts of the motor-shaft encoders;
r - psi and the tool path are given too, since (7) lags r by design.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.engine.runner import RunResult, load_for_run, run_scenario
from rimp_arm.model import JOINTS, physics_timestep

#: the laws of sections 2-3 and the baselines, (label, controller, parameters)
LAWS3: list[tuple[str, str, dict[str, Any]]] = [
    ("(6) fixed gains", "pd_fixed", {}),
    ("(12)-(13) Dubowsky", "mrac_dubowsky", {}),
    ("(16)+(19) sensitivity", "mrac_sensitivity", {}),
    ("(20) Lyapunov", "mrac_lyapunov", {}),
    ("(21) SPR", "mrac_spr", {}),
    ("(6)+integral, (21)", "mrac_spr_integral", {}),
    ("PD + gravity", "pd_gravity", {}),
    ("computed torque", "computed_torque", {}),
]
PATHS3 = {
    "painting line": "electric_painting_line",
    "welding circle": "electric_welding_circle",
    "pick-up 4 kg": "electric_payload_pickup",
    "drop 4 kg": "electric_payload_drop",
}
#: a non-SPR h for (21): h0/h1 = 500 1/s > b/a = 40 1/s
NON_SPR = {"h0": 50.0, "h1": 0.1, "allow_non_spr": True}


def claim_lines(claims: list[dict[str, Any]]) -> list[str]:
    """A claim per bullet: HOLDS / DOES NOT HOLD, the claim, its evidence (report.md)."""
    lines = []
    for c in claims:
        lines += [
            f"- **{'HOLDS' if c['holds'] else 'DOES NOT HOLD'}**: {c['claim']}.",
            f"  {c['evidence']}.",
        ]
    return lines


def _run(
    scenario: str, law: str, params: Mapping[str, Any], period: float | None = None
) -> RunResult:
    """scenario run with `law` and params. With `period` (a law taken to the other plant),
    at that period and with the law's own defaults for every other parameter: none of the
    scenario file's [controller] values (a `gamma` of (23) is not one of (21))."""
    over: dict[str, Any] = {}
    if period is not None:
        from rimp_arm.config.scenario import DELETE

        file_keys = load_for_run(scenario, {}, None).data["controller"]
        over = {f"controller.{k}": DELETE for k in file_keys if k not in ("name", "period")}
        over["controller.period"] = period
    over.update({f"controller.{k}": v for k, v in params.items()})
    return run_scenario(load_for_run(scenario, over, law))


def model_error(r: RunResult) -> np.ndarray | None:
    """e = y - psi at the sampling instants (LSB), (K, 3), or None without a model."""
    if "y" not in r.internals:
        return None
    return (r.internals["y"][0] - r.psi[0]) / r.metrics["lsb_rad"]


def _rms(x: np.ndarray, axis=0) -> np.ndarray:
    return np.sqrt(np.mean(x**2, axis=axis)) if x.size else np.full(3, np.nan)


def _tool(r: RunResult) -> float:
    """Tool-path RMS (mm); a run that diverged or lost tracking counts as infinitely bad
    (never as a NaN that a comparison would read as neither better nor worse)."""
    m = r.metrics
    v = m["tool_path_rms_mm"]
    return float("inf") if m["diverged"] or m["lost_tracking"] or not np.isfinite(v) else v


def _window(r: RunResult, a: float, b: float) -> np.ndarray:
    return (r.t > a) & (r.t <= b)


def _f3(v, f=".0f") -> str:
    return " / ".join("n/a" if x != x else format(x, f) for x in v)


def _claims_a() -> tuple[list[dict[str, Any]], dict[str, RunResult]]:
    """(a): J constant, the waist alone moving; (21) with an SPR h and with a non-SPR h."""
    spr = _run("electric_waist_swing", "mrac_spr", {})
    bad = _run("electric_waist_swing", "mrac_spr", NON_SPR)
    early, late = (1.0, 3.0), (4.0, 6.0)
    ea = {k: _rms(model_error(r)[_window(r, *early), 0]) for k, r in (("spr", spr), ("bad", bad))}
    la = {k: _rms(model_error(r)[_window(r, *late), 0]) for k, r in (("spr", spr), ("bad", bad))}
    diverged_bad = bad.metrics["diverged"] or bad.metrics["lost_tracking"]
    spr_note = (
        f"waist RMS e over {early[0]:g}-{early[1]:g} s -> {late[0]:g}-{late[1]:g} s with the SPR "
        f"h = [1, 0.1]: {ea['spr']:.1f} -> {la['spr']:.1f} LSB, K_p(end) = "
        f"{spr.internals['kp'][0, -1, 0]:.3g}"
    )
    # "xi -> 0": the late error at most half the early one
    decays = {k: bool(la[k] <= 0.5 * ea[k]) for k in ("spr", "bad")}
    a1 = {
        "claim": "(a1) with J constant (the waist alone moving), (21) with an SPR h drives xi -> 0",
        "holds": decays["spr"],
        "evidence": spr_note
        + (
            ""
            if decays["spr"]
            else ". The error stays small and bounded but does not decay: the waist's "
            "Coulomb friction (0.46 of the peak torque, model README) is outside model (4)"
        )
        + ". On model (4) itself (no friction, no gravity) it decays by a factor of about "
        "45 in 20 s (tests/test_mrac.py)",
    }
    a2 = {
        "claim": "(a2) with a non-SPR h, (21) does not drive xi -> 0",
        "holds": bool(diverged_bad or not decays["bad"]),
        "evidence": f"h = [50, 0.1] (h0/h1 = 500 > b/a = 40, allow_non_spr): waist RMS e "
        f"{ea['bad']:.1f} -> {la['bad']:.1f} LSB over the same windows, K_p(end) = "
        f"{bad.internals['kp'][0, -1, 0]:.3g}"
        + (", tracking lost or diverged" if diverged_bad else "")
        + f"; {spr_note}",
    }
    return [a1, a2], {"SPR h": spr, "non-SPR h": bad}


def _claim_b(pick: dict[str, RunResult]) -> dict[str, Any]:
    """(b): after a sudden heavy pick-up, (12)-(13) against (16)+(19)."""
    t_pick = next(e["t"] for e in load_for_run(PATHS3["pick-up 4 kg"], {}, None)["events"])
    rec: dict[str, np.ndarray] = {}
    for label in ("(12)-(13) Dubowsky", "(16)+(19) sensitivity", "(6) fixed gains"):
        r = pick[label]
        rec[label] = _rms(model_error(r)[_window(r, t_pick, t_pick + 1.0)])
    dub, sens = rec["(12)-(13) Dubowsky"], rec["(16)+(19) sensitivity"]
    worse = [j for j in range(3) if dub[j] > sens[j]]
    # (12)-(13) adapts little at its default q0; ten times faster adaptation:
    fast = _run("electric_payload_pickup", "mrac_dubowsky", {"q0": 0.03, "q1": 0.003})
    fm = fast.metrics
    fast_note = (
        "tracking lost or diverged: " + fm["problems"][0]
        if fm["diverged"] or fm["lost_tracking"]
        else f"RMS e {_f3(_rms(model_error(fast)[_window(fast, t_pick, t_pick + 1.0)]), '.1f')} LSB"
    )
    return {
        "claim": "(b) after a sudden heavy pick-up, (12)-(13) (sensitivities blind to "
        "psi) recovers tracking of the reference model more slowly than (16)+(19) (a larger "
        "model-following error over the second after the grip, on most joints)",
        "holds": len(worse) >= 2,
        "evidence": "RMS e in the 1 s after the 4 kg grip (waist / shoulder / elbow): "
        f"(12)-(13) {_f3(dub, '.1f')}; (16)+(19) {_f3(sens, '.1f')}; fixed (6) "
        f"{_f3(rec['(6) fixed gains'], '.1f')} LSB; (12)-(13) worse on "
        f"{len(worse)} of 3 joints. (12)-(13) adapts little at its default q0 = 0.003; "
        f"with q0 = 0.03, q1 = 0.003: {fast_note}",
    }


def _claims_c(runs: dict[str, dict[str, RunResult]]):
    """(c) and (c'): J(t) varying, adaptive laws against fixed (6) and computed torque;
    returns (claims, the results table's rows, the joints x paths count per law)."""
    table = []
    better, total = {}, {}
    for cond, by_law in runs.items():
        fixed_e = _rms(model_error(by_law["(6) fixed gains"])[by_law["(6) fixed gains"].t > 1.0])
        for label, _, _ in LAWS3:
            r = by_law[label]
            e = model_error(r)
            erms = _rms(e[r.t > 1.0]) if e is not None else np.full(3, np.nan)
            m = r.metrics
            rp = [m["joints"][j]["rms_error_lsb"] for j in JOINTS]
            bad_run = m["diverged"] or m["lost_tracking"]
            table.append(
                f"| {cond} | {label} | {_f3(erms)} | {_f3(rp)} | {m['tool_path_rms_mm']:.2f} | "
                f"{_f3([m['joints'][j]['saturation_fraction'] * 100 for j in JOINTS], '.1f')} | "
                f"{'lost/diverged' if bad_run else 'ok'} |"
            )
            if label.startswith("(1") or label.startswith("(2") or "integral" in label:
                better[label] = better.get(label, 0) + int(np.sum(erms < fixed_e))
                total[label] = total.get(label, 0) + 3
    ct_tool = np.mean([_tool(by["computed torque"]) for by in runs.values()])
    best = {label: np.mean([_tool(by[label]) for by in runs.values()]) for label in better}
    c = {
        "claim": "(c) along fast paths with J(t) varying, the adaptive laws follow the "
        "reference model better than law (6) with fixed gains",
        "holds": all(better[k] > total[k] / 2 for k in better),
        "evidence": "joints x paths where RMS e beats fixed (6): "
        + "; ".join(f"{k} {better[k]}/{total[k]}" for k in better)
        + " (the integral law follows its own model, (7) with integral action)",
    }
    c2 = {
        "claim": "(c') a decentralised adaptive law tracks the path as well as the "
        "centralised computed torque with the nominal model (tool-path RMS within 25%)",
        "holds": bool(min(best.values()) <= 1.25 * ct_tool),
        "evidence": f"mean tool path RMS: computed torque {ct_tool:.2f} mm; "
        + "; ".join(f"{k} {v:.2f} mm" for k, v in best.items()),
    }
    return [c, c2], table, better


def _brief(r: RunResult) -> str:
    m = r.metrics
    flag = " (tracking lost or diverged)" if m["diverged"] or m["lost_tracking"] else ""
    return (
        f"RMS r - psi {_f3([m['joints'][j]['rms_error_lsb'] for j in JOINTS])} LSB, "
        f"tool {m['tool_path_rms_mm']:.1f} mm{flag}"
    )


def _claims_d(runs: dict[str, dict[str, RunResult]], model4_laws) -> tuple[list, dict]:
    """(d): each plant its own laws, each law at the period it was made for, with its own
    default parameters."""
    hyd4 = _run("painting_line", "mrac_spr", {}, period=physics_timestep("rimp1000"))
    ele4 = _run("electric_painting_line", "sampled_proportional", {}, period=0.05)
    sec4 = _run("painting_line", "sampled_proportional", {})
    ele3 = runs["painting line"]["(21) SPR"]
    model4 = {k: _tool(runs["painting line"][k]) for k in model4_laws}
    best_label = min(model4, key=model4.get)
    best_ele = model4[best_label]
    d1 = {
        "claim": "(d1) a model-(4) law does worse on the hydraulic arm than the section-4 "
        "law made for it",
        "holds": bool(_tool(hyd4) > _tool(sec4)),
        "evidence": f"hydraulic painting_line: (ii) at 50 ms {_brief(sec4)}; (21) at 1 ms, "
        f"its own defaults, {_brief(hyd4)}. (21) treats u as a torque (model (4)); the "
        "valve current sets a velocity (model (5)), and (21) follows its reference model "
        "(7), which lags r by about b dr/dt by design",
    }
    d2 = {
        "claim": "(d2) a section-4 law does worse on the electric arm than the model-(4) "
        "laws made for it",
        "holds": bool(_tool(ele4) > best_ele),
        "evidence": f"electric_painting_line: (ii) at 50 ms, its own defaults, "
        f"{_brief(ele4)}; the best model-(4) law, {best_label}, tool {best_ele:.1f} mm; "
        f"(21) {_brief(ele3)}. Law (24) treats u as a velocity command (model (5)); on the "
        "current-driven arm u is a torque, held for 50 ms",
    }
    results = {
        "hydraulic_mrac_spr": hyd4.metrics,
        "electric_sampled_proportional": ele4.metrics,
    }
    return [d1, d2], results


def _lines3(claims: list[dict[str, Any]], table: list[str]) -> list[str]:
    """The report's section 3."""
    return [
        "## Section 3: model-reference laws on the d-c motor arm",
        "",
        "Plant: `models/electric_arm` (PUMA 560 joints 1-3, d-c motors in current mode, "
        "model README), laws at the physics rate (1 ms); encoders on the motor shafts, 10 bit "
        "(1 LSB = 6.1 mrad of the motor, 0.06-0.11 mrad of the joint). e = y - psi is the "
        "model-following error (y: reference model (7), a = 0.0025 s^2, b = 0.1 s); r - psi "
        "includes the lag of (7) behind r. Values after the first second; joints waist / "
        "shoulder / elbow. Gravity and Coulomb friction are in the plant, not in model (4).",
        "",
        "### Claims",
        "",
        *claim_lines(claims),
        "",
        "### Results",
        "",
        "| path | law | RMS e = y - psi (LSB) | RMS r - psi (LSB) | tool path RMS (mm) | "
        "saturated (%) | run |",
        "|---|---|---|---|---|---|---|",
        *table,
        "",
    ]


def section3(quick: bool = False, echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the section-3 experiments and judge them; returns {lines (report markdown),
    claims, results, plot_runs}."""
    claims, runs_a = _claims_a()
    results: dict[str, Any] = {
        "a": {"spr": runs_a["SPR h"].metrics, "non_spr": runs_a["non-SPR h"].metrics}
    }
    echo("  section 3 (a) done")
    # (c) every law along the fast paths (b uses the pick-up runs)
    keep = ("painting line", "pick-up 4 kg") if quick else tuple(PATHS3)
    runs: dict[str, dict[str, RunResult]] = {}
    for cond, scn in PATHS3.items():
        if cond in keep:
            runs[cond] = {label: _run(scn, law, params) for label, law, params in LAWS3}
            echo(f"  section 3 {cond} done")
    claims.append(_claim_b(runs["pick-up 4 kg"]))
    claims_c, table, better = _claims_c(runs)
    claims += claims_c
    claims_d, results_d = _claims_d(runs, better)
    claims += claims_d
    echo("  section 3 (d) done")
    results["c"] = {
        cond: {label: r.metrics for label, r in by.items()} for cond, by in runs.items()
    }
    results["d"] = results_d
    return {
        "lines": _lines3(claims, table),
        "claims": claims,
        "results": results,
        "plot_runs": {"a": runs_a, "pick": runs["pick-up 4 kg"]},
    }


def plots3(out: Path, s3: Mapping[str, Any]) -> list[str]:
    """e = y - psi and the gains K_p of the section-3 runs (PNG)."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    sets = {
        "section3_pickup": (s3["plot_runs"]["pick"], [2.0]),
        "section3_waist_spr": (s3["plot_runs"]["a"], []),
    }
    for name, (by_law, events) in sets.items():
        fig, axes = plt.subplots(4, 1, figsize=(11, 11), sharex=True, layout="constrained")
        for label, r in by_law.items():
            e = model_error(r)
            if e is None:
                continue
            for j, joint in enumerate(JOINTS):
                axes[j].plot(r.t, e[:, j], lw=0.8, label=label)
                axes[j].set_ylabel(f"{joint} e = y - psi (LSB)")
            kp = r.internals["kp"][0]
            for j, joint in enumerate(JOINTS):
                axes[3].plot(r.t, kp[:, j] / kp[0, j], lw=0.8, label=f"{label} {joint}")
        axes[3].set_ylabel("K_p / K_p(0) (-)")
        axes[3].set_yscale("log")
        axes[3].set_xlabel("time (s)")
        for ax in axes:
            for t in events:
                ax.axvline(t, color="k", ls="--", lw=0.8)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize=8)
        axes[3].legend(loc="upper left", fontsize=6, ncol=3, framealpha=0.6)
        fig.suptitle(f"{name}: model-following error and gains")
        fig.savefig(out / f"{name}.png", dpi=110)
        plt.close(fig)
        files.append(f"{name}.png")
    return files
