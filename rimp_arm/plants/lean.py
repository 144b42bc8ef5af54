"""A model compiled for the run: the features a scenario can use and nothing more.

Every arm model carries, for the runs that need them, a free payload body with its weld and
contact exclusion (drops, pick-ups, the weld hold), MuJoCo's all-pairs contact pipeline and
the integrator of its file. A run with its payload on the flange for the whole run and
nothing that releases it uses none of these: its payload is held rigidly (the engine adds
it to the forearm's inertial), its only possible contact is the forearm on the floor, and
the plugin and the motors give no velocity derivatives for `implicitfast` to use. `Features`
says what a model keeps; `lean_spec` removes the rest from a composed MjSpec:

- `free_payload=False`: the payload's free joint, weld and exclusion are removed; the body
  stays, as a mocap body without collisions (its mass and inertia are what the engine's
  rigid hold adds to the forearm; loggers draw it where it is held), and the weld's
  flange body and relative pose go to the model's custom fields `payload_flange` (text) and
  `payload_grip` (numeric: pos (m), quat), where `rimp_arm.arm` finds them;
- `contacts="pairs"`: every geom pair MuJoCo's filter lets collide becomes an explicit
  `<pair>` with the parameters MuJoCo would mix for it (`mj_contactParam`), and the geoms'
  contype/conaffinity are cleared: the same contacts, with no candidate pairs for the
  broadphase to sort (it still runs, ~0.3 us a step, while contacts are enabled);
- `integrator`: the one the run is stepped with.

Measured per step on the default arm (benchmarks/bench_lean.py, CPU time): 0.6x the full
model, with the same trajectories bit for bit (tests/test_lean.py, every bundled scenario).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from rimp_arm.arm import FLANGE_TEXT, GRIP_NUMERIC

#: integrators a plant may declare for its lean runs
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass(frozen=True)
class Features:
    """What a compiled arm model carries (the default: everything, the model as composed)."""

    #: the payload's free body with its weld and exclusion (False: a mocap body, held rigidly)
    free_payload: bool = True
    #: "all": MuJoCo's contact filter over every geom; "pairs": explicit pairs only
    contacts: Literal["all", "pairs"] = "all"
    #: the integrator (a key of INTEGRATORS); None: the model file's
    integrator: str | None = None

    def __post_init__(self) -> None:
        if self.contacts not in ("all", "pairs"):
            raise ValueError(f"contacts {self.contacts!r}: allowed: all, pairs")
        if self.integrator is not None and self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator {self.integrator!r}: allowed: {', '.join(INTEGRATORS)}")

    @property
    def full(self) -> bool:
        return self == FULL


#: every feature: what `rimp_arm.load_model` compiles, and a run with [scenario] lean = false
FULL = Features()


def _geom_pairs(spec: mujoco.MjSpec, model: mujoco.MjModel) -> list[tuple[int, int]]:
    """Geom pairs (ids of `model`, compiled from `spec`) that MuJoCo's filter lets collide:
    contype/conaffinity, not in one body, not both static (the world's, or mocap bodies),
    not parent and child (the `filterparent` flag), not excluded, and not an explicit pair
    already (MuJoCo's mj_collision filters)."""
    excluded = {
        frozenset((model.body(e.bodyname1).id, model.body(e.bodyname2).id)) for e in spec.excludes
    }
    pairs = zip(model.pair_geom1, model.pair_geom2, strict=True)
    explicit = {frozenset((int(a), int(b))) for a, b in pairs}
    filterparent = not model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    weld, parent = model.body_weldid, model.body_parentid

    def static(w: int) -> bool:  # a weld root that is the world or a mocap body
        return w == 0 or int(model.body_mocapid[w]) >= 0

    out = []
    for g1 in range(model.ngeom):
        for g2 in range(g1 + 1, model.ngeom):
            t1, a1 = int(model.geom_contype[g1]), int(model.geom_conaffinity[g1])
            t2, a2 = int(model.geom_contype[g2]), int(model.geom_conaffinity[g2])
            if not (t1 & a2 or t2 & a1):
                continue
            b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
            w1, w2 = int(weld[b1]), int(weld[b2])
            if w1 == w2 or frozenset((b1, b2)) in excluded or frozenset((g1, g2)) in explicit:
                continue  # one rigid body (the world's static geoms among them), or excluded
            if static(w1) and static(w2):
                continue  # neither moves: a mocap body against the world or another
            related = int(weld[parent[w1]]) == w2 or int(weld[parent[w2]]) == w1
            if filterparent and w1 and w2 and related:
                continue
            out.append((g1, g2))
    return out


def _mixed(model: mujoco.MjModel, g1: int, g2: int) -> dict:
    """The contact parameters MuJoCo mixes for geoms g1, g2 (engine_collision_driver.c,
    mj_contactParam): priority first, else condim and friction max, solref and solimp by
    solmix, margin and gap max."""
    p1, p2 = int(model.geom_priority[g1]), int(model.geom_priority[g2])
    if p1 != p2:
        g = g1 if p1 > p2 else g2
        condim, fr = int(model.geom_condim[g]), model.geom_friction[g].copy()
        solref, solimp = model.geom_solref[g].copy(), model.geom_solimp[g].copy()
        adhesion = float(model.geom_adhesion[g])
    else:
        # adhesion: the sum of the two (XMLreference, geom adhesion)
        adhesion = float(model.geom_adhesion[g1]) + float(model.geom_adhesion[g2])
        condim = max(int(model.geom_condim[g1]), int(model.geom_condim[g2]))
        fr = np.maximum(model.geom_friction[g1], model.geom_friction[g2])
        s1, s2 = float(model.geom_solmix[g1]), float(model.geom_solmix[g2])
        if s1 < mujoco.mjMINVAL and s2 < mujoco.mjMINVAL:
            mix = 0.5
        elif s1 < mujoco.mjMINVAL:
            mix = 0.0
        elif s2 < mujoco.mjMINVAL:
            mix = 1.0
        else:
            mix = s1 / (s1 + s2)
        r1, r2 = model.geom_solref[g1], model.geom_solref[g2]
        if r1[0] > 0 and r2[0] > 0:
            solref = mix * r1 + (1 - mix) * r2
        else:  # direct (negative) references: the smaller ones
            solref = np.minimum(r1, r2)
        solimp = mix * model.geom_solimp[g1] + (1 - mix) * model.geom_solimp[g2]
    return {
        "condim": condim,
        "friction": [fr[0], fr[0], fr[1], fr[2], fr[2]],
        "solref": list(solref),
        "solimp": list(solimp),
        "margin": max(float(model.geom_margin[g1]), float(model.geom_margin[g2])),
        "gap": max(float(model.geom_gap[g1]), float(model.geom_gap[g2])),
        "adhesion": adhesion,
    }


def lean_spec(spec: mujoco.MjSpec, features: Features) -> mujoco.MjSpec:
    """Remove from a composed arm's spec (the payload body `payload` with free joint
    `payload_free`, weld `payload_weld`, exclusion `payload_forearm`) what `features`
    leaves out; returns the spec (edited in place)."""
    if features.full:
        return spec
    if not features.free_payload:
        # the weld's compiled relpose (MuJoCo computes one the file leaves out) and body1
        composed = spec.compile()
        w = composed.equality("payload_weld").id
        grip = np.array(composed.eq_data[w, 3:10], dtype=float)
        flange = composed.body(int(composed.eq_obj1id[w])).name
        weld = spec.equality("payload_weld")
        body = spec.body("payload")
        for joint in list(body.joints):
            spec.delete(joint)
        spec.delete(weld)
        for exclude in list(spec.excludes):
            if exclude.name == "payload_forearm":
                spec.delete(exclude)
        body.mocap = True
        body.gravcomp = 0.0  # nothing parks it: no gravity compensation to evaluate
        for geom in body.geoms:
            geom.contype, geom.conaffinity = 0, 0
        spec.add_numeric(name=GRIP_NUMERIC, data=list(grip))
        spec.add_text(name=FLANGE_TEXT, data=flange)
    if features.contacts == "pairs":
        model = spec.compile()
        names = [model.geom(g).name for g in range(model.ngeom)]
        pairs = _geom_pairs(spec, model)
        for g1, g2 in pairs:
            if not (names[g1] and names[g2]):
                raise ValueError(
                    f"contacts 'pairs': geoms {g1} and {g2} can collide and need names"
                )
            spec.add_pair(geomname1=names[g1], geomname2=names[g2], **_mixed(model, g1, g2))
        for geom in spec.geoms:
            geom.contype, geom.conaffinity = 0, 0
    if features.integrator is not None:
        spec.option.integrator = INTEGRATORS[features.integrator]
    return spec
