"""`rimp-arm reproduce --section 3`: the paper's section-3 claims (model-reference laws on
the d-c motor arm of model (4)) in one command, each with numbers, held or not.

Fair to the laws, as an independent reviewer would judge them:
- every adaptive law starts from a stated mismatch K(0) = MISMATCH K* (K* = J phi_0 at
  `home`), so that it has something to adapt; the report plots K(t) against K*(t) =
  J(t) phi_0 (J(t) from MuJoCo's mass matrix) and gives a persistent-excitation level;
- every verdict is a test that can fail, with its threshold stated;
- (b) is judged over a grid of adaptation gains, each law tuned on the nominal path;
- (c') and (d2) separate the reference model's own lag from the model-following error,
  and are re-run with the prefilter (model (7)'s output follows r) that every law gets.

The figure of merit of section 3 is the model-following error e = y - psi (y the output of
the reference model (7) inside the law), in encoder counts of the motor-shaft encoders;
r - psi and the tool path are given too.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rimp_arm.controllers import REGISTRY
from rimp_arm.controllers.mrac import A_DEFAULT_S2, B_DEFAULT_S, ModelReferenceLaw
from rimp_arm.engine.loading import load_batch
from rimp_arm.engine.runner import RunResult, load_for_run, run_scenario
from rimp_arm.model import JOINTS, physics_timestep
from rimp_arm.studies import section3_signals as sig
from rimp_arm.studies.cluster import JobStore, run_jobs

#: K(0) / K* of every adaptive law (and of the fixed law it is compared with)
MISMATCH = 0.5
#: (label, controller, parameters); "(6) fixed at K*" is the fixed law at the ideal gains
LAWS3: list[tuple[str, str, dict[str, Any]]] = [
    ("(6) fixed gains", "pd_fixed", {}),
    ("(12)-(13) Dubowsky", "mrac_dubowsky", {}),
    ("(16)+(19) sensitivity", "mrac_sensitivity", {}),
    ("(20) Lyapunov", "mrac_lyapunov", {}),
    ("(21) SPR", "mrac_spr", {}),
    ("(6)+integral, (21)", "mrac_spr_integral", {}),
    ("(6) fixed at K*", "pd_fixed", {}),
    ("PD + gravity", "pd_gravity", {}),
    ("computed torque", "computed_torque", {}),
    ("Slotine-Li", "slotine_li", {}),
    ("Seraji 1989", "seraji", {}),
]
LAWS3 = [law for law in LAWS3 if law[1] in REGISTRY]
#: the adaptive model-reference laws of sections 2-3 (the claims are about these)
ADAPTIVE = [lab for lab, law, _ in LAWS3 if law.startswith("mrac_")]
PATHS3 = {
    "painting line": "electric_painting_line",
    "welding circle": "electric_welding_circle",
    "pick-up 4 kg": "electric_payload_pickup",
    "drop 4 kg": "electric_payload_drop",
}
#: the arm closest to model (4): no joint or motor friction (claims (a1), (a2))
FRICTIONLESS = {"scenario.model": "electric_frictionless"}
#: (a2): h = [h0, h1] pairs; the first two at the same gamma and h0 (SPR iff h0/h1 < b/a)
H_PAIRS = {
    "SPR [1, 0.1]": {"h0": 1.0, "h1": 0.1},
    "non-SPR [1, 0.002]": {"h0": 1.0, "h1": 0.002, "allow_non_spr": True},
    "SPR [50, 5]": {"h0": 50.0, "h1": 5.0},
    "non-SPR [50, 0.1]": {"h0": 50.0, "h1": 0.1, "allow_non_spr": True},
}
#: (b): the adaptation gains tried, each law tuned on the nominal (empty) pick-up path
C_GRID = (100.0, 300.0, 1000.0)
Q0_GRID = (0.001, 0.003, 0.01)
EARLY, LATE = (1.0, 3.0), (4.0, 6.0)
#: (c): an adaptive law fails if any joint x path is this much worse than fixed (6)
WORSE_LIMIT = 1.5


def start_gains(law: str, mismatch: float) -> dict[str, Any]:
    """K(0) = mismatch x K* of a model-reference law (`ModelReferenceLaw.start_values`),
    {} for any other law."""
    cls = REGISTRY[law]
    return cls.start_values(mismatch) if issubclass(cls, ModelReferenceLaw) else {}


def run3(
    scenario: str,
    law: str,
    params: Mapping[str, Any],
    mismatch: float = 1.0,
    extra: Mapping[str, Any] | None = None,
    period: float | None = None,
) -> RunResult:
    """scenario run with `law` started at `mismatch` x K*, params and [section] overrides
    `extra`. With `period` (a law taken to the other plant), at that period and with the
    law's own defaults for every other parameter: none of the scenario file's [controller]
    values (a `gamma` of (23) is not one of (21))."""
    over: dict[str, Any] = {}
    if period is not None:
        from rimp_arm.config.scenario import DELETE

        file_keys = load_for_run(scenario, {}, None).data["controller"]
        over = {f"controller.{k}": DELETE for k in file_keys if k not in ("name", "period")}
        over["controller.period"] = period
    over.update(_law_overrides(law, params, mismatch, extra))
    return run_scenario(load_for_run(scenario, over, law))


def _law_overrides(law, params, mismatch, extra) -> dict[str, Any]:
    """--set keys: K(0) = mismatch x K*, then params, then the [section] overrides extra."""
    params = {**start_gains(law, mismatch), **params}
    return {f"controller.{k}": v for k, v in params.items()} | dict(extra or {})


def run3_batch(
    scenario: str,
    law: str,
    params: Mapping[str, Any],
    per_sim: Mapping[str, list],
    mismatch: float = 1.0,
    extra: Mapping[str, Any] | None = None,
) -> list[RunResult]:
    """As `run3`, one Batch with the per-simulation values per_sim ({--set key: values});
    each simulation's result equals its single run (`RunResult.sim`)."""
    over = _law_overrides(law, params, mismatch, extra)
    r = run_scenario(load_batch(scenario, over, law, per_sim))
    return [r.sim(i) for i in range(r.psi.shape[0])]


def claim_lines(claims: list[dict[str, Any]]) -> list[str]:
    """A claim per bullet: HOLDS / DOES NOT HOLD, the claim, its evidence (report.md)."""
    lines = []
    for c in claims:
        lines += [
            f"- **{'HOLDS' if c['holds'] else 'DOES NOT HOLD'}**: {c['claim']}.",
            f"  {c['evidence']}.",
        ]
    return lines


# --- what a run shows ---------------------------------------------------------------------


def model_error(r: RunResult) -> np.ndarray | None:
    """e = y - psi at the sampling instants (LSB), (K, 3), or None without a model."""
    if "y" not in r.internals:
        return None
    return (r.internals["y"][0] - r.psi[0]) / r.metrics["lsb_rad"]


def _window(r: RunResult, a: float, b: float) -> np.ndarray:
    return (r.t > a) & (r.t <= b)


def _bad(r: RunResult) -> bool:
    return bool(r.metrics["diverged"] or r.metrics["lost_tracking"])


def _tool(r: RunResult) -> float:
    """Tool-path RMS (mm); a run that diverged or lost tracking counts as infinitely bad
    (never as a NaN that a comparison would read as neither better nor worse)."""
    v = r.metrics["tool_path_rms_mm"]
    return float("inf") if _bad(r) or not np.isfinite(v) else v


def _f3(v, f=".0f") -> str:
    return " / ".join("n/a" if x != x else format(x, f) for x in v)


@functools.lru_cache(maxsize=16)
def _payload_timeline(scenario: str) -> tuple[float, bool, tuple[tuple[float, str], ...]]:
    """(payload kg, held at the start, (t, event type) ...) of a scenario file."""
    scn = load_for_run(scenario, {}, None)
    events = tuple((ev["t"], ev["type"]) for ev in scn["events"])
    return (
        scn["plant"]["payload_mass"] or 0.0,
        scn["plant"]["payload_attached"] is not False,
        events,
    )


def _payload_held(r: RunResult, scenario: str) -> np.ndarray:
    """The payload (kg) the arm holds at each sample, from the scenario and its events."""
    kg, attached, events = _payload_timeline(scenario)
    held = np.full(r.t.shape, kg if attached else 0.0)
    for t, kind in events:
        held[r.t > t] = kg if kind == "payload_pickup" else 0.0
    return held


@dataclass
class Adaptation:
    """K(t), K*(t) and the excitation of one run: kp, kv, kp_star, kv_star (K, 3);
    pe (3,) the persistent-excitation level (command^2 s, `sig.excitation`)."""

    kp: np.ndarray
    kv: np.ndarray
    kp_star: np.ndarray
    kv_star: np.ndarray
    pe: np.ndarray

    def end_ratio(self) -> tuple[np.ndarray, np.ndarray]:
        return self.kp[-1] / self.kp_star[-1], self.kv[-1] / self.kv_star[-1]

    def max_kp_ratio(self) -> np.ndarray:
        return np.max(self.kp / self.kp_star, axis=0)


def adaptation(r: RunResult, scenario: str, variant: str = "electric") -> Adaptation | None:
    if "kp" not in r.internals:
        return None
    gear, _ = sig.motor_scales(variant)
    j_t = sig.rotor_inertia(r.psi[0] / gear, _payload_held(r, scenario), variant)
    ks = sig.k_star(j_t, A_DEFAULT_S2, B_DEFAULT_S)
    dt = float(r.t[1] - r.t[0])
    omega = np.stack([r.psi[0] - r.ref[0], sig.velocity(r.psi[0], dt)], -1)
    pe = sig.excitation(omega, np.median(ks, axis=0), dt)
    return Adaptation(r.internals["kp"][0], r.internals["kv"][0], ks[..., 0], ks[..., 1], pe)


def tool_decomposition(r: RunResult, variant: str = "electric") -> dict[str, float]:
    """RMS (mm) after the first second of the tool-path errors FK(psi) - FK(r) (total),
    FK(y) - FK(r) (the reference model's lag floor) and FK(psi) - FK(y) (the model-following
    error), FK the forward kinematics of the tool site."""
    gear, _ = sig.motor_scales(variant)
    sel = r.t > 1.0
    fk = {k: sig.tool_path(v[0][sel] / gear, variant) for k, v in (("psi", r.psi), ("r", r.ref))}
    out = {"total": 1e3 * float(sig.rms(np.linalg.norm(fk["psi"] - fk["r"], axis=1)))}
    if "y" in r.internals:
        fk_y = sig.tool_path(r.internals["y"][0][sel] / gear, variant)
        out["lag"] = 1e3 * float(sig.rms(np.linalg.norm(fk_y - fk["r"], axis=1)))
        out["following"] = 1e3 * float(sig.rms(np.linalg.norm(fk["psi"] - fk_y, axis=1)))
    return out


# --- the jobs ------------------------------------------------------------------------------


def _jobs(quick: bool, mismatch: float) -> dict[Any, tuple]:
    """Every run of section 3 as {key: (run3, scenario, law, params, mismatch, extra)}."""
    jobs: dict[Any, tuple] = {}
    swing = "electric_waist_swing"
    jobs["a1", "shipped"] = (run3, swing, "mrac_spr", H_PAIRS["SPR [1, 0.1]"], mismatch)
    hs = {
        f"controller.{k}": [h.get(k, False) for h in H_PAIRS.values()]
        for k in ("h0", "h1", "allow_non_spr")
    }
    jobs["a2"] = (run3_batch, swing, "mrac_spr", {}, hs, mismatch, FRICTIONLESS)
    # (b): each gain on the nominal path (the pick-up gripping 1 g) and with the 4 kg grip
    pick = PATHS3["pick-up 4 kg"]
    mass = {
        "plant.payload_mass": [sig.EMPTY_KG, load_for_run(pick, {}, None)["plant"]["payload_mass"]]
    }
    grids = {
        "c": {"controller.c": list(C_GRID)},
        "q0": {"controller.q0": list(Q0_GRID), "controller.q1": [q / 10 for q in Q0_GRID]},
    }
    for key, law in (("c", "mrac_sensitivity"), ("q0", "mrac_dubowsky")):
        per_sim = {k: [v for v in vals for _ in (0, 1)] for k, vals in grids[key].items()}
        per_sim |= {k: v * len(grids[key][next(iter(grids[key]))]) for k, v in mass.items()}
        jobs["b", key] = (run3_batch, pick, law, {}, per_sim, mismatch)
    keep = ("painting line", "pick-up 4 kg") if quick else tuple(PATHS3)
    for cond in keep:
        for label, law, params in LAWS3:
            m = 1.0 if label == "(6) fixed at K*" else mismatch
            jobs["c", cond, label] = (run3, PATHS3[cond], law, params, m)
    for label, law, params in LAWS3:
        if issubclass(REGISTRY[law], ModelReferenceLaw):
            m = 1.0 if label == "(6) fixed at K*" else mismatch
            p = {**params, "prefilter": True}
            jobs["prefilter", label] = (run3, PATHS3["painting line"], law, p, m)
    hyd_period = physics_timestep("rimp1000")
    jobs["d", "hyd4"] = (run3, "painting_line", "mrac_spr", {}, 1.0, None, hyd_period)
    ele = ("electric_painting_line", "sampled_proportional", {}, 1.0, None, 0.05)
    jobs["d", "ele4"] = (run3, *ele)
    jobs["d", "sec4"] = (run3, "painting_line", "sampled_proportional", {})
    return jobs


#: the adaptation rules as printed: no saturation-aware update (the paper's proofs assume no
#: saturation); the testbed's default is "freeze"
AS_PRINTED = "off"


def printed_jobs(jobs: Mapping[Any, tuple], anti_windup: str = AS_PRINTED) -> dict[Any, tuple]:
    """The jobs whose law has an anti-windup rule, with `anti_windup` set: the runs that
    change when the rules are taken as printed (the others are the same runs)."""
    out = {}
    for key, job in jobs.items():
        law, params = job[2], job[3]
        if "anti_windup" in REGISTRY[law].params:
            out[key] = (*job[:3], {**params, "anti_windup": anti_windup}, *job[4:])
    return out


def _unbatch(done: Mapping[Any, Any]) -> dict[Any, RunResult]:
    """The batched jobs' simulations under the keys the claims read: ("a2", h name) and
    ("b", "c" | "q0", value, "nominal" | "pick-up")."""
    out = {k: v for k, v in done.items() if k != "a2" and k[0] != "b"}
    out.update({("a2", name): r for name, r in zip(H_PAIRS, done["a2"], strict=True)})
    for key, grid in (("c", C_GRID), ("q0", Q0_GRID)):
        sims = iter(done["b", key])
        for value in grid:
            for where in ("nominal", "pick-up"):
                out["b", key, value, where] = next(sims)
    return out


# --- the claims ----------------------------------------------------------------------------


def _early_late(r: RunResult, j: int = 0) -> tuple[float, float]:
    e = model_error(r)
    return (
        float(sig.rms(e[_window(r, *EARLY), j])),
        float(sig.rms(e[_window(r, *LATE), j])),
    )


def _claim_a1(done, mismatch: float) -> dict[str, Any]:
    """(a1) J constant: (21) with an SPR h drives xi -> 0, judged on the friction-free arm
    (late RMS e <= half the early one), the shipped arm's result beside it."""
    swing = "electric_waist_swing"
    free, shipped = done["a2", "SPR [1, 0.1]"], done["a1", "shipped"]
    ef, lf = _early_late(free)
    es, ls = _early_late(shipped)
    af = adaptation(free, swing, "electric_frictionless")
    kp_end, kv_end = af.end_ratio()
    return {
        "claim": "(a1) with J constant (the waist alone moving), (21) with an SPR h drives "
        "xi -> 0 (judged on `electric_frictionless`, the arm closest to model (4): the "
        "waist's RMS e over 4-6 s at most half that over 1-3 s)",
        "holds": bool(lf <= 0.5 * ef) and not _bad(free),
        "evidence": f"from K(0) = {mismatch:g} K*, h = [1, 0.1], defaults otherwise: waist RMS "
        f"e {ef:.1f} -> {lf:.1f} LSB, K_p/K_p* {kp_end[0]:.2f}, K_v/K_v* {kv_end[0]:.2f} at the "
        f"end, excitation level {af.pe[0]:.2g} (command^2 s per 1 s window); on the shipped "
        f"arm (Coulomb friction 0.46 of the peak torque on the waist) {es:.1f} -> {ls:.1f} LSB",
    }


def _claim_a2(done) -> dict[str, Any]:
    """(a2): a non-SPR h does not drive xi -> 0: its late RMS at least twice the SPR one at
    the same gamma and h0; the pair at 50x the gain size beside it as a control."""
    rows = {name: _early_late(done["a2", name]) for name in H_PAIRS}
    spr, bad = rows["SPR [1, 0.1]"][1], rows["non-SPR [1, 0.002]"][1]
    return {
        "claim": "(a2) with a non-SPR h, (21) does not drive xi -> 0 (at the same gamma and "
        "h0 as an SPR h, the non-SPR late RMS e at least 2x the SPR one)",
        "holds": bool(bad >= 2.0 * spr) or _bad(done["a2", "non-SPR [1, 0.002]"]),
        "evidence": "waist RMS e 1-3 s -> 4-6 s on `electric_frictionless`: "
        + "; ".join(f"h = {name} {a:.1f} -> {b:.1f} LSB" for name, (a, b) in rows.items())
        + ". The control pair at h0 = 50 shows what the gain size alone does",
    }


def _rms_after(r: RunResult, t0: float, span: float = 1.0) -> np.ndarray:
    return sig.rms(model_error(r)[_window(r, t0, t0 + span)])


def _claim_b(done) -> tuple[dict[str, Any], list[str]]:
    """(b) after a sudden heavy pick-up, (12)-(13) recovers more slowly than (16)+(19): the
    grid c x q0, each law tuned on the nominal (empty) path, judged at the tuned pair."""
    t_pick = next(e["t"] for e in load_for_run(PATHS3["pick-up 4 kg"], {}, None)["events"])
    # a run that diverged or lost tracking is infinitely bad, never a NaN that reads as
    # neither worse nor better (and that `min` would keep as the tuned gain)
    after = {
        k[1:3]: np.full(3, np.inf) if _bad(r) else _rms_after(r, t_pick)
        for k, r in done.items()
        if k[0] == "b" and k[3] == "pick-up"
    }
    nominal = {
        k[1:3]: np.inf if _bad(r) else float(np.mean(sig.rms(model_error(r)[r.t > 1.0])))
        for k, r in done.items()
        if k[0] == "b" and k[3] == "nominal"
    }
    c_best = min(C_GRID, key=lambda c: nominal["c", c])
    q_best = min(Q0_GRID, key=lambda q: nominal["q0", q])
    grid = ["| (16)+(19) c \\ (12)-(13) q0 | " + " | ".join(f"{q:g}" for q in Q0_GRID) + " |"]
    grid.append("|---" * (len(Q0_GRID) + 1) + "|")
    for c in C_GRID:
        cells = [f"{int(np.sum(after['q0', q] > after['c', c]))}/3" for q in Q0_GRID]
        grid.append(f"| {c:g} | " + " | ".join(cells) + " |")
    dub, sens = after["q0", q_best], after["c", c_best]
    worse = int(np.sum(dub > sens))
    cells = sum(int(np.sum(after["q0", q] > after["c", c])) >= 2 for q in Q0_GRID for c in C_GRID)
    return {
        "claim": "(b) after a sudden heavy pick-up, (12)-(13) (sensitivities blind to psi) "
        "recovers tracking of the reference model more slowly than (16)+(19) (a larger RMS "
        "e over the second after the grip on at least 2 of 3 joints, each law at its gain "
        "tuned on the nominal path)",
        "holds": worse >= 2,
        "evidence": f"tuned on the pick-up path gripping 1 g: c = {c_best:g}, q0 = "
        f"{q_best:g} (q1 = q0/10); RMS e in the 1 s after the 4 kg grip (waist / shoulder / "
        f"elbow): (12)-(13) {_f3(dub, '.1f')}; (16)+(19) {_f3(sens, '.1f')} LSB; (12)-(13) "
        f"worse on {worse} of 3 joints. Over the grid (table below) (12)-(13) is worse on "
        f"at least 2 joints in {cells} of {len(C_GRID) * len(Q0_GRID)} pairings",
    }, grid


def _claim_c(runs: Mapping[str, Mapping[str, RunResult]]) -> tuple[dict[str, Any], dict]:
    """(c) each adaptive law beats fixed (6) (same K(0)) on most joints x paths, and is
    nowhere more than WORSE_LIMIT x worse."""
    per_law = {}
    for label in ADAPTIVE:
        ratios = []
        for by in runs.values():
            fixed = sig.rms(model_error(by["(6) fixed gains"])[by["(6) fixed gains"].t > 1.0])
            r = by[label]
            e = sig.rms(model_error(r)[r.t > 1.0]) if not _bad(r) else np.full(3, np.inf)
            ratios += list(e / fixed)
        ratios = np.array(ratios)
        per_law[label] = (int(np.sum(ratios < 1.0)), len(ratios), float(np.max(ratios)))
    ok = {k: b > n / 2 and worst <= WORSE_LIMIT for k, (b, n, worst) in per_law.items()}
    return {
        "claim": "(c) along fast paths with J(t) varying, the adaptive laws follow the "
        "reference model better than law (6) with fixed gains (from the same K(0): each law "
        f"better on most joints x paths and nowhere more than {WORSE_LIMIT:g}x worse)",
        "holds": all(ok.values()),
        "evidence": "better / joints x paths, worst RMS e ratio to fixed (6): "
        + "; ".join(
            f"{k} {b}/{n}, {w:.2f}x{'' if ok[k] else ' (fails)'}"
            for k, (b, n, w) in per_law.items()
        ),
    }, per_law


def _claim_c2(done, runs) -> tuple[dict[str, Any], list[str], dict]:
    """(c') the best decentralised adaptive law within 25 % of computed torque's tool path
    (the engine's metric: the simulated tool against the reference path), judged with the
    prefilter every law gets; beside it the split of the tool error seen by the encoders into
    the reference model's lag floor and the model-following error."""
    line = runs["painting line"]
    ct = _tool(line["computed torque"])
    rows, decomp = [], {}
    for label, _, _ in LAWS3:
        pre = done.get(("prefilter", label))
        decomp[label] = {"tool": _tool(line[label]), "plain": tool_decomposition(line[label])}
        if pre is not None:
            decomp[label] |= {"tool_prefilter": _tool(pre), "prefilter": tool_decomposition(pre)}
        d = decomp[label]
        cells = [f"{d['tool']:.2f}"] + [f"{d['plain'].get(k, float('nan')):.2f}" for k in SPLIT]
        if pre is not None:
            cells += [f"{d['tool_prefilter']:.2f}"] + [f"{d['prefilter'][k]:.2f}" for k in SPLIT]
        else:
            cells += ["-"] * 4
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    best_plain = min(ADAPTIVE, key=lambda k: decomp[k]["tool"])
    best_pre = min(ADAPTIVE, key=lambda k: decomp[k]["tool_prefilter"])
    v_plain, v_pre = decomp[best_plain]["tool"], decomp[best_pre]["tool_prefilter"]
    return (
        {
            "claim": "(c') a decentralised adaptive law tracks the path as well as the "
            "centralised computed torque with the nominal model (tool-path RMS within 25 %, "
            "every law with the prefilter that makes model (7) follow r)",
            "holds": bool(v_pre <= 1.25 * ct),
            "evidence": f"painting line, tool-path RMS: computed torque {ct:.2f} mm; the best "
            f"adaptive law with the prefilter, {best_pre}, {v_pre:.2f} mm; without it "
            f"{best_plain} {v_plain:.2f} mm, where the reference model's lag alone is "
            f"{decomp[best_plain]['plain']['lag']:.2f} mm (table below). The decentralised "
            f"Seraji baseline: {decomp.get('Seraji 1989', {}).get('tool', float('nan')):.2f} mm",
        },
        rows,
        decomp,
    )


#: the parts of the tool error `tool_decomposition` gives, in the table's order
SPLIT = ("total", "lag", "following")


def _brief(r: RunResult) -> str:
    m = r.metrics
    flag = " (tracking lost or diverged)" if _bad(r) else ""
    return (
        f"RMS r - psi {_f3([m['joints'][j]['rms_error_lsb'] for j in JOINTS])} LSB, "
        f"tool {m['tool_path_rms_mm']:.1f} mm{flag}"
    )


def _claims_d(done, decomp) -> list[dict[str, Any]]:
    """(d): each plant its own laws, each law at the period it was made for."""
    hyd4, ele4, sec4 = done["d", "hyd4"], done["d", "ele4"], done["d", "sec4"]
    best = min(ADAPTIVE, key=lambda k: decomp[k]["tool_prefilter"])
    best_v = decomp[best]["tool_prefilter"]
    ele4_v = _tool(ele4)
    return [
        {
            "claim": "(d1) a model-(4) law does worse on the hydraulic arm than the section-4 "
            "law made for it",
            "holds": bool(_tool(hyd4) > _tool(sec4)),
            "evidence": f"hydraulic painting_line: (ii) at 50 ms {_brief(sec4)}; (21) at 1 ms, "
            f"its own defaults, {_brief(hyd4)}. (21) treats u as a torque (model (4)); the "
            "valve current sets a velocity (model (5))",
        },
        {
            "claim": "(d2) a section-4 law does worse on the electric arm than the model-(4) "
            "laws made for it (with the prefilter, so that the reference model's lag is not "
            "counted against them)",
            "holds": bool(ele4_v > best_v),
            "evidence": f"electric_painting_line, tool-path RMS: (ii) at 50 ms, its own "
            f"defaults, {ele4_v:.1f} mm; the best model-(4) law with the prefilter, {best}, "
            f"{best_v:.2f} mm. Law (24) treats u as a velocity command (model (5)); on the "
            "current-driven arm u is a torque, held for 50 ms",
        },
    ]


# --- the tables ----------------------------------------------------------------------------


def _results_table(runs) -> list[str]:
    rows = []
    for cond, by_law in runs.items():
        for label, _, _ in LAWS3:
            r = by_law[label]
            e = model_error(r)
            erms = sig.rms(e[r.t > 1.0]) if e is not None else np.full(3, np.nan)
            m = r.metrics
            rows.append(
                f"| {cond} | {label} | {_f3(erms)} | "
                f"{_f3([m['joints'][j]['rms_error_lsb'] for j in JOINTS])} | "
                f"{m['tool_path_rms_mm']:.2f} | "
                f"{_f3([m['joints'][j]['saturation_fraction'] * 100 for j in JOINTS], '.1f')} | "
                f"{'lost/diverged' if _bad(r) else 'ok'} |"
            )
    return rows


def _adaptation_table(runs) -> tuple[list[str], dict]:
    rows, blob = [], {}
    for cond, by_law in runs.items():
        for label in ADAPTIVE:
            ad = adaptation(by_law[label], PATHS3[cond])
            kp, kv = ad.end_ratio()
            blob[cond, label] = ad
            rows.append(
                f"| {cond} | {label} | {_f3(kp, '.2f')} | {_f3(kv, '.2f')} | "
                f"{_f3(ad.max_kp_ratio(), '.2f')} | {_f3(ad.pe, '.2g')} |"
            )
    return rows, blob


def _judge3(done: Mapping[Any, Any], mismatch: float):
    """Section 3's claims judged on the runs `done` (as `_unbatch` gives them): (claims,
    runs by path and law, (b)'s grid, (c)'s per-law figures, (c')'s rows and split)."""
    conds = [k[1] for k in done if k[0] == "c"]
    runs = {c: {lab: done["c", c, lab] for lab, _, _ in LAWS3} for c in dict.fromkeys(conds)}
    claims = [_claim_a1(done, mismatch), _claim_a2(done)]
    claim_b, grid = _claim_b(done)
    claim_c, per_law = _claim_c(runs)
    claim_c2, decomp_rows, decomp = _claim_c2(done, runs)
    claims += [claim_b, claim_c, claim_c2, *_claims_d(done, decomp)]
    return claims, runs, grid, per_law, decomp_rows, decomp


def printed_table(claims, printed) -> list[str]:
    """Each claim's verdict with the rules as printed beside the testbed's default."""

    def word(c) -> str:
        return "holds" if c["holds"] else "does not hold"

    lines = [
        "| claim | the rules as printed (`anti_windup = off`) | saturation-aware (`freeze`, "
        "the default) | moved |",
        "|---|---|---|---|",
    ]
    for c, p in zip(claims, printed, strict=True):
        label = c["claim"].split(")")[0] + ")"
        moved = "**moved**" if c["holds"] != p["holds"] else "no"
        lines.append(f"| {label} | {word(p)} | {word(c)} | {moved} |")
    return lines


def _lines3(claims, tables: Mapping[str, list[str]], mismatch: float, printed=None) -> list[str]:
    """The report's section 3."""
    as_printed = (
        [
            "### The claims with the rules as printed",
            "",
            "The paper's update rules take no account of the drive's limit (its proofs assume "
            "none); the testbed's default freezes the update while the drive saturates. "
            "Every claim judged both ways (the runs of laws without an update rule are the "
            "same runs):",
            "",
            *printed_table(claims, printed),
            "",
            "With the rules as printed: "
            + "; ".join(f"{p['claim'].split(')')[0]}): {p['evidence']}" for p in printed)
            + ".",
            "",
        ]
        if printed is not None
        else []
    )
    return [
        "## Section 3: model-reference laws on the d-c motor arm",
        "",
        "Plant: `models/electric_arm` (PUMA 560 joints 1-3, d-c motors in current mode, "
        "model README), laws at the physics rate (1 ms); encoders on the motor shafts, 10 bit "
        "(1 LSB = 6.1 mrad of the motor, 0.06-0.11 mrad of the joint). e = y - psi is the "
        "model-following error (y: reference model (7), a = 0.0025 s^2, b = 0.1 s); r - psi "
        "includes the lag of (7) behind r. Values after the first second; joints waist / "
        f"shoulder / elbow. Every adaptive law, and fixed (6), starts from K(0) = {mismatch:g} "
        "K* (K* = J phi_0 at `home`, the laws' defaults); `(6) fixed at K*` is the fixed law "
        "at the ideal gains. Adaptation is saturation-aware (`anti_windup = freeze`, the "
        "default). Gravity and Coulomb friction are in the plant, not in model (4).",
        "",
        "### Claims",
        "",
        *claim_lines(claims),
        "",
        *as_printed,
        "### Results",
        "",
        "| path | law | RMS e = y - psi (LSB) | RMS r - psi (LSB) | tool path RMS (mm) | "
        "saturated (%) | run |",
        "|---|---|---|---|---|---|---|",
        *tables["results"],
        "",
        "### Adaptation: K against K*(t) = J(t) phi_0",
        "",
        "K/K* at the end of the run (J(t) = M_ii(q)/G^2 from MuJoCo's mass matrix along the "
        "run, the payload as held), the largest K_p/K_p*, and the excitation level: the "
        "smallest eigenvalue of int w w^T dt over 1 s windows of w = K* omega, omega = "
        "[psi - r, psi'] (command^2 s; the least excited window). Plots: "
        "`section3_gains_*.png`.",
        "",
        "| path | law | K_p/K_p* (end) | K_v/K_v* (end) | max K_p/K_p* | excitation |",
        "|---|---|---|---|---|---|",
        *tables["adaptation"],
        "",
        "### (b): the gain grid",
        "",
        "Joints on which (12)-(13) at q0 has a larger RMS e than (16)+(19) at c in the second "
        "after the grip (of 3).",
        "",
        *tables["grid"],
        "",
        "### (c'), (d2): where the tool-path error comes from (painting line)",
        "",
        "Tool path RMS (mm): the engine's metric (the simulated tool against the reference "
        "path), then, from the encoder readings after 1 s, FK(psi) - FK(r) = lag floor "
        "FK(y) - FK(r) (model (7) behind r) + model following FK(psi) - FK(y) (vectors: the "
        "parts need not add up); then the same with the prefilter r_m = r + b r' + a r'' "
        "(`prefilter = true`).",
        "",
        "| law | tool path | FK(psi) - FK(r) | lag floor | following | tool path, prefilter | "
        "FK(psi) - FK(r), prefilter | lag, prefilter | following, prefilter |",
        "|---|---|---|---|---|---|---|---|---|",
        *tables["decomposition"],
        "",
    ]


#: `reproduce --tuned`: every adaptive law tuned under the same budget (Optuna TPE, seed 0)
#: for RMS e on these scenarios, from the same K(0); the other section-3 paths held out
TUNE_TRAIN = ("electric_waist_swing", "electric_welding_circle")
TUNE_HELDOUT = ("electric_painting_line", "electric_payload_pickup", "electric_payload_drop")
TUNE_BUDGET = {"trials": 32, "batch": 16}
TUNE_BUDGET_QUICK = {"trials": 8, "batch": 8}


def _tune3(
    out: Path, label: str, quick: bool, mismatch: float, workers, echo,
    folder: str, heldout: Sequence[str], objective: str, extra: Callable[[str], dict],
):  # fmt: skip
    """One of section 3's laws tuned under the report's budget on TUNE_TRAIN, from K(0) =
    mismatch K*, with the --set keys extra(law) (its study in out/<folder>/<law>, made anew)."""
    import shutil

    from rimp_arm.studies import tune as T

    law = next(law for lab, law, _ in LAWS3 if lab == label)
    where = out / folder / law
    shutil.rmtree(where, ignore_errors=True)  # this report's own study, made anew
    start = {f"controller.{k}": v for k, v in start_gains(law, mismatch).items()}
    over = {"scenario.duration": 4.0} if quick else {}
    return T.tune(
        law,
        TUNE_TRAIN,
        heldout,
        objective,
        T.declared_space(law),
        where,
        **(TUNE_BUDGET_QUICK if quick else TUNE_BUDGET),
        overrides={**start, **extra(law), **over},
        workers=workers or 0,
        echo=echo,
    )


def _tune_law(out: Path, label: str, quick: bool, mismatch: float, workers: int | None, echo):
    """One adaptive law tuned for RMS e (its study in out/tune/<law>)."""
    return _tune3(
        out, label, quick, mismatch, workers, echo, "tune", TUNE_HELDOUT, "rms_e", lambda _: {}
    )


def _kept_tunings(tune, group, labels, out, quick, mismatch, workers, echo, store) -> dict:
    """{label: TuneResult} of `tune(out, label, quick, mismatch, workers, echo)` for each
    label in order, each kept in `store` (when given) as it finishes; one kept there is not
    tuned again."""
    what = {label: (tune, label, quick, mismatch) for label in labels}  # its identity
    kept = store.load(group, what) if store is not None else {}
    done = {}
    for label in labels:
        res = kept.get(label)
        if res is None:
            res = tune(out, label, quick, mismatch, workers, echo)
            if store is not None:
                store.put(group, label, what[label], res)
        done[label] = res
    return done


def tuned_laws(
    out: Path,
    quick: bool,
    mismatch: float,
    workers: int | None,
    echo=print,
    store: JobStore | None = None,
) -> tuple[list[str], dict[str, Any]]:
    """Tune each adaptive law's declared parameters under one budget (`rimp_arm.studies.
    tune`); the report's side-by-side table of default and tuned RMS e (LSB). Each law's
    result goes into `store` when given; one kept there is not tuned again."""
    from rimp_arm.studies import tune as T

    budget = TUNE_BUDGET_QUICK if quick else TUNE_BUDGET
    args = (out, quick, mismatch, workers, echo, store)
    tuned = _kept_tunings(_tune_law, "section 3 tuning", ADAPTIVE, *args)
    rows, blob = [], {}
    for label, res in tuned.items():
        blob[label] = {"best": res.best, "table": res.table, "trials": res.ntrials}

        def fmt(v: float) -> str:
            return "lost/diverged" if v >= T.PENALTY["minimize"] else f"{v:.1f}"

        cells = [
            f"{fmt(res.table[s]['default'])} -> {fmt(res.table[s]['tuned'])}"
            for s in (*TUNE_TRAIN, *TUNE_HELDOUT)
        ]
        rows.append(f"| {label} | {T._fmt(res.best)} | " + " | ".join(cells) + " |")
        echo(f"  tuned {label}: {T._fmt(res.best)}")
    head = " | ".join(
        f"{s} ({'train' if s in TUNE_TRAIN else 'held out'})" for s in (*TUNE_TRAIN, *TUNE_HELDOUT)
    )
    lines = [
        "### Default and tuned gains (`--tuned`)",
        "",
        f"Every adaptive law tuned under the same budget ({budget['trials']} trials, "
        f"{budget['batch']} per batch, Optuna TPE, seed 0) over its declared parameters "
        f"(`Param.tune`) for the mean RMS e = y - psi (LSB), from K(0) = {mismatch:g} K*, "
        "on the training scenarios (the first trial is the default, one value for every "
        "joint); RMS e default -> tuned on each scenario. Studies: `tune/<law>/study.db`.",
        "",
        f"| law | tuned | {head} |",
        "|---|---|" + "---|" * (len(TUNE_TRAIN) + len(TUNE_HELDOUT)),
        *rows,
        "",
    ]
    return lines, blob


#: (c') at equal tuning effort: every law (c') compares, the baselines included, tuned under
#: the same budget for the tool-path RMS on TUNE_TRAIN, judged on the held-out painting line
C2_HELDOUT = "electric_painting_line"
C2_BASELINES = ("computed torque", "Slotine-Li", "Seraji 1989", "PD + gravity")


def _tune_c2(out: Path, label: str, quick: bool, mismatch: float, workers: int | None, echo):
    """One of (c')'s laws tuned for the tool path (the adaptive ones with the prefilter, as
    (c') judges them; its study in out/tune_c2/<law>)."""

    def prefilter(law: str) -> dict[str, Any]:
        return {"controller.prefilter": True} if "prefilter" in REGISTRY[law].params else {}

    return _tune3(
        out, label, quick, mismatch, workers, echo, "tune_c2", (C2_HELDOUT,), "tool_mm", prefilter
    )


def judge_c2_tuned(tool: Mapping[str, float]) -> dict[str, Any]:
    """(c') on the held-out path with every law at its tuned gains: the best adaptive law
    within 25 % of computed torque's tool-path RMS (mm; a lost run is infinitely bad)."""
    ct = tool["computed torque"]
    best = min(ADAPTIVE, key=lambda k: tool[k])
    return {
        "claim": "(c') at equal tuning effort: the best decentralised adaptive law, tuned as "
        "computed torque is, tracks the held-out path within 25 % of it",
        "holds": bool(tool[best] <= 1.25 * ct),
        "evidence": f"{C2_HELDOUT}, tool-path RMS at the tuned gains: computed torque "
        f"{ct:.2f} mm; best adaptive {best} {tool[best]:.2f} mm; "
        + "; ".join(f"{k} {tool[k]:.2f} mm" for k in C2_BASELINES[1:] if k in tool),
    }


def tuned_c2(
    out: Path,
    quick: bool,
    mismatch: float,
    workers: int | None,
    echo=print,
    store: JobStore | None = None,
) -> tuple[list[str], dict[str, Any]]:
    """Every law of (c') tuned for the tool path under one budget, the baselines included
    (issue 28: compare laws only at equal tuning effort); (c') judged again on the held-out
    painting line. The report's lines and the results."""
    from rimp_arm.studies import tune as T

    budget = TUNE_BUDGET_QUICK if quick else TUNE_BUDGET
    labels = [*ADAPTIVE, *(b for b in C2_BASELINES if any(lab == b for lab, _, _ in LAWS3))]
    args = (out, quick, mismatch, workers, echo, store)
    tuned = _kept_tunings(_tune_c2, "section 3 tuning (c')", labels, *args)
    rows, blob, tool = [], {}, {}
    for label, res in tuned.items():
        blob[label] = {"best": res.best, "table": res.table, "trials": res.ntrials}
        v = res.table[C2_HELDOUT]["tuned"]
        tool[label] = float("inf") if v >= T.PENALTY["minimize"] else v

        def fmt(x: float) -> str:
            return "lost/diverged" if x >= T.PENALTY["minimize"] else f"{x:.2f}"

        cells = [
            f"{fmt(res.table[s]['default'])} -> {fmt(res.table[s]['tuned'])}"
            for s in (*TUNE_TRAIN, C2_HELDOUT)
        ]
        rows.append(f"| {label} | {T._fmt(res.best)} | " + " | ".join(cells) + " |")
        echo(f"  tuned for (c') {label}: {T._fmt(res.best)}")
    claim = judge_c2_tuned(tool)
    head = " | ".join(f"{s} (train)" for s in TUNE_TRAIN) + f" | {C2_HELDOUT} (held out)"
    lines = [
        "### (c') at equal tuning effort (`--tuned`)",
        "",
        f"Every law (c') compares, the centralised and decentralised baselines included, tuned "
        f"under the same budget ({budget['trials']} trials, {budget['batch']} per batch, "
        "Optuna TPE, seed 0) over its declared parameters for the tool-path RMS (mm) on the "
        "training paths; the model-reference laws with the prefilter, from K(0) = "
        f"{mismatch:g} K*. Tool-path RMS default -> tuned:",
        "",
        f"| law | tuned | {head} |",
        "|---|---|" + "---|" * (len(TUNE_TRAIN) + 1),
        *rows,
        "",
        f"**{claim['claim']}: {'holds' if claim['holds'] else 'does not hold'}.** "
        f"{claim['evidence']}.",
        "",
    ]
    return lines, {"laws": blob, "claim": claim}


def section3(
    quick: bool = False,
    echo: Callable[[str], None] = print,
    workers: int | None = 0,
    mismatch: float = MISMATCH,
    tuned_out: Path | None = None,
    store: JobStore | None = None,
    progress: bool | None = False,
) -> dict[str, Any]:
    """Run the section-3 experiments (here with workers = 0, else on a Dask LocalCluster)
    and judge them; returns {lines (report markdown), claims, results, plot_runs}. Each
    finished run goes into `store` when given (`cluster.run_jobs`), and so do the tunings."""
    jobs = _jobs(quick, mismatch)
    echo(f"  section 3: {len(jobs)} runs")
    raw = run_jobs(jobs, workers, store, "section 3", progress)
    done = _unbatch(raw)
    claims, runs, grid, per_law, decomp_rows, decomp = _judge3(done, mismatch)
    # the same claims with the adaptation rules as printed (the runs of laws without one
    # are the same runs)
    printed = printed_jobs(jobs)
    echo(f"  section 3, the rules as printed (anti_windup = {AS_PRINTED}): {len(printed)} runs")
    raw_printed = run_jobs(printed, workers, store, "section 3 as printed", progress)
    claims_printed = _judge3(_unbatch({**raw, **raw_printed}), mismatch)[0]
    adapt_rows, adapt = _adaptation_table(runs)
    tables = {
        "results": _results_table(runs),
        "adaptation": adapt_rows,
        "grid": grid,
        "decomposition": decomp_rows,
    }
    results = {
        "mismatch": mismatch,
        "c": {cond: {lab: r.metrics for lab, r in by.items()} for cond, by in runs.items()},
        "c_per_law": per_law,
        "decomposition": decomp,
        "d": {
            "hydraulic_mrac_spr": done["d", "hyd4"].metrics,
            "electric_sampled_proportional": done["d", "ele4"].metrics,
        },
    }
    results["claims_as_printed"] = claims_printed
    lines = _lines3(claims, tables, mismatch, claims_printed)
    if tuned_out is not None:
        tuned_lines, results["tuned"] = tuned_laws(tuned_out, quick, mismatch, workers, echo, store)
        c2_lines, results["tuned_c2"] = tuned_c2(tuned_out, quick, mismatch, workers, echo, store)
        lines += tuned_lines + c2_lines
    return {
        "lines": lines,
        "claims": claims,
        "results": results,
        "plot_runs": {"a": {n: done["a2", n] for n in H_PAIRS}, "pick": runs["pick-up 4 kg"]},
        "adaptation": adapt,
    }


def _save_png(fig, path: Path) -> None:
    """A temporary file, then renamed: an interrupt never leaves half a PNG."""
    from rimp_arm.files import write_atomic

    write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def plots3(out: Path, s3: Mapping[str, Any]) -> list[str]:
    """e = y - psi of the section-3 runs, and K(t) against K*(t) per law and joint (PNG)."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    sets = {"section3_pickup": s3["plot_runs"]["pick"], "section3_waist_spr": s3["plot_runs"]["a"]}
    for name, by_law in sets.items():
        fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True, layout="constrained")
        for label, r in by_law.items():
            e = model_error(r)
            if e is None:
                continue
            for j, joint in enumerate(JOINTS):
                axes[j].plot(r.t, e[:, j], lw=0.8, label=label)
                axes[j].set_ylabel(f"{joint} e = y - psi (LSB)")
        axes[2].set_xlabel("time (s)")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize=8)
        fig.suptitle(f"{name}: model-following error")
        _save_png(fig, out / f"{name}.png")
        plt.close(fig)
        files.append(f"{name}.png")
    conds = dict.fromkeys(c for c, _ in s3["adaptation"])
    for cond in conds:
        name = "section3_gains_" + cond.split()[0].replace("-", "")
        fig, axes = plt.subplots(3, 2, figsize=(12, 9), sharex=True, layout="constrained")
        for label in ADAPTIVE:
            ad = s3["adaptation"][cond, label]
            t = np.arange(1, ad.kp.shape[0] + 1) * 1e-3
            for j, joint in enumerate(JOINTS):
                axes[j, 0].plot(t, ad.kp[:, j], lw=0.8, label=label)
                axes[j, 1].plot(t, ad.kv[:, j], lw=0.8, label=label)
                axes[j, 0].set_ylabel(f"{joint} K_p (1/rad)")
                axes[j, 1].set_ylabel(f"{joint} K_v (s/rad)")
        ad = s3["adaptation"][cond, ADAPTIVE[0]]
        for j in range(3):
            axes[j, 0].plot(t, ad.kp_star[:, j], "k--", lw=1.2, label="K*(t) = J(t) phi_0")
            axes[j, 1].plot(t, ad.kv_star[:, j], "k--", lw=1.2)
            # log scale above a tenth of K* (gains may cross 0: linear there)
            axes[j, 0].set_yscale("symlog", linthresh=0.1 * float(ad.kp_star[:, j].min()))
            axes[j, 1].set_yscale("symlog", linthresh=0.1 * float(ad.kv_star[:, j].min()))
        for ax in axes[-1]:
            ax.set_xlabel("time (s)")
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8)
        fig.suptitle(f"{cond}: gains K(t) against K*(t)")
        _save_png(fig, out / f"{name}.png")
        plt.close(fig)
        files.append(f"{name}.png")
    return files
