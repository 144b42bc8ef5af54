"""A claim as data: what it says, about which law and scenario, the statistic and its
threshold, the family of held-out conditions and the negative control; read from TOML
(`parse_claims`) and checked against the engine before any run.

The paper's section-4 claims are statements about families of runs: "several simulations",
"the parameters of the model were significantly changed during simulations (e.g. oil
pressure was suddenly decreased by 20%)", and the errors at sampling times "very rarely
exceeded one bit error" (Malinowski, section 4, case (i), eqs. (22)-(23); case (ii),
eqs. (23)-(24)). A declaration makes each of those words a key: the family of conditions
(`[claim.family]`), the statistic and its threshold (`statistic`, `at_least`/`at_most`),
and "very rarely" as a declared share of the family (`family_share`, default 0.9).

A claims file holds one or more `[[claim]]` tables::

    [[claim]]
    name = "fixed gain keeps 1 LSB after the drop"
    law = "fixed_p"                 # a registered controller (`rimp-arm list`)
    scenario = "pressure_drop"      # bundled name, or a .toml path (relative: to this file)
    statistic = "within_1lsb"       # a per-joint metric of the engine, every joint judged
    window = "after_settle"         # (the default) | run | before_event | after_event
    event = 0                       # the event of the before/after windows
    at_least = 0.99                 # or at_most = x: the threshold
    conditions = 16                 # held-out conditions drawn from [claim.family]
    family_share = 0.9              # the share of conditions that must pass ("very rarely")
    seed = 0                        # of the draws and the bootstrap (recorded)
    overrides = { "scenario.duration" = 8.0 }   # --set keys fixed in every run
    quote = "..."                   # the paper's words; source = "section 4 (i), eq. (23)"
    kind = "paper"                  # paper (a claim of the paper) | observation (ours)
    [claim.family]                  # --set key = [lo, hi], drawn uniformly
    "plant.payload_mass" = [0.0, 40.0]
    "events.0.scale" = [0.75, 0.85]
    [claim.control]                 # the negative control: the claim must FAIL under it
    law = "classical_p"             # the law replaced, and/or --set keys
    [claim.sensitivity]             # each value: the claim judged again with that one choice
    "plant.encoder_bits" = [11, 13] # a --set key (not one of the family's)
    "scenario.timestep" = [5e-4, 2.5e-4]
    at_least = [0.90, 0.99]         # the threshold, window, family_share
    window = ["run"]
    gain_factor = [0.5, 2.0]        # the law's plant-following gains x factor

A sensitivity variant is a claim of its own (name "NAME [choice = value]", its control
left out), judged and kept like one, and reported beside its claim: which declared choice
moves the verdict.

Every refusal is a ScenarioError naming the file, the claim, the key and what is allowed.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from rimp_arm.errors import ScenarioError

#: the windows a statistic is judged over: every sampling instant, those after
#: [metrics].settle, or the [metrics].window seconds before / after an event
WINDOWS = ("run", "after_settle", "before_event", "after_event")
#: the engine's per-joint metrics (`engine.results.JOINT_METRICS`) a claim may judge, and
#: the windows the engine computes each over (`_after_settle` metrics; the event windows'
#: `_window_stats`). Nothing else: the judge invents no metric the engine does not compute.
STATISTIC_WINDOWS: dict[str, tuple[str, ...]] = {
    "within_1lsb": WINDOWS,
    "max_abs_error_lsb": WINDOWS,
    "rms_error_lsb": ("run", "before_event", "after_event"),
    "rms_error_rad": ("run",),
    "rms_error_continuous_lsb": ("run",),
    "rms_current": ("run",),
    "saturation_fraction": ("run",),
    "rms_model_error_lsb": ("run",),
}
#: the metrics the judge can also compute itself, over any window (a declared span
#: [t0, t1] s too), from the per-instant series a run keeps (`judge.series`), with the
#: engine's own expressions (`judge.per_joint`)
SERIES_METRICS = (
    "within_1lsb", "max_abs_error_lsb", "rms_error_lsb", "rms_error_rad", "rms_model_error_lsb",
)  # fmt: skip
#: figures of a whole run (one value, not per joint) a claim may judge: the engine's
#: tool-path RMS (the simulated tool against the reference path, mm)
RUN_METRICS = ("tool_path_rms_mm",)
#: metrics a claim relative to another run may judge (a ratio of shares is not declared:
#: "twice as often within 1 LSB" is no claim of the paper)
RATIO_METRICS = (
    "max_abs_error_lsb", "rms_error_lsb", "rms_error_rad", "rms_model_error_lsb",
    "rms_current", "tool_path_rms_mm",
)  # fmt: skip
#: the error figures (lower is better) among them: in a comparison, a run that diverged or
#: lost tracking is infinitely worse than one that ran
ERROR_METRICS = tuple(m for m in RATIO_METRICS if m != "rms_current")
#: how the joints decide: the joint least favourable to the claim, the claim on most
#: joints (more than half: the value of the joint at rank n // 2 from the favourable end),
#: on any joint (the most favourable: "not on every joint" is "at_most on any"), or one
#: joint by name
JOINT_RULES = ("worst", "most", "any")
#: the engine's own names of the after-settle figures, read as (statistic, window)
ENGINE_ALIASES = {
    "within_1lsb_after_settle": ("within_1lsb", "after_settle"),
    "max_abs_error_lsb_after_settle": ("max_abs_error_lsb", "after_settle"),
}
#: the keys of a [[claim]] table
CLAIM_KEYS = (
    "name", "law", "scenario", "statistic", "window", "event", "at_least", "at_most",
    "conditions", "family_share", "seed", "overrides", "family", "control", "quote", "source",
    "kind", "sensitivity", "joints", "relative_to", "start_gains", "nominal",
)  # fmt: skip
#: the keys of [claim.relative_to] beside --set keys
RELATIVE_KEYS = ("law", "window", "event")
#: the choices a [claim.sensitivity] table may vary beside --set keys: the claim's own keys
#: (the threshold, the window, the share) and `gain_factor`, a factor on the law's gains
#: that follow the plant (`Param.tune_scale`: K_p of (24), (22), K_p0 of (25), K of the
#: classical P), as the tuner scales them
SENSITIVITY_CLAIM_KEYS = (
    "at_least", "at_most", "window", "family_share", "gain_factor", "start_gains",
)  # fmt: skip
#: the most variants a claim may declare (each is judged as a claim of its own)
MAX_VARIANTS = 64
KINDS = ("paper", "observation")
#: how many held-out conditions when `conditions` is not given (issue 28: at least 32)
DEFAULT_CONDITIONS = 32
DEFAULT_FAMILY_SHARE = 0.9
#: the most held-out conditions a claim may draw (each is checked before any run, about
#: 1 ms per condition)
MAX_CONDITIONS = 10_000
#: keys the judge sets itself, or that have a key of their own in a claim
_NOT_SET = {
    "controller.name": "the law is the claim's `law` (the control's: [claim.control].law)",
    "scenario.nsim": "the judge runs one simulation per condition",
}
#: drawn keys that must lie on the physics grid (rounded to it, as sweeps do)
_TIME_KEY = re.compile(r"^events\.\d+\.t$")


def _num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))


def _shown(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


@dataclass(frozen=True)
class Threshold:
    """The claim's threshold on its statistic: `at_least` (the statistic must be >= value)
    or `at_most` (<= value), in the statistic's own unit (a share in [0, 1], LSB, rad)."""

    op: Literal["at_least", "at_most"]
    value: float


Window = str | tuple[float, float]


@dataclass(frozen=True)
class Statistic:
    """A per-joint metric of the engine over a window, judged on every joint: `joints`
    says which decides ("worst": the joint least favourable to the claim, the smallest
    value for `at_least`, the largest for `at_most`; "most": the claim on more than half
    the joints; or a joint's name). A window (t0, t1) is the sampling instants
    t0 < t_k <= t1 (s), computed by the judge from the run's series. A metric of
    RUN_METRICS is one value for the run (the joints do not enter)."""

    metric: str  # a key of STATISTIC_WINDOWS or RUN_METRICS
    window: Window = "run"  # one of WINDOWS, or (t0, t1) in s
    event: int = 0  # the event of before_event / after_event (its index in the file)
    joints: str = "worst"  # JOINT_RULES or a joint's name

    @property
    def from_series(self) -> bool:
        """Whether the judge computes it from the run's per-instant series (a window the
        engine does not compute this metric over)."""
        return self.metric not in RUN_METRICS and self.window not in STATISTIC_WINDOWS.get(
            self.metric, ()
        )

    def engine_key(self) -> str:
        """Where the engine's metrics dict holds it, e.g. joints.<joint>.within_1lsb or
        events.0.after.within_1lsb (one value per joint); for a statistic the judge
        computes from the series, what it is computed from."""
        if self.metric in RUN_METRICS:
            return self.metric
        if self.from_series:
            what = "r - psi" if self.metric != "rms_model_error_lsb" else "y - psi"
            return f"the judge's, from {what} at the sampling instants"
        if self.window == "run":
            return f"joints.<joint>.{self.metric}"
        if self.window == "after_settle":
            return f"joints.<joint>.{self.metric}_after_settle"
        when = str(self.window).removesuffix("_event")
        return f"events.{self.event}.{when}.{self.metric}"

    def describe(self) -> str:
        if isinstance(self.window, tuple):
            where = f"the sampling instants {self.window[0]:g} < t <= {self.window[1]:g} s"
        else:
            where = {
                "run": "every sampling instant of the run",
                "after_settle": "the sampling instants after [metrics].settle",
                "before_event": f"the [metrics].window s before event {self.event}",
                "after_event": f"the [metrics].window s after event {self.event}",
            }[self.window]
        if self.metric in RUN_METRICS:
            where = "the run (every physics step)"
        return f"{self.metric} over {where} (`{self.engine_key()}`)"

    def window_json(self) -> Any:
        return list(self.window) if isinstance(self.window, tuple) else self.window


@dataclass(frozen=True)
class Factor:
    """A --set key of the family drawn uniformly in [lo, hi] (integers in lo..hi for an
    integer key such as plant.encoder_bits); note says how the bounds were read."""

    key: str
    lo: float
    hi: float
    integer: bool = False
    note: str = ""


@dataclass(frozen=True)
class Family:
    """The held-out conditions: `conditions` draws of the factors from one numpy PCG64
    stream seeded with `seed`, key by key in the order declared (so the first n of the
    draws are the same whatever n: `--quick` judges a subset of the full family)."""

    factors: tuple[Factor, ...] = ()
    conditions: int = DEFAULT_CONDITIONS
    seed: int = 0
    #: the family's scenarios (paths), cycled: condition i runs scenarios[i % k] (each
    #: path the same share, whatever n); () = the claim's scenario only
    scenarios: tuple[str, ...] = ()

    def scenario_of(self, i: int, nominal: str) -> str:
        """The scenario condition i runs."""
        return self.scenarios[i % len(self.scenarios)] if self.scenarios else nominal

    def draw(self, n: int | None = None, timestep: float | None = None) -> dict[str, list]:
        """{key: n values}: the first n of the `conditions` draws; drawn event times are
        rounded to `timestep` (s), the physics grid. Without factors: {} (the family is n
        runs of the nominal condition, all alike: runs are deterministic)."""
        n = self.conditions if n is None else n
        rng = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(1)[0])
        out: dict[str, list] = {}
        for f in self.factors:
            if f.integer:
                vals: list = [
                    int(x) for x in rng.integers(int(f.lo), int(f.hi) + 1, self.conditions)
                ]
            else:
                vals = [float(x) for x in rng.uniform(f.lo, f.hi, self.conditions)]
                if timestep and _TIME_KEY.match(f.key):
                    vals = [round(round(v / timestep) * timestep, 9) for v in vals]
            out[f.key] = vals[:n]
        return out


@dataclass(frozen=True)
class Control:
    """The negative control: the claim judged again with the law replaced (`law`) and/or
    --set keys changed (`overrides`); the judge must find the claim FAILS under it."""

    law: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    #: the comparison reversed: the claim's law and its reference exchange places (a claim
    #: that law A beats law B must not also find that B beats A)
    swap: bool = False


@dataclass(frozen=True)
class Reference:
    """What a relative claim compares with, at the same condition: the run with `law`
    (None: the claim's) and the claim's --set keys, less the controller parameters that
    law lacks, then `overrides`; its statistic over `window` (None: the claim's). The
    claim's statistic is then the ratio, joint by joint, of the claim's run's to this
    one's."""

    law: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    window: Window | None = None
    event: int = 0

    def statistic(self, stat: Statistic) -> Statistic:
        """The reference's statistic: the claim's, over the reference's window."""
        if self.window is None:
            return stat
        return Statistic(stat.metric, self.window, self.event, stat.joints)

    def same_run(self) -> bool:
        """Whether the reference is the claim's own run (another window of it)."""
        return self.law is None and not self.overrides

    def to_json(self) -> dict[str, Any]:
        w = list(self.window) if isinstance(self.window, tuple) else self.window
        return {"law": self.law, "overrides": dict(self.overrides), "window": w} | (
            {"event": self.event} if str(w).endswith("_event") else {}
        )


@dataclass(frozen=True)
class Claim:
    """One declared claim (see the module's docstring for the file layout). scenario is
    what the runs load: a bundled name, or the path of the file resolved against the
    claims file's folder."""

    name: str
    law: str
    scenario: str
    statistic: Statistic
    threshold: Threshold
    family: Family
    overrides: Mapping[str, Any] = field(default_factory=dict)
    control: Control | None = None
    family_share: float = DEFAULT_FAMILY_SHARE
    quote: str = ""
    source: str = ""
    kind: str = "observation"
    file: str = ""
    index: int = 0
    notes: tuple[str, ...] = ()
    #: a sensitivity variant: the claim it varies, and (choice, value) as declared
    variant_of: str = ""
    variant: tuple[str, str] = ()
    #: the reference of a relative claim (the statistic is the ratio to it), or None
    relative_to: Reference | None = None
    #: K(0) = start_gains x K* for a model-reference law (its own and the reference's and
    #: the control's runs, each law its own K*; `ModelReferenceLaw.start_values`), or None
    start_gains: float | None = None
    #: the nominal condition's values of drawn keys (within their bounds), where the
    #: scenario's own value lies outside the family (a band of sizings); {} = the scenario's
    nominal: Mapping[str, Any] = field(default_factory=dict)

    @property
    def seed(self) -> int:
        return self.family.seed

    def declaration(self) -> dict[str, Any]:
        """The claim as JSON data (what its cached result is keyed by, with the scenario
        file's text and the versions: `key`)."""
        return (
            {
                "name": self.name,
                "law": self.law,
                "scenario": self.scenario,
                "statistic": {
                    "metric": self.statistic.metric,
                    "window": self.statistic.window_json(),
                }
                | (
                    {"event": self.statistic.event}
                    if str(self.statistic.window).endswith("event")
                    else {}
                )
                | ({"joints": self.statistic.joints} if self.statistic.joints != "worst" else {}),
                "threshold": {self.threshold.op: self.threshold.value},
                "conditions": self.family.conditions,
                "family_share": self.family_share,
                "seed": self.family.seed,
                "family": {
                    f.key: [f.lo, f.hi] + (["integer"] if f.integer else [])
                    for f in self.family.factors
                },
                "overrides": dict(self.overrides),
                "control": None
                if self.control is None
                else {"law": self.control.law, "overrides": dict(self.control.overrides)}
                | ({"swap": True} if self.control.swap else {}),
                "quote": self.quote,
                "source": self.source,
                "kind": self.kind,
            }
            | (
                {"variant_of": self.variant_of, "variant": list(self.variant)}
                if self.variant_of
                else {}
            )
            | ({"relative_to": self.relative_to.to_json()} if self.relative_to else {})
            | ({"start_gains": self.start_gains} if self.start_gains is not None else {})
            | ({"scenarios": list(self.family.scenarios)} if self.family.scenarios else {})
            | ({"nominal": dict(self.nominal)} if self.nominal else {})
        )

    def runs_of(self, law: str, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The --set keys of a run of `law` for this claim: K(0) (`start_gains`), then the
        claim's overrides less the controller parameters `law` lacks, then `extra`."""
        return run_overrides(self.overrides, self.start_gains, law, extra or {})

    def scenario_texts(self) -> list[str]:
        """The text of every scenario file the claim runs (the nominal one, the family's)."""
        from rimp_arm.config.scenario import read_text, resolve

        names = dict.fromkeys([self.scenario, *self.family.scenarios])
        return [read_text(resolve(n)) for n in names]

    def key(self, quick: bool) -> str:
        """A hash of everything the claim's result depends on: the declaration, the
        scenario file's text, --quick, the versions of rimp-arm, MuJoCo, numpy and arch (the
        bootstrap), the judge's layout."""
        import arch
        import mujoco

        from rimp_arm._version import __version__
        from rimp_arm.config.scenario import read_text, resolve

        blob = {
            "layout": RESULT_LAYOUT,
            "claim": self.declaration(),
            "scenario_text": read_text(resolve(self.scenario))
            if not self.family.scenarios
            else self.scenario_texts(),
            "quick": quick,
            "versions": [__version__, mujoco.__version__, np.__version__, arch.__version__],
        }
        files = self.law_files()
        if files:  # a law named by its file: its content (only then, so other keys stay)
            blob["law_files"] = files
        text = json.dumps(blob, sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def law_files(self) -> dict[str, str]:
        """sha256 of the file of every law of the claim named by its file (a law of the
        user's own, a learned law): a kept result is stale when the file changed."""
        from rimp_arm.config.laws import is_file_law, law_digest

        laws = [self.law]
        laws += [self.control.law] if self.control is not None else []
        laws += [self.relative_to.law] if self.relative_to is not None else []
        return {n: law_digest(n) for n in sorted({x for x in laws if is_file_law(x)})}

    def slug(self) -> str:
        return re.sub(r"[^A-Za-z0-9]+", "-", self.name).strip("-").lower()[:48] or "claim"


#: bump when a result's layout changes: kept results of an older layout are judged again
RESULT_LAYOUT = 2  # 2: a control not rejected leaves FAILS; comparisons


# --------------------------------------------------------------------------- parsing


def _flat(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables as dotted keys: `plant.payload_mass = 1` written unquoted is the
    table {plant: {payload_mass: 1}}; both spellings give "plant.payload_mass"."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


class _Where:
    """The location a message names: the file and the claim."""

    def __init__(self, path: Path, index: int, name: str | None = None) -> None:
        self.path, self.index, self.name = path, index, name

    def __str__(self) -> str:
        who = f"[[claim]] {self.index + 1}" + (f" ({self.name!r})" if self.name else "")
        return f"{self.path}: {who}"

    def error(self, key: str, allowed: str, value: Any = None, got: bool = True) -> ScenarioError:
        tail = f", got {_shown(value)}" if got else ""
        return ScenarioError(f"{self}: {key}: must be {allowed}{tail}")


def bundled_claims() -> dict[str, Path]:
    """The bundled claims files (`scenarios/claims/`), by name."""
    from rimp_arm.config.scenario import SCENARIOS_DIR

    return {p.stem: p for p in sorted((SCENARIOS_DIR / "claims").glob("*.toml"))}


def resolve_claims(name_or_path: str | Path) -> Path:
    """A claims file: a path, or the name of a bundled one (`rimp-arm judge section4`)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    found = bundled_claims().get(str(name_or_path))
    if found is None:
        raise ScenarioError(
            f"{name_or_path}: no such claims file, and no bundled claims of that name; "
            f"bundled: {', '.join(bundled_claims()) or '(none)'}"
        )
    return found


def read_claims_file(path: str | Path) -> list[dict[str, Any]]:
    """The [[claim]] tables of a claims file (TOML), unchecked; ScenarioError for a file
    that is missing, not UTF-8, not TOML, or without [[claim]] tables."""
    p = Path(path)
    if p.is_dir():
        raise ScenarioError(f"{p}: is a directory; give a claims file (.toml)")
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such claims file") from None
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read: {exc.strerror}") from None
    if len(data) > 10_000_000:
        raise ScenarioError(f"{p}: {len(data)} bytes; a claims file is at most 10 MB")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p}: not UTF-8 text (byte {exc.start}); save it as UTF-8") from None
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    for key in raw:
        if key != "claim":
            raise ScenarioError(
                f"{p}: {key}: unknown key; allowed: [[claim]] tables (one per claim)"
            )
    claims = raw.get("claim")
    if not isinstance(claims, list) or not claims or not all(isinstance(c, dict) for c in claims):
        raise ScenarioError(
            f"{p}: no claims; allowed: one or more [[claim]] tables (name, law, scenario, "
            "statistic, at_least or at_most, conditions, [claim.family])"
        )
    return claims


def parse_claims(path: str | Path) -> list[Claim]:
    """Read and check every claim of a claims file, against the engine too (the law is
    registered, the scenario loads with the overrides, the family's keys may differ
    between the simulations of a run and both bounds load): the claims, or the first
    ScenarioError (naming the file, the claim and the key)."""
    p = Path(path)
    claims = []
    for i, raw in enumerate(read_claims_file(p)):
        claim = parse_claim(raw, p, i)
        claims += [claim, *sensitivity_variants(raw, claim, p, i)]
    seen: dict[str, int] = {}
    for c in claims:
        if c.variant_of:
            continue
        if c.name in seen:
            raise ScenarioError(
                f"{p}: [[claim]] {c.index + 1}: name: {c.name!r} is also the name of "
                f"[[claim]] {seen[c.name] + 1}; allowed: a name of its own"
            )
        seen[c.name] = c.index
    return claims


def parse_claim(raw: Mapping[str, Any], path: Path, index: int) -> Claim:
    """One [[claim]] table checked (see `parse_claims`)."""
    where = _Where(path, index)
    for key in raw:
        if key not in CLAIM_KEYS:
            raise ScenarioError(f"{where}: {key}: unknown key; allowed: {', '.join(CLAIM_KEYS)}")
    name = raw.get("name")
    if not isinstance(name, str) or not name.strip():
        raise where.error("name", "a non-empty string", name, got="name" in raw)
    where.name = name
    law = _law(raw, where)
    scenario = _scenario(raw, where, path)
    statistic = _statistic(raw, where, law)
    threshold = _threshold(raw, where, statistic)
    start = _start_gains(raw, where)
    conditions = raw.get("conditions", DEFAULT_CONDITIONS)
    if (
        isinstance(conditions, bool)
        or not isinstance(conditions, int)
        or not 1 <= conditions <= MAX_CONDITIONS
    ):
        raise where.error(
            "conditions", f"an integer in 1..{MAX_CONDITIONS} (held-out conditions)", conditions
        )
    share = raw.get("family_share", DEFAULT_FAMILY_SHARE)
    if not _num(share) or not 0.0 < share < 1.0:
        raise where.error(
            "family_share",
            "a share in (0, 1): the least share of the family's conditions the claim must "
            "pass (a share of 1 can never be shown: the interval of a share of n of n "
            "conditions lies below 1)",
            share,
        )
    family_raw = raw.get("family", {})
    if not isinstance(family_raw, dict):
        raise where.error("[claim.family]", 'a table of "--set key" = [lo, hi]', family_raw)
    family_raw = _flat(family_raw)
    seed = _seed(raw, family_raw, where)
    paths = _family_scenarios(family_raw.pop("scenario", None), where, path)
    texts = {}
    for key in ("quote", "source"):
        texts[key] = raw.get(key, "")
        if not isinstance(texts[key], str):
            raise where.error(key, "a string", texts[key])
    kind = raw.get("kind", "observation")
    if kind not in KINDS:
        raise where.error(
            "kind", '"paper" (a claim of the paper) or "observation" (of the testbed)', kind
        )
    notes: list[str] = []
    overrides = _overrides(raw.get("overrides", {}), "overrides", where, notes)
    own = start_overrides(law, start) | overrides
    base = _load(scenario, own, law, where, "overrides")
    factors = []
    for scn in dict.fromkeys([scenario, *paths]):  # every path takes every factor
        b = base if scn == scenario else _load(scn, own, law, where, "[claim.family].scenario")
        factors = _factors(family_raw, scn, own, law, b, where, notes if scn == scenario else [])
        _check_window(statistic, b, where)
    family = Family(tuple(factors), conditions, seed, paths)
    nominal = _nominal(raw.get("nominal"), family, where)
    runs = _Runs(scenario, family, overrides, start, where)
    reference = _reference(raw.get("relative_to"), where, runs, law, statistic, notes)
    control = _control(raw.get("control"), where, runs, law, family, notes, reference)
    runs.check(law, {}, "[claim.family]")
    _check_start(
        start,
        [law]
        + ([reference.law] if reference and reference.law else [])
        + ([control.law] if control and control.law else []),
        where,
    )
    return Claim(
        name=name,
        law=law,
        scenario=scenario,
        statistic=statistic,
        threshold=threshold,
        family=family,
        overrides=overrides,
        control=control,
        family_share=float(share),
        quote=texts["quote"],
        source=texts["source"],
        kind=kind,
        file=str(path),
        index=index,
        notes=tuple(notes),
        relative_to=reference,
        start_gains=start,
        nominal=nominal,
    )


def sensitivity_variants(
    raw: Mapping[str, Any], claim: Claim, path: Path, index: int
) -> list[Claim]:
    """The claim's [claim.sensitivity] variants, each parsed (and so checked) as a claim of
    its own: the declaration with one choice changed, its control left out."""
    table = raw.get("sensitivity")
    if table is None:
        return []
    where = _Where(path, index, claim.name)
    if not isinstance(table, dict) or not table:
        raise where.error(
            "[claim.sensitivity]", "a table of choice = [values] (a --set key, or one of "
            + ", ".join(SENSITIVITY_CLAIM_KEYS) + ")", table,
        )  # fmt: skip
    table = _flat(table)
    family = {f.key for f in claim.family.factors}
    out: list[Claim] = []
    for choice, values in table.items():
        label = f"[claim.sensitivity].{choice}"
        if not isinstance(values, list) or not values:
            raise where.error(label, "a non-empty list of the values to judge the claim at", values)
        if choice in family:
            raise where.error(
                label, "a key the family does not draw (the family varies it already)", choice
            )
        if "." not in choice and choice not in SENSITIVITY_CLAIM_KEYS:
            raise where.error(
                label, "a --set key (section.key) or one of " + ", ".join(SENSITIVITY_CLAIM_KEYS),
                choice, got=False,
            )  # fmt: skip
        for value in values:
            variant = {k: v for k, v in raw.items() if k not in ("sensitivity", "control")}
            variant["name"] = f"{claim.name} [{choice} = {_shown(value)}]"
            overrides = dict(_flat(raw.get("overrides", {})) if isinstance(
                raw.get("overrides", {}), dict) else {})  # fmt: skip
            if choice == "gain_factor":
                if not _num(value) or not 0.0 < value <= 100.0:
                    raise where.error(label, "factors in (0, 100] on the law's gains", value)
                overrides |= _scaled_gains(claim, value, where, label)
            elif choice in ("at_least", "at_most"):
                variant.pop("at_least", None)
                variant.pop("at_most", None)
                variant[choice] = value
            elif "." in choice:
                overrides[choice] = value
            else:
                variant[choice] = value
                if choice == "window" and not str(value).endswith("_event"):
                    variant.pop("event", None)  # an event window's event, not this one's
            variant["overrides"] = overrides
            try:
                v = parse_claim(variant, path, index)
            except ScenarioError as exc:
                raise ScenarioError(f"{where}: {label} = {_shown(value)}: {exc}") from None
            out.append(
                _replace(v, variant_of=claim.name, variant=(choice, _shown(value)), control=None)
            )
    if len(out) > MAX_VARIANTS:
        raise where.error("[claim.sensitivity]", f"at most {MAX_VARIANTS} values in all", len(out))
    return out


def _replace(claim: Claim, **changes: Any) -> Claim:
    import dataclasses

    return dataclasses.replace(claim, **changes)


def _scaled_gains(claim: Claim, factor: float, where: _Where, label: str) -> dict[str, Any]:
    """`controller.<gain>` overrides: the law's plant-following gains (`Param.tune_scale`),
    as a run of the claim's scenario resolves them, times factor."""
    from rimp_arm.config.laws import resolve_law
    from rimp_arm.studies.tune import defaults

    gains = [k for k, p in resolve_law(claim.law).params.items() if p.tune_scale]
    if not gains:
        raise where.error(
            label, f"a law with gains that follow the plant ({claim.law} has none)", claim.law
        )
    base = defaults(claim.scenario, claim.law, claim.overrides)
    return {f"controller.{k}": [factor * x for x in base[k]] for k in gains}


def _law(raw: Mapping[str, Any], where: _Where, key: str = "law") -> str:
    from rimp_arm.config.laws import is_file_law, resolve_law
    from rimp_arm.controllers import REGISTRY

    law = raw.get(key)
    if isinstance(law, str) and is_file_law(law) and law not in REGISTRY:
        prefix = "learned:" if law.startswith("learned:") else ""
        rest = law.removeprefix(prefix)
        p = Path(rest.split(":")[0])
        here = where.path.parent
        if p.suffix in (".py", ".json") and not p.is_absolute() and (here / p).exists():
            law = prefix + str(here / rest)  # relative to the claims file, as scenarios
        resolve_law(law, f"{where}: {key}")
        return law
    if not isinstance(law, str) or law not in REGISTRY:
        raise where.error(
            key,
            "a registered controller (`rimp-arm list`): "
            + ", ".join(REGISTRY)
            + ', or a law of your own: "PATH.py" or "PATH.py:ClassName"',
            law,
            got=key in raw,
        )
    return law


def _scenario(raw: Mapping[str, Any], where: _Where, path: Path) -> str:
    from rimp_arm.config.scenario import bundled, resolve

    scn = raw.get("scenario")
    if not isinstance(scn, str) or not scn:
        raise where.error(
            "scenario", "a bundled scenario name or a .toml path", scn, got="scenario" in raw
        )
    if scn not in bundled():
        p = Path(scn)
        if not p.is_absolute() and (path.parent / p).exists():
            scn = str(path.parent / p)  # relative to the claims file, as a user reads it
    try:
        resolve(scn)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: scenario: {exc}") from None
    return scn


def _statistic(raw: Mapping[str, Any], where: _Where, law: str) -> Statistic:
    metric = raw.get("statistic")
    names = [*STATISTIC_WINDOWS, *ENGINE_ALIASES, *RUN_METRICS]
    if metric not in names:
        raise where.error(
            "statistic",
            "a per-joint metric of the engine, or a figure of the run: " + ", ".join(names),
            metric,
            got="statistic" in raw,
        )
    window = raw.get("window")
    if metric in ENGINE_ALIASES:
        metric, implied = ENGINE_ALIASES[metric]
        if window not in (None, implied):
            raise where.error(
                "window",
                f'"{implied}" or left out (statistic {raw["statistic"]} is that window)',
                window,
            )
        window = implied
    if window is None:  # after settle where the engine has it: claims are not about the start
        window = "after_settle" if "after_settle" in _windows(metric) else "run"
    window, event = _window(window, raw.get("event"), "event" in raw, metric, where, "")
    _check_metric_law(metric, law, where, "statistic")
    joints = raw.get("joints", "worst")
    from rimp_arm.model import JOINTS

    if joints not in (*JOINT_RULES, *JOINTS) or (metric in RUN_METRICS and joints != "worst"):
        allowed = (
            '"worst" or left out (a figure of the run has no joints)'
            if metric in RUN_METRICS
            else '"worst" (the joint least favourable to the claim), "most" (more than half '
            'the joints), "any" (at least one joint) or a joint\'s name: ' + ", ".join(JOINTS)
        )
        raise where.error("joints", allowed, joints)
    return Statistic(metric, window, event, joints)


def _windows(metric: str) -> tuple[str, ...]:
    """The named windows a metric may be judged over."""
    if metric in RUN_METRICS:
        return ("run",)
    return WINDOWS if metric in SERIES_METRICS else STATISTIC_WINDOWS[metric]


def _window(
    window: Any, event: Any, has_event: bool, metric: str, where: _Where, label: str
) -> tuple[Window, int]:
    """A window as declared: a named one the metric allows, or [t0, t1] in s (instants
    t0 < t <= t1) for a metric of the per-instant series; and its event."""
    key = f"{label}.window" if label else "window"
    if isinstance(window, list):
        if metric not in SERIES_METRICS:
            raise where.error(
                key,
                f"a named window for {metric} ([t0, t1] needs a metric of the sampling "
                "instants: " + ", ".join(SERIES_METRICS) + ")",
                window,
            )
        if not (len(window) == 2 and all(_num(t) for t in window) and 0 <= window[0] < window[1]):
            raise where.error(key, "[t0, t1] in s with 0 <= t0 < t1", window)
        window = (float(window[0]), float(window[1]))
    elif window not in _windows(metric):
        span = " | [t0, t1] (s)" if metric in SERIES_METRICS else ""
        raise where.error(
            key,
            " | ".join(f'"{w}"' for w in _windows(metric))
            + span
            + f" (the windows {metric} is computed over)",
            window,
        )
    ekey = f"{label}.event" if label else "event"
    if has_event and not str(window).endswith("_event"):
        raise where.error(ekey, 'left out unless window = "before_event" or "after_event"', event)
    event = 0 if event is None else event
    if isinstance(event, bool) or not isinstance(event, int) or event < 0:
        raise where.error(
            ekey, "the index of an [[events]] table of the scenario (0 = the first)", event
        )
    return window, event


def _check_metric_law(metric: str, law: str, where: _Where, key: str) -> None:
    if metric == "rms_model_error_lsb":
        from rimp_arm.config.laws import resolve_law
        from rimp_arm.controllers.mrac import ModelReferenceLaw

        if not issubclass(resolve_law(law), ModelReferenceLaw):
            raise where.error(
                key,
                "a metric the law has (rms_model_error_lsb is a model-reference law's, "
                f"y - psi of its model (7); {law} has none)",
                metric,
            )


def run_overrides(
    overrides: Mapping[str, Any], start: float | None, law: str, extra: Mapping[str, Any]
) -> dict[str, Any]:
    """The --set keys of a run of `law` for a claim: K(0) (`start_overrides`), then the
    claim's overrides less the controller parameters `law` lacks, then `extra` (the
    reference's or the control's own); one rule for the judge and the checks before it."""
    return start_overrides(law, start) | control_overrides(overrides, dict(extra), law)


def start_overrides(law: str, factor: float | None) -> dict[str, Any]:
    """`controller.` keys starting a model-reference law at K(0) = factor x K*
    (`ModelReferenceLaw.start_values`); {} for another law, or without a factor."""
    if factor is None:
        return {}
    from rimp_arm.config.laws import resolve_law
    from rimp_arm.controllers.mrac import ModelReferenceLaw

    cls = resolve_law(law)
    if not issubclass(cls, ModelReferenceLaw):
        return {}
    return {f"controller.{k}": v for k, v in cls.start_values(factor).items()}


def _start_gains(raw: Mapping[str, Any], where: _Where) -> float | None:
    if "start_gains" not in raw:
        return None
    v = raw["start_gains"]
    if not _num(v) or not 0.0 < v <= 10.0:
        raise where.error(
            "start_gains", "a factor in (0, 10]: K(0) = factor x K* of a model-reference law", v
        )
    return float(v)


def _check_start(start: float | None, laws: list[str], where: _Where) -> None:
    """start_gains needs a model-reference law among the claim's (its own, its
    reference's, its control's): the others have no K* and keep their gains."""
    from rimp_arm.config.laws import resolve_law
    from rimp_arm.controllers.mrac import ModelReferenceLaw

    if start is not None and not any(issubclass(resolve_law(x), ModelReferenceLaw) for x in laws):
        raise where.error(
            "start_gains",
            f"left out: {', '.join(dict.fromkeys(laws))} is not a model-reference law "
            "(it has no K*)",
            start,
        )


def _nominal(value: Any, family: Family, where: _Where) -> dict[str, Any]:
    """`nominal`: the nominal condition's values of keys the family draws, each within
    its bounds (so the nominal condition is one of the family's)."""
    if value is None:
        return {}
    if not isinstance(value, dict) or not value:
        raise where.error("nominal", 'a table of "drawn key" = value', value)
    bounds = {f.key: f for f in family.factors}
    out = {}
    for key, v in _flat(value).items():
        f = bounds.get(key)
        if f is None:
            raise where.error(
                f"nominal.{key}",
                "a key the family draws (" + (", ".join(bounds) or "none") + "); fix others "
                "in overrides",
                key,
                got=False,
            )
        if not _num(v) or not f.lo <= v <= f.hi or (f.integer and not isinstance(v, int)):
            raise where.error(f"nominal.{key}", f"a value in [{f.lo:g}, {f.hi:g}]", v)
        out[key] = v
    return out


def _family_scenarios(value: Any, where: _Where, path: Path) -> tuple[str, ...]:
    """[claim.family].scenario: the paths the family's conditions cycle through."""
    if value is None:
        return ()
    if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
        raise where.error(
            "[claim.family].scenario",
            "a list of scenarios (bundled names or .toml paths) the conditions cycle through",
            value,
        )
    return tuple(_scenario({"scenario": v}, where, path) for v in value)


def _threshold(raw: Mapping[str, Any], where: _Where, stat: Statistic) -> Threshold:
    given = [k for k in ("at_least", "at_most") if k in raw]
    if len(given) != 1:
        raise ScenarioError(
            f"{where}: at_least / at_most: give exactly one (the threshold: at_least = x "
            f"for a statistic that must reach x, at_most = x for one that must stay below); "
            f"got {' and '.join(given) or 'neither'}"
        )
    op = given[0]
    v = raw[op]
    share = stat.metric in ("within_1lsb", "saturation_fraction")
    if not _num(v) or (share and not 0.0 <= v <= 1.0) or (not share and v < 0):
        allowed = "a share in [0, 1]" if share else "a number >= 0 (the statistic's unit)"
        raise where.error(op, f"{allowed} for {stat.metric}", v)
    return Threshold(op, float(v))  # type: ignore[arg-type]


def _seed(raw: Mapping[str, Any], family: dict[str, Any], where: _Where) -> int:
    if "seed" in raw and "seed" in family:
        raise ScenarioError(
            f"{where}: seed: given twice (in [[claim]] and in [claim.family]); allowed: once"
        )
    seed = family.pop("seed", raw.get("seed", 0))
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise where.error("seed", "an integer >= 0 (the draws' and the bootstrap's seed)", seed)
    return seed


def _empty_payload_kg() -> float:
    from rimp_arm.plants.base import PayloadLimits

    return float(PayloadLimits.min_kg)


def _fixed_value(key: str, value: Any, label: str, notes: list[str]) -> Any:
    """A fixed value as the engine takes it: a payload of 0 kg is the empty gripper, which
    the engine models as 0.001 kg (MuJoCo needs a mass)."""
    if key == "plant.payload_mass" and _num(value) and value == 0:
        empty = _empty_payload_kg()
        notes.append(
            f"{label} {key} = 0 kg read as {empty:g} kg, the empty gripper (MuJoCo needs a mass)"
        )
        return empty
    return value


def _overrides(table: Any, label: str, where: _Where, notes: list[str]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise where.error(
            label, 'a table of "--set key" = value (e.g. { "scenario.duration" = 8.0 })', table
        )
    out = {}
    for key, value in _flat(table).items():
        if key in _NOT_SET:
            raise ScenarioError(f"{where}: {label}: {key}: cannot be set here; {_NOT_SET[key]}")
        out[key] = _fixed_value(key, value, label, notes)
    return out


def _load(scenario: str, overrides: Mapping[str, Any], law: str, where: _Where, label: str):
    from rimp_arm.engine.loading import load_for_run

    try:
        return load_for_run(scenario, {**overrides, "scenario.nsim": 1}, law)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {label}: {exc}") from None


def _factors(family, scenario, overrides, law, base, where, notes) -> list[Factor]:
    """The family's keys checked: a key that may differ between the simulations of one
    run (`engine.loading.load_batch` takes exactly these), not fixed too, bounds [lo, hi]
    with lo < hi that both load; integer keys drawn as integers."""
    from rimp_arm.engine.loading import per_sim_keys
    from rimp_arm.plants import get_plant

    model_keys = [f"plant.{k}" for k in get_plant(base["scenario"]["model"]).model_params]
    allowed = per_sim_keys(base) + model_keys
    out = []
    for key, bounds in family.items():
        label = f'[claim.family]."{key}"'
        if key in _NOT_SET:
            raise ScenarioError(f"{where}: {label}: cannot be drawn; {_NOT_SET[key]}")
        if key not in allowed:
            raise ScenarioError(
                f"{where}: {label}: not a key that may differ between the simulations of a "
                f"run of {base.name} with {law}; allowed: {', '.join(allowed)}"
            )
        if key in overrides:
            raise ScenarioError(
                f"{where}: {label}: also in overrides; allowed: fix it or draw it, not both"
            )
        if not (isinstance(bounds, list) and len(bounds) == 2 and all(_num(b) for b in bounds)):
            raise where.error(
                label, "[lo, hi], two finite numbers (drawn uniformly between)", bounds
            )
        lo, hi = bounds
        if not lo < hi:
            raise where.error(label, "[lo, hi] with lo < hi", bounds)
        note = ""
        if key == "plant.payload_mass" and lo == 0:
            lo = _empty_payload_kg()
            note = (
                f"a lower bound of 0 kg is read as {lo:g} kg, the empty gripper (MuJoCo "
                "needs a mass)"
            )
            notes.append(f"{label}: {note}")
            if not lo < hi:
                raise where.error(
                    label, f"[lo, hi] with hi > {lo:g} kg (the empty gripper)", bounds
                )
        integer = _is_integer_key(scenario, overrides, law, key, lo, hi)
        if integer and not all(isinstance(b, int) for b in bounds):
            raise where.error(label, f"[lo, hi], two integers ({key} takes integers)", bounds)
        for b in (lo, hi):
            try:
                from rimp_arm.engine.loading import load_for_run

                load_for_run(scenario, {**overrides, key: int(b) if integer else b}, law)
            except ScenarioError as exc:
                raise ScenarioError(f"{where}: {label}: the bound {b!r}: {exc}") from None
        out.append(Factor(key, float(lo), float(hi), integer, note))
    return out


def _is_integer_key(scenario, overrides, law, key: str, lo: float, hi: float) -> bool:
    """Whether `key` takes integers only: its value halfway between the bounds is refused
    as a float and taken as an integer."""
    from rimp_arm.engine.loading import load_for_run

    mid = (lo + hi) / 2
    try:
        load_for_run(scenario, {**overrides, key: float(mid)}, law)
        return False
    except ScenarioError:
        pass
    try:
        load_for_run(scenario, {**overrides, key: int(round(mid))}, law)
        return True
    except ScenarioError:
        return False


class _Runs:
    """The runs a claim will make, checked before any: a law's --set keys (K(0), the
    claim's, the side's own) on the nominal scenario and the family's draws on each of
    its paths."""

    def __init__(self, scenario, family: Family, overrides, start, where: _Where) -> None:
        self.scenario, self.family, self.overrides = scenario, family, overrides
        self.start, self.where = start, where

    def over(self, law: str, extra: Mapping[str, Any]) -> dict[str, Any]:
        return run_overrides(self.overrides, self.start, law, extra)

    def check(self, law: str, extra: Mapping[str, Any], label: str) -> None:
        over = self.over(law, extra)
        _load(self.scenario, over, law, self.where, label)
        for scn in dict.fromkeys(self.family.scenarios or (self.scenario,)):
            _check_draws(scn, over, law, self.family, self.where, label, self.scenario)

    def check_window(
        self, stat: Statistic, law: str, extra: Mapping[str, Any], label: str = ""
    ) -> None:
        for scn in dict.fromkeys([self.scenario, *self.family.scenarios]):
            base = _load(scn, self.over(law, extra), law, self.where, label or "window")
            _check_window(stat, base, self.where, label)


def _reference(
    raw, where: _Where, runs: _Runs, law: str, stat: Statistic, notes
) -> Reference | None:
    if raw is None:
        return None
    label = "[claim.relative_to]"
    if not isinstance(raw, dict) or not raw:
        raise where.error(
            label, 'a table: law = "NAME", window = ... and/or "--set key" = value', raw
        )
    if stat.metric not in RATIO_METRICS:
        raise where.error(
            "statistic",
            "for a claim relative to another run, one of " + ", ".join(RATIO_METRICS)
            + " (the ratio of the two runs' figures is judged)",
            stat.metric,
        )  # fmt: skip
    table = _flat(raw)
    ref_law = _law(table, where, "law") if "law" in table else None
    window: Window | None = None
    event = 0
    if "window" in table:
        window, event = _window(
            table["window"], table.get("event"), "event" in table, stat.metric, where, label
        )
    elif "event" in table:
        raise where.error(f"{label}.event", "left out unless the reference has its own window")
    over = _overrides(
        {k: v for k, v in table.items() if k not in RELATIVE_KEYS}, label, where, notes
    )
    for key in over:
        if key in family_keys(runs.family):
            raise ScenarioError(
                f"{where}: {label}.{key}: drawn by the family; allowed: a key the family does "
                "not draw (the reference runs at the same conditions)"
            )
    if ref_law in (None, law) and not over and window in (None, stat.window):
        raise where.error(
            label, "a law, a window or a --set key that differs from the claim's", raw
        )
    ref = Reference(ref_law, over, window, event)
    other = ref_law or law
    _check_metric_law(stat.metric, other, where, f"{label}.law")
    if not ref.same_run():
        runs.check(other, over, label)
        dropped = sorted(set(runs.overrides) - set(control_overrides(runs.overrides, {}, other)))
        if dropped:
            notes.append(
                f"the reference's law {other} has no {', '.join(dropped)}: left out of its runs"
            )
    runs.check_window(ref.statistic(stat), other, over, label)
    return ref


def _control(raw, where: _Where, runs: _Runs, law, family, notes, reference) -> Control | None:
    if raw is None:
        return None
    if not isinstance(raw, dict) or not raw:
        raise where.error(
            "[claim.control]", 'a table: law = "NAME", "--set key" = value, or swap = true', raw
        )
    table = dict(raw)
    if "swap" in table:
        if table["swap"] is not True or len(table) > 1:
            raise where.error("[claim.control].swap", "true, alone (the comparison reversed)", raw)
        if reference is None:
            raise where.error(
                "[claim.control].swap",
                "left out unless the claim is relative to another run ([claim.relative_to])",
                True,
            )
        return Control(swap=True)
    ctrl_law = _law(table, where, "law") if "law" in table else None
    table.pop("law", None)
    over = _overrides(table, "[claim.control]", where, notes)
    for key in over:
        if key in family_keys(family):
            raise ScenarioError(
                f"{where}: [claim.control].{key}: drawn by the family; allowed: a key the "
                "family does not draw (the control is judged on the same conditions)"
            )
    if ctrl_law is None and not over:
        raise where.error("[claim.control]", "a law or a --set key that changes the claim", raw)
    merged = control_overrides(runs.overrides, over, ctrl_law or law)
    dropped = sorted(set(runs.overrides) - set(merged))
    if dropped:
        notes.append(
            f"the control's law {ctrl_law} has no {', '.join(dropped)}: left out of its runs "
            "(as `--controller` drops parameters the new law does not have)"
        )
    runs.check(ctrl_law or law, over, "[claim.control]")
    return Control(ctrl_law, over)


#: [controller] keys of every law (not parameters of one): kept for any law
_EVERY_LAW = ("period",)


def control_overrides(
    overrides: Mapping[str, Any], control: Mapping[str, Any], law: str
) -> dict[str, Any]:
    """The control's runs' --set keys: the claim's, less the `controller.` parameters the
    control's law does not have, then the control's own."""
    from rimp_arm.config.laws import resolve_law

    params = resolve_law(law).params  # a law named by its file, in a worker: imported here
    kept = {
        k: v
        for k, v in overrides.items()
        if not k.startswith("controller.") or k.split(".", 1)[1] in (*params, *_EVERY_LAW)
    }
    return {**kept, **control}


def family_keys(family: Family) -> list[str]:
    return [f.key for f in family.factors]


def split(family: Family, nominal: str, n: int, overrides: Mapping[str, Any]) -> dict:
    """{scenario: (the indices of the first n conditions it runs, their draws)}; the
    event times drawn are rounded to that scenario's physics step."""
    from rimp_arm.config.scenario import scenario_timestep

    out = {}
    for scn in dict.fromkeys(family.scenarios or (nominal,)):
        idx = [i for i in range(n) if family.scenario_of(i, nominal) == scn]
        draws = family.draw(n, scenario_timestep(scn, overrides))
        out[scn] = (idx, {k: [v[i] for i in idx] for k, v in draws.items()})
    return out


def _check_draws(
    scenario, overrides, law, family: Family, where: _Where, label: str, nominal: str = ""
) -> None:
    """Every drawn condition loads (load_batch validates each simulation as a run)."""
    from rimp_arm.engine.loading import load_batch

    if not family.factors:
        return
    idx, draws = split(family, nominal or scenario, family.conditions, overrides)[scenario]
    if not idx:
        return
    try:
        load_batch(scenario, overrides, law, draws)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {label}: a drawn condition: {exc}") from None


def _check_window(stat: Statistic, base, where: _Where, label: str = "") -> None:
    """An event window needs the event; a window [t0, t1] must lie within the run."""
    if isinstance(stat.window, tuple):
        duration = float(base["scenario"]["duration"])
        if stat.window[1] > duration:
            raise where.error(
                f"{label}.window" if label else "window",
                f"[t0, t1] within the run of {base.name} (0 to {duration:g} s)",
                list(stat.window),
            )
        return
    if stat.window.endswith("_event"):
        n = len(base["events"])
        if stat.event >= n:
            have = f"events 0..{n - 1}" if n else "no events"
            raise where.error(
                "event",
                f"the index of an [[events]] table of {base.name} (it has {have})",
                stat.event,
            )
