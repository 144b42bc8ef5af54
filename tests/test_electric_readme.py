"""The electric arm's README (models/electric_arm/README.md) agrees with the compiled model:
kinematics, link inertial and drive tables against `load_model("electric")`, and the derived
tables (J_i = M_ii / G_i^2 along the bundled paths, holding torques, peak motor speeds)
against benchmarks/electric_tables.py, which computes them."""

import importlib.util
import re
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import rimp_arm

README = Path(rimp_arm.model.ELECTRIC_SCENE_XML).parent / "README.md"
TABLES_PY = Path(__file__).resolve().parent.parent / "benchmarks" / "electric_tables.py"
JOINTS = ("waist", "shoulder", "elbow")


def _load_tables():
    name = "electric_tables"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, TABLES_PY)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def tables():
    return _load_tables()


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return rimp_arm.load_model("electric")


def _nums(text: str) -> list[float]:
    """The numbers in a cell; "−" is a minus sign, an en dash "–" separates a range."""
    text = text.replace("−", "-")
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text)]


def _cells(line: str) -> list[str]:
    """The cells of a Markdown table row; an escaped pipe "\\|" stays in its cell."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]


def _section_rows(header_start: str, text: str | None = None) -> list[list[str]]:
    """Rows (header included) of the first Markdown table whose header starts with
    header_start."""
    lines = (README.read_text() if text is None else text).splitlines()
    for i, line in enumerate(lines):
        if line.startswith(header_start):
            rows = [_cells(line)]
            for row in lines[i + 2 :]:
                if not row.startswith("|"):
                    break
                rows.append(_cells(row))
            return rows
    raise AssertionError(f"no table starting {header_start!r} in {README}")


def _keyed(header_start: str) -> dict[str, list[str]]:
    return {row[0]: row[1:] for row in _section_rows(header_start)[1:]}


def table_mismatches(
    readme_rows: list[list[str]], computed_rows: list[list[str]], atol: float
) -> list[tuple]:
    """(row, column, README cell, computed cell) of every cell whose numbers differ by more
    than atol, or whose text without the numbers differs; rows and columns must match."""
    out: list[tuple] = []
    if len(readme_rows) != len(computed_rows):
        return [("row count", len(readme_rows), len(computed_rows))]
    for i, (a, b) in enumerate(zip(readme_rows, computed_rows, strict=True)):
        if len(a) != len(b):
            out.append((i, "column count", a, b))
            continue
        for j, (x, y) in enumerate(zip(a, b, strict=True)):
            nx, ny = _nums(x), _nums(y)
            pattern = r"-?\d+(?:\.\d+)?(?:e-?\d+)?"
            tx = re.sub(pattern, "#", x.replace("−", "-"))
            ty = re.sub(pattern, "#", y.replace("−", "-"))
            if tx != ty or len(nx) != len(ny):
                out.append((i, j, x, y))
            elif nx and np.max(np.abs(np.subtract(nx, ny))) > atol:
                out.append((i, j, x, y))
    return out


def _printed(lines: list[str]) -> list[list[str]]:
    """A table printed by electric_tables, as rows of cells (the separator line dropped)."""
    return [_cells(line) for k, line in enumerate(lines) if k != 1 and line.startswith("|")]


# --------------------------------------------------------------------------- model tables


def test_drive_table_matches_the_model(model):
    t = _keyed("| quantity | waist | shoulder | elbow |")

    def row(key: str) -> np.ndarray:
        cells = [v for k, v in t.items() if k.startswith(key)]
        assert len(cells) == 1, key
        return np.array([_nums(c) for c in cells[0][:3]], dtype=float)

    gear = model.actuator_gear[:, 0]
    np.testing.assert_array_equal(row("gear G")[:, 0], gear)
    np.testing.assert_array_equal(
        row("rotor inertia Jm (`armature`)")[:, 0], model.actuator_armature
    )
    np.testing.assert_array_equal(
        row("viscous friction B (actuator `damping`)")[:, 0], model.actuator_damping
    )
    dofs = [model.joint(j).dofadr[0] for j in JOINTS]
    frictionloss = row("joint `frictionloss`")[:, 0]
    np.testing.assert_array_equal(frictionloss, model.dof_frictionloss[dofs])
    tc = row("Coulomb friction Tc")
    np.testing.assert_allclose(frictionloss, np.abs(tc).mean(axis=1) * gear, atol=0.005)
    # <dcmotor>: gainprm[0] = resistance, [1] = motorconst, [7] = the controller's Vmax
    np.testing.assert_array_equal(
        row("torque constant Km (`motorconst`)")[:, 0], model.actuator_gainprm[:, 1]
    )
    np.testing.assert_array_equal(row("armature resistance R")[:, 0], model.actuator_gainprm[:, 0])
    np.testing.assert_array_equal(row("amplifier rail Vmax")[:, 0], model.actuator_gainprm[:, 7])
    np.testing.assert_array_equal(row("`ctrlrange`"), model.actuator_ctrlrange)
    peak = row("peak motor torque")[:, 0]
    np.testing.assert_array_equal(peak, model.actuator_ctrlrange[:, 1])
    jm = model.actuator_armature
    np.testing.assert_allclose(row("reflected rotor inertia")[:, 0], gear**2 * jm, atol=5e-4)
    np.testing.assert_allclose(
        row("reflected viscous friction")[:, 0], gear**2 * model.actuator_damping, atol=5e-3
    )
    np.testing.assert_allclose(row("peak joint torque")[:, 0], peak * gear, atol=5e-3)
    vmax_motor = row("maximum motor speed")[:, 0]
    np.testing.assert_allclose(row("joint speed at")[:, 0], vmax_motor / gear, atol=5e-3)
    np.testing.assert_allclose(
        row("`frictionloss` / peak joint torque")[:, 0],
        100 * model.dof_frictionloss[dofs] / (peak * gear),
        atol=0.051,
    )


def test_the_drive_is_a_current_drive_up_to_the_rail(model):
    """What the README says of `input="ff"`: the motor torque is ctrl at any speed below the
    rail, and K (Vmax - K w) / R above it (R, K and Vmax as in the drive table)."""
    t = _keyed("| quantity | waist | shoulder | elbow |")
    km = _nums(t["torque constant Km (`motorconst`)"][0])[0]
    res = _nums(t["armature resistance R (`resistance`)"][0])[0]
    vmax = _nums(t["amplifier rail Vmax (`controller` 6th value)"][0])[0]
    peak = _nums(t["peak motor torque"][0])[0]
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    gear = model.actuator_gear[:, 0]
    dofs = [model.joint(j).dofadr[0] for j in JOINTS]
    knee = (vmax - res * peak / km) / km  # motor speed where the rail starts to bite
    for w in (-100.0, 0.0, 100.0, 0.98 * knee, 150.0):
        d.qvel[:] = 0.0
        d.qvel[dofs] = w / gear
        d.ctrl[:] = peak
        mujoco.mj_forward(model, d)
        want = min(peak, km * (vmax - km * w) / res)
        np.testing.assert_allclose(d.actuator_force, want, rtol=1e-9, err_msg=f"w = {w}")
    assert 139.0 < knee < 139.2  # the README's 139 rad/s


def test_link_table_matches_the_model(model):
    t = _keyed("| body | `mass` (kg) |")
    for body in ("turret", "upper_arm", "forearm", "wrist"):
        mass, pos, inertia = t[f"`{body}`" + _link_suffix(t, body)][:3]
        b = model.body(body)
        assert _nums(mass)[0] == b.mass[0], body
        np.testing.assert_array_equal(_nums(pos), b.ipos, err_msg=body)
        np.testing.assert_array_equal(_nums(inertia), b.inertia, err_msg=body)
    payload = [v for k, v in t.items() if k.startswith("`payload`")][0]
    assert _nums(payload[0])[0] == model.body("payload").mass[0]
    # the lumped wrist is the sum of the three wrist links' masses
    assert model.body("wrist").mass[0] == pytest.approx(0.82 + 0.34 + 0.09)
    # every body's inertia satisfies the triangle inequality (the raised link-3 value)
    for body in ("upper_arm", "forearm", "wrist"):
        a, b, c = sorted(model.body(body).inertia)
        assert a + b >= c - 1e-12, body


def _link_suffix(t: dict[str, list[str]], body: str) -> str:
    keys = [k for k in t if k.startswith(f"`{body}`")]
    assert len(keys) == 1, (body, keys)
    return keys[0][len(f"`{body}`") :]


def test_kinematics_and_payload_tables_match_the_model(model):
    t = _keyed("| element | value | unit | source |")

    def cell(prefix: str) -> list[float]:
        cells = [v for k, v in t.items() if k.startswith(prefix)]
        assert len(cells) == 1, prefix
        return _nums(cells[0][0])

    np.testing.assert_array_equal(cell("turret body `pos`"), model.body("turret").pos)
    np.testing.assert_array_equal(cell("upper_arm body `pos`"), model.body("upper_arm").pos)
    np.testing.assert_array_equal(cell("forearm body `pos`"), model.body("forearm").pos)
    np.testing.assert_array_equal(cell("wrist body `pos`"), model.body("wrist").pos)
    np.testing.assert_allclose(cell("`tool` site `pos`"), model.site("tool").pos, atol=1e-12)
    for joint in JOINTS:
        np.testing.assert_array_equal(cell(f"{joint} `range`"), model.joint(joint).range)
        np.testing.assert_array_equal(cell(f"{joint} `axis`"), model.joint(joint).axis)
    assert cell("`option/timestep`")[0] == model.opt.timestep
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    shoulder_z = d.xpos[model.body("upper_arm").id][2]
    assert shoulder_z == pytest.approx(0.67)

    p = _keyed("| quantity | value | unit | source |")
    from rimp_arm import model as mm

    assert _nums(p["rated payload (`ELECTRIC_RATED_PAYLOAD_KG`)"][0])[0] == (
        mm.ELECTRIC_RATED_PAYLOAD_KG
    )
    assert _nums(p["default payload (`ELECTRIC_PAYLOAD_MASS_KG`)"][0])[0] == (
        mm.ELECTRIC_PAYLOAD_MASS_KG
    )
    half = _nums(p["box half-sizes (`ELECTRIC_PAYLOAD_HALF_SIZE_M`)"][0])
    assert tuple(half) == mm.ELECTRIC_PAYLOAD_HALF_SIZE_M
    offset = _nums(p["centre in the forearm frame (`ELECTRIC_PAYLOAD_OFFSET_M`)"][0])
    assert tuple(offset) == mm.ELECTRIC_PAYLOAD_OFFSET_M
    np.testing.assert_allclose(mm.payload_offset(model), offset)
    # centred 0.05 m (half the box) beyond the tool flange
    assert offset[0] == pytest.approx(model.site("tool").pos[0] + half[0])
    gravcomp = _nums(p["payload `gravcomp`"][0])[0]
    assert gravcomp == model.body_gravcomp[model.body("payload").id] > 0


# --------------------------------------------------------------------------- derived tables


def test_rotor_inertia_table_matches_the_model(tables):
    readme = _section_rows("| scenario | payload | waist J_1")
    computed = _printed(tables.rotor_inertia_table())
    assert len(readme) == 1 + len(tables.SCENARIOS) * len(tables.PAYLOADS)
    atol = 0.51 * 10.0**-tables.J_DECIMALS
    assert table_mismatches(readme, computed, atol) == []
    # M_ii includes the reflected rotor inertia: J_i > Jm everywhere, and the elbow's J_3 is
    # pose independent
    jm = rimp_arm.load_model("electric").actuator_armature
    for r in tables.rotor_inertia_ranges().values():
        assert (r[:, 0] > jm).all()
        assert r[2, 1] - r[2, 0] < 1e-9 * r[2, 0]


def test_holding_table_matches_the_model(tables):
    readme = _section_rows("| payload | waist at `home`")
    computed = _printed(tables.holding_table())
    atol = 0.51 * 10.0**-tables.HOLD_DECIMALS
    assert table_mismatches(readme, computed, atol) == []
    # independent of the rigid model: the simulated model's `home` keyframe holds the
    # welded payload with ctrl = the static motor torque (N m)
    for kg, h in tables.holding_fractions().items():
        m = rimp_arm.load_model("electric", payload_mass=kg)
        np.testing.assert_allclose(m.key("home").ctrl / 0.9, h["home"], atol=1e-6)


def test_motor_speed_table_matches_the_references(tables):
    readme = _section_rows("| scenario | waist (rad/s)")
    assert table_mismatches(readme, _printed(tables.motor_speed_table()), 0.051) == []


def test_a_changed_table_value_is_detected(tables):
    """Negative control: the comparison catches a value off by one printed digit, a changed
    label and a missing row."""
    text = README.read_text()
    computed = _printed(tables.rotor_inertia_table())
    atol = 0.51 * 10.0**-tables.J_DECIMALS
    line = "| " + " | ".join(computed[5]) + " |"
    assert line in text
    lo, hi = _nums(computed[5][2])
    bad = line.replace(computed[5][2], f"{lo:.2f}–{hi + 0.01:.2f}")
    assert bad != line
    rows = _section_rows("| scenario | payload | waist J_1", text.replace(line, bad))
    found = table_mismatches(rows, computed, atol)
    assert [(i, j) for i, j, *_ in found] == [(5, 2)]

    hold = _printed(tables.holding_table())
    hold_atol = 0.51 * 10.0**-tables.HOLD_DECIMALS
    changed = [list(r) for r in hold]
    changed[2][2] = f"{_nums(hold[2][2])[0] + 0.1:.1f}%"  # one printed digit off
    assert changed[2][2] != hold[2][2]
    assert table_mismatches(changed, hold, hold_atol) == [(2, 2, changed[2][2], hold[2][2])]
    changed = [list(r) for r in hold]
    changed[3][4] = changed[3][4].replace("electric_payload_drop", "electric_waist_swing")
    assert table_mismatches(changed, hold, hold_atol) == [(3, 4, changed[3][4], hold[3][4])]
    assert table_mismatches(hold[:-1], hold, hold_atol)
