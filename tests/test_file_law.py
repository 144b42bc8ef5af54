"""A law of the user's own, named by its file (`--controller my_law.py`, issue 28, item 6):
runs as a bundled law does, is checked for decentralisation as the bundled ones are
(`test_engine.py::test_decentralised`), and a file that cannot be one is refused naming
the file and what is wrong. The reference: law (24) written in a user's file gives, bit for
bit, the bundled `fixed_p` at the same gains."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import rimp_arm
from rimp_arm.config.laws import decentralisation_problem, resolve_law
from rimp_arm.errors import ScenarioError

LAW_24 = '''
from rimp_arm.controllers import Controller, Param
from rimp_arm.controllers.base import hold


class MyLaw(Controller):
    """Law (24) with gains of its own."""

    name = "my_law"
    preview = 1
    params = {"kp": Param([0.9, 2.3, 2.1], "gain (unit current per rad/s)")}

    def _law(self, psi, ref, nstep):
        return hold(self.per_channel("kp") * (ref[..., 1] - psi) / self.period, nstep)
'''
KP = [0.9, 2.3, 2.1]
SHORT = {"scenario.duration": 6.0}


def _file(tmp_path, text, name="my_law.py"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_law_24_in_a_users_file_is_the_bundled_law_24(tmp_path):
    law = _file(tmp_path, LAW_24)
    mine = rimp_arm.run("pressure_drop", controller=str(law), overrides=SHORT)
    bundled = rimp_arm.run(
        "pressure_drop", controller="fixed_p", overrides=SHORT | {"controller.kp": KP}
    )
    np.testing.assert_array_equal(mine.psi, bundled.psi)
    assert mine.metrics["joints"] == bundled.metrics["joints"]
    # a parameter of its own is set as a bundled law's is, and reaches the runs
    half = rimp_arm.run(
        "pressure_drop", controller=str(law), overrides=SHORT | {"controller.kp": 0.45}
    )
    assert not np.array_equal(half.psi, mine.psi)


def test_the_command_line_runs_it_by_path(tmp_path):
    _file(tmp_path, LAW_24)
    p = subprocess.run(
        [sys.executable, "-m", "rimp_arm", "run", "pressure_drop", "--controller",
         "my_law.py:MyLaw", "--set", "scenario.duration=6.0"],
        cwd=tmp_path, capture_output=True, text=True,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "controller my_law" in p.stdout


COUPLED = """
from rimp_arm.controllers import Controller
from rimp_arm.controllers.base import hold


class Coupled(Controller):
    name = "coupled"
    preview = 1

    def _law(self, psi, ref, nstep):
        e = ref[..., 1] - psi
        return hold(e + 0.1 * e.sum(axis=1, keepdims=True), nstep)
"""
DEAF = """
import numpy as np
from rimp_arm.controllers import Controller


class Deaf(Controller):
    name = "deaf"

    def _law(self, psi, ref, nstep):
        return np.zeros((psi.shape[0], nstep, psi.shape[1]))
"""
CENTRAL = """
from rimp_arm.controllers import Controller


class Central(Controller):
    name = "central"
    needs_model = True
"""
TWO = (
    LAW_24
    + """

class Other(MyLaw):
    name = "other"
"""
)


@pytest.mark.parametrize(
    "text, ref, says",
    [
        (COUPLED, "", "not decentralised: changing joint 1's"),
        (DEAF, "", "does not depend on its joint's reading"),
        (CENTRAL, "", "declares needs_model"),
        (TWO, "", "defines 2 Controller subclasses (MyLaw, Other)"),
        (LAW_24, ":Nope", "defines no Controller subclass Nope; it defines: MyLaw"),
        ("def broken(:\n", "", "importing"),
        ("raise RuntimeError('no')\n", "", "RuntimeError: no"),
    ],
)
def test_a_file_that_cannot_be_a_law_is_refused_naming_it(tmp_path, text, ref, says):
    name = f"law_{abs(hash((text, ref))) % 10**8}.py"
    path = _file(tmp_path, text, name)
    with pytest.raises(ScenarioError) as exc:
        resolve_law(f"{path}{ref}", "--controller")
    assert says in str(exc.value) and name in str(exc.value)


def test_a_missing_file_or_an_unknown_name_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match="no such file"):
        resolve_law(str(tmp_path / "nope.py"))
    with pytest.raises(ScenarioError, match="unknown controller; allowed: classical_p"):
        resolve_law("nope")


def test_the_decentralisation_check_fails_a_coupled_law(tmp_path):
    """The check a user's law must pass is the one every bundled law passes
    (`test_engine.py::test_decentralised`); its negative control: a coupled law fails it."""
    coupled = resolve_law.__globals__["_import"](_file(tmp_path, COUPLED, "c.py"), "c", "")
    assert "changing joint 1" in decentralisation_problem(coupled.Coupled)


def test_a_claims_file_names_a_law_file_relative_to_itself(tmp_path):
    from rimp_arm.studies.claims.declare import parse_claims

    (tmp_path / "laws").mkdir()
    _file(tmp_path / "laws", LAW_24)
    claims = tmp_path / "claims.toml"
    claims.write_text(
        '[[claim]]\nname = "mine"\nlaw = "laws/my_law.py"\nscenario = "pressure_drop"\n'
        'statistic = "within_1lsb"\nat_least = 0.95\nconditions = 2\n'
    )
    (claim,) = parse_claims(claims)
    assert claim.law == str(tmp_path / "laws" / "my_law.py")


@pytest.mark.slow
def test_a_sweep_imports_the_file_in_its_workers(tmp_path):
    """Dask workers are other processes: the file is imported there too."""
    law = _file(tmp_path, LAW_24)
    df = rimp_arm.sweep(
        "pressure_drop",
        controllers=[str(law)],
        grid={"plant.payload_mass": [10.0, 20.0]},
        overrides=SHORT,
        out=str(tmp_path / "sweep"),
        workers=1,
    )
    assert len(df) == 2 and not df.attrs["failed"]
    single = rimp_arm.run(
        "pressure_drop", controller=str(law), overrides=SHORT | {"plant.payload_mass": 20.0}
    )
    row = df[df["plant.payload_mass"] == 20.0].iloc[0]
    assert row["joints.waist.within_1lsb"] == single.metrics["joints"]["waist"]["within_1lsb"]
