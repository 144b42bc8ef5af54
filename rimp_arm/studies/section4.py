"""Section 4 as data: the laws compared, the conditions they run in, one run of a law, and
the judges of the paper's claims (each a function of the metrics: {claim, holds, evidence}).
`reproduce` runs and writes the section; `tuned4` runs it again with tuned gains."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rimp_arm.engine.runner import RunResult, load_for_run, run_scenario
from rimp_arm.model import JOINTS

#: (label, controller, parameters): the laws compared, both sign forms of (23) and (26)
LAWS: list[tuple[str, str, dict[str, Any]]] = [
    ("classical P", "classical_p", {}),
    ("fixed-gain (24)", "fixed_p", {}),
    ("(i) (22)+(23)", "sampled_velocity_profile", {}),
    ("(i) literal sign", "sampled_velocity_profile", {"literal_sign": True}),
    ("(ii) (24)+(23)", "sampled_proportional", {}),
    ("(ii) literal sign", "sampled_proportional", {"literal_sign": True}),
    ("(iii) (25)+(26)", "sampled_table", {}),
    ("(iii) literal sign", "sampled_table", {"literal_sign": True}),
]
#: condition -> bundled scenario
CONDITIONS: dict[str, str] = {
    "nominal": "painting_line",
    "pressure -20%": "pressure_drop",
    "payload change": "payload_drop",
    "payload pickup": "payload_pickup",
    "combined": "combined_fault",
}
VERY_RARELY = 0.95  # "very rarely exceeded one bit": at least 95% of instants within 1 LSB


def quick_overrides(quick: bool) -> dict[str, Any]:
    """What `--quick` sets in every section-4 run: 8 s, past the last event (7 s)."""
    return {"scenario.duration": 8.0} if quick else {}


def _run(
    scenario: str,
    controller: str,
    params: Mapping[str, Any],
    quick: bool,
    extra: Mapping[str, Any] | None = None,
) -> RunResult:
    overrides: dict[str, Any] = {f"controller.{k}": v for k, v in params.items()}
    overrides.update(extra or {})
    overrides.update(quick_overrides(quick))
    return run_scenario(load_for_run(scenario, overrides, controller))


def _worst(m: Mapping[str, Any], key: str, fn=min) -> float:
    return fn(m["joints"][j][key] for j in JOINTS)


def _fmt3(m: Mapping[str, Any], key: str, scale: float = 1.0, f: str = ".1f") -> str:
    return " / ".join(format(m["joints"][j][key] * scale, f) for j in JOINTS)


def _w(results, cond: str, law: str) -> float:
    return _worst(results[cond][law], "within_1lsb_after_settle")


def _mx(results, cond: str, law: str) -> float:
    return _worst(results[cond][law], "max_abs_error_lsb_after_settle", max)


def _claim_pressure(results) -> dict:
    # the paper states the pressure-drop result for cases (i) and (ii)
    adaptive = ["(i) (22)+(23)", "(ii) (24)+(23)"]
    ev = [
        f"{law}: {100 * _w(results, 'pressure -20%', law):.1f}% (worst joint), max |e| "
        f"{_mx(results, 'pressure -20%', law):.2f} LSB"
        for law in adaptive
    ]
    return {
        "claim": "With the oil pressure suddenly decreased by 20%, the errors at sampling "
        "times very rarely exceed one encoder bit (cases (i) and (ii)); taken as >= 95% "
        "of sampling instants within 1 LSB on every joint",
        "holds": all(_w(results, "pressure -20%", law) >= VERY_RARELY for law in adaptive),
        "evidence": "; ".join(ev),
    }


def _claim_ii_as_i(results) -> dict:
    diffs = {c: _w(results, c, "(ii) (24)+(23)") - _w(results, c, "(i) (22)+(23)") for c in results}
    return {
        "claim": "(ii) does as well as (i); taken as (ii) within 2 points of (i) or better, in "
        "every condition",
        "holds": all(d >= -0.02 for d in diffs.values()),
        "evidence": "; ".join(f"{c}: (ii) - (i) = {100 * d:+.1f} points" for c, d in diffs.items()),
    }


def _claim_iii(results) -> dict:
    law = "(iii) (25)+(26)"
    iii = {
        c: f"{100 * _w(results, c, law):.1f}% (worst joint; "
        + " / ".join(
            f"{100 * results[c][law]['joints'][j]['within_1lsb_after_settle']:.1f}" for j in JOINTS
        )
        + ")"
        for c in results
    }
    return {
        "claim": "(iii) is also very satisfactory although its update is slow; taken as >= 95% "
        "within 1 LSB on every joint in every condition",
        "holds": all(_w(results, c, law) >= VERY_RARELY for c in results),
        "evidence": "; ".join(f"{c}: {v}" for c, v in iii.items()),
    }


def _claim_fixed(results) -> dict:
    fixed = {law: _w(results, "pressure -20%", law) for law in ("classical P", "fixed-gain (24)")}
    return {
        "claim": "(design notes) a fixed-gain controller tuned for nominal conditions does not "
        "keep the errors within one bit after the pressure drop",
        "holds": all(v < VERY_RARELY for v in fixed.values()),
        "evidence": "; ".join(f"{law}: {100 * v:.1f}%" for law, v in fixed.items()),
    }


SIGN_PAIRS = (
    ("(i) literal sign", "(i) (22)+(23)"),
    ("(ii) literal sign", "(ii) (24)+(23)"),
    ("(iii) literal sign", "(iii) (25)+(26)"),
)


def _claim_sign(results) -> dict:
    signs = [
        f"{da.split()[0]} nominal: direction-aware {100 * _w(results, 'nominal', da):.1f}% / "
        f"literal {100 * _w(results, 'nominal', lit):.1f}%, max |e| "
        f"{_mx(results, 'nominal', da):.2f} / {_mx(results, 'nominal', lit):.2f} LSB"
        for lit, da in SIGN_PAIRS
    ]
    return {
        "claim": "(testbed) on reversing motion the printed sign of (23)/(26) adapts the wrong "
        "way for negative moves; the direction-aware form does better",
        "holds": all(
            _w(results, c, da) >= _w(results, c, lit) for c in results for lit, da in SIGN_PAIRS
        ),
        "evidence": "; ".join(signs),
    }


def evaluate_claims(results: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> list[dict]:
    """The paper's section-4 claims against the metrics: [{claim, holds, evidence}]."""
    judges = (_claim_pressure, _claim_ii_as_i, _claim_iii, _claim_fixed, _claim_sign)
    return [judge(results) for judge in judges]
