"""Learned per-joint laws (issue 32): the policy classes against hand-computed forward
passes, law (24) inside both classes (bit for bit the bundled `fixed_p`), the trainer's
score against a GymEnv stepped by hand, a learned-law file run by name like any law and
refused naming file and key when it cannot be one, and `rimp-arm train` with checkpoints
and `--resume` (2 + 2 generations = 4)."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import rimp_arm
from rimp_arm.config.laws import decentralisation_problem, resolve_law
from rimp_arm.config.learned import policy_json, read_policy, shipped
from rimp_arm.controllers import learned as L
from rimp_arm.errors import ScenarioError

LSB = 2 * math.pi / 4096
SHORT = {"scenario.duration": 4.0, "events.0.t": 2.0}


def _policy(tmp_path, kind="linear", theta=None, kp=(0.9241, 2.342, 2.103), name="p.json", **kw):
    theta = L.law24_weights(kind) if theta is None else np.asarray(theta)
    args = dict(lsb=LSB, period=0.05, model="rimp1000", record={"note": "test"}) | kw
    p = tmp_path / name
    p.write_text(policy_json(kind, theta, np.asarray(kp), **args))
    return p


# --------------------------------------------------------------------------- the classes


def _hand_linear(theta, psi, ref, u_prev, kp, dt):
    out = np.zeros_like(psi)
    for s in range(psi.shape[0]):
        for j in range(psi.shape[1]):
            t = theta[j]
            z = [kp[j] * (ref[s, j, i] - psi[s, j]) / dt for i in range(3)]
            u = t[0] * z[0] + t[1] * z[1] + t[2] * z[2] + t[3] * u_prev[s, j]
            u += t[4] * psi[s, j] / math.pi + t[5]
            out[s, j] = min(1.0, max(-1.0, u))
    return out


def _hand_mlp(theta, psi, ref, u_prev, kp, dt, lsb):
    out = np.zeros_like(psi)
    for s in range(psi.shape[0]):
        for j in range(psi.shape[1]):
            t = list(theta[j])
            e = [ref[s, j, i] - psi[s, j] for i in range(3)]
            x = [math.asinh(v / lsb) / 4.0 for v in e] + [u_prev[s, j], psi[s, j] / math.pi]
            w1, b1 = t[:40], t[40:48]
            w2, b2 = t[48:56], t[56]
            h = [math.tanh(sum(w1[5 * k + i] * x[i] for i in range(5)) + b1[k]) for k in range(8)]
            r = 0.2 * math.tanh(sum(w2[k] * h[k] for k in range(8)) + b2)
            out[s, j] = min(1.0, max(-1.0, kp[j] * e[1] / dt + r))
    return out


@pytest.mark.parametrize("kind", ["linear", "mlp"])
def test_command_is_the_documented_formula(kind):
    rng = np.random.default_rng(3)
    psi = rng.normal(0, 0.3, (4, 3))
    ref = psi[..., None] + rng.normal(0, 0.01, (4, 3, 3)) * [1, 2, 3]
    u_prev = rng.uniform(-0.5, 0.5, (4, 3))
    kp = np.array([0.9, 2.3, 2.1])
    theta = rng.normal(0, 0.5, (3, L.SIZES[kind]))
    got = L.command(kind, theta, psi, ref, u_prev, kp, 0.05, LSB)
    if kind == "linear":
        want = _hand_linear(theta, psi, ref, u_prev, kp, 0.05)
    else:
        want = _hand_mlp(theta, psi, ref, u_prev, kp, 0.05, LSB)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    if kind == "linear":  # the clip is exercised: some commands saturate, some do not
        assert (np.abs(got) < 1).any() and (np.abs(got) == 1).any()
    # one weight set per simulation (the trainer's population) = each set on its own
    per = np.stack([theta, 2 * theta, -theta, theta])
    got = L.command(kind, per, psi, ref, u_prev, kp, 0.05, LSB)
    for s in range(4):
        one = L.command(kind, per[s], psi[s, None], ref[s, None], u_prev[s, None], kp, 0.05, LSB)
        np.testing.assert_array_equal(got[s], one[0])


@pytest.mark.parametrize("kind", ["linear", "mlp"])
def test_both_classes_start_at_law_24(kind):
    rng = np.random.default_rng(0)
    psi = rng.normal(0, 0.3, (5, 3))
    ref = psi[..., None] + rng.normal(0, 0.01, (5, 3, 3))
    kp = np.array([0.9, 2.3, 2.1])
    theta = L.law24_weights(kind, rng=np.random.default_rng(1))
    got = L.command(kind, theta, psi, ref, rng.normal(size=(5, 3)), kp, 0.05, LSB)
    np.testing.assert_array_equal(got, np.clip(kp * (ref[..., 1] - psi) / 0.05, -1, 1))
    # negative control: the start is not any weights at all
    theta[:, -1] = 0.5
    other = L.command(kind, theta, psi, ref, np.zeros((5, 3)), kp, 0.05, LSB)
    assert not np.array_equal(other, got)


def test_a_law_24_file_runs_bit_for_bit_as_fixed_p(tmp_path):
    kp = [0.9241, 2.342, 2.103]
    p = _policy(tmp_path, kp=kp)
    mine = rimp_arm.run("pressure_drop", controller=f"learned:{p}", overrides=SHORT)
    bundled = rimp_arm.run(
        "pressure_drop", controller="fixed_p", overrides=SHORT | {"controller.kp": kp}
    )
    np.testing.assert_array_equal(mine.psi, bundled.psi)
    assert mine.metrics["joints"] == bundled.metrics["joints"]
    off = _policy(tmp_path, kp=[k * 0.5 for k in kp], name="half.json")
    half = rimp_arm.run("pressure_drop", controller=f"learned:{off}", overrides=SHORT)
    assert not np.array_equal(half.psi, mine.psi)


def test_the_trainers_score_is_the_envs_reward():
    """Evaluator (one VecEnv for a population) against the dm_env Environment stepped with
    the learned law's own commands (`LearnedLaw.step`, as a run makes them): the mean
    scaled reward per step, candidate by candidate."""
    from rimp_arm.env import Environment
    from rimp_arm.env._scale import bound_counts, scaled_reward
    from rimp_arm.studies.claims.declare import Family
    from rimp_arm.studies.train import Conditions, Evaluator

    rng = np.random.default_rng(5)
    thetas = np.stack([L.law24_weights("mlp")] + [rng.normal(0, 0.3, (3, 57)) for _ in range(2)])
    conds = Conditions(("pressure_drop",), Family((), 1, 0), "t", dict(SHORT))
    ev = Evaluator(conds, 3, "mlp", "test")
    got = ev.score(thetas)
    ev.close()
    bound = bound_counts(12, np.ones(3))

    def reward(err_lsb, obs):
        return float(scaled_reward(np.asarray(err_lsb)[None], bound)[0])

    for i, theta in enumerate(thetas):
        env = Environment("pressure_drop", preview=2, reward=reward, overrides=SHORT)
        law = L.LearnedLaw(0.05, 3, LSB)
        law.kind, law.theta, law.kp_ref, law.train_lsb = "mlp", theta, ev.kp_ref, ev.lsb
        law.reset(1)
        ts, total = env.reset(), 0.0
        while not ts.last():
            o = ts.observation
            u = law.step(o["encoder"][None], o["reference"][None], 50)[0, 0]
            ts = env.step(u)
            total += ts.reward
        assert got[i] == pytest.approx(total / ev.steps[0], rel=1e-12)
    assert len(set(np.round(got, 9))) == 3  # the candidates differ: the check can fail


def test_an_episode_that_ends_early_forfeits_its_remaining_steps():
    """A candidate that loses tracking (positive feedback) scores its rewards until the
    end, divided by the whole episode's intervals, as the dm_env episode it ends gives."""
    from rimp_arm.env import Environment
    from rimp_arm.env._scale import bound_counts, scaled_reward
    from rimp_arm.studies.claims.declare import Family
    from rimp_arm.studies.train import Conditions, Evaluator

    bad = L.law24_weights("linear")
    bad[:, 1] = -3.0  # the error fed back the wrong way: tracking is lost
    thetas = np.stack([L.law24_weights("linear"), bad])
    conds = Conditions(("pressure_drop",), Family((), 1, 0), "t", dict(SHORT))
    ev = Evaluator(conds, 2, "linear", "test")
    got = ev.score(thetas)
    ev.close()
    bound = bound_counts(12, np.ones(3))
    env = Environment(
        "pressure_drop",
        preview=2,
        reward=lambda e, o: float(scaled_reward(np.asarray(e)[None], bound)[0]),
        overrides=SHORT,
    )
    law = L.LearnedLaw(0.05, 3, LSB)
    law.theta, law.kp_ref = bad, ev.kp_ref
    law.reset(1)
    ts, total, n = env.reset(), 0.0, 0
    while not ts.last():
        o = ts.observation
        ts = env.step(law.step(o["encoder"][None], o["reference"][None], 50)[0, 0])
        total, n = total + ts.reward, n + 1
    assert n < ev.steps[0]  # it ended early
    assert got[1] == pytest.approx(total / ev.steps[0], rel=1e-12)
    assert got[1] < got[0]


# --------------------------------------------------------------------------- files and names


def _edit(tmp_path, **changes):
    p = _policy(tmp_path)
    data = json.loads(p.read_text())
    for k, v in changes.items():
        if v is None:
            del data[k]
        else:
            data[k] = v
    p.write_text(json.dumps(data))
    return p


@pytest.mark.parametrize(
    "changes, key, allowed",
    [
        ({"format": "something"}, "format", "rimp-arm learned law"),
        ({"version": 2}, "version", "1"),
        ({"kind": "transformer"}, "kind", '"linear" or "mlp"'),
        ({"model": "puma"}, "model", '"rimp1000"'),
        ({"period_s": -1}, "period_s", "(0, 10)"),
        ({"kp_ref": [1.0, 2.0]}, "kp_ref", "3 positive numbers"),
        ({"weights": [[0.0] * 6] * 2}, "weights", "3 lists"),
        ({"weights": [[0.0] * 5] * 3}, "weights", "of 6 finite numbers"),
        ({"weights": None}, "weights", "of 6 finite numbers"),
        ({"record": [1]}, "record", "an object"),
        ({"model": ["rimp1000"]}, "model", '"rimp1000"'),
        ({"kind": {"a": 1}}, "kind", '"linear" or "mlp"'),
        ({"version": True}, "version", "1"),
        ({"lsb_rad": 10**400}, "lsb_rad", "(0, 10)"),
        ({"weights": [[10**400] * 6] * 3}, "weights", "of 6 finite numbers"),
    ],
)
def test_a_bad_file_is_refused_naming_file_key_and_what_is_allowed(tmp_path, changes, key, allowed):
    p = _edit(tmp_path, **changes)
    with pytest.raises(ScenarioError) as e:
        read_policy(p)
    msg = str(e.value)
    assert str(p) in msg and f"{key}: allowed: " in msg and allowed in msg, msg
    read_policy(_policy(tmp_path, name="good.json"))  # the same file unedited is read


def test_non_finite_weights_and_broken_json_are_refused(tmp_path):
    p = _policy(tmp_path)
    p.write_text(p.read_text().replace("1.0", "NaN", 1))
    with pytest.raises(ScenarioError, match="weights: allowed"):
        read_policy(p)
    p.write_text("{not json")
    with pytest.raises(ScenarioError, match="not a readable JSON file"):
        read_policy(p)


def test_names_the_command_line_refuses(tmp_path):
    def run(*args):
        return _cli(tmp_path, "run", *args, "--quiet")

    p = run("pressure_drop", "--controller", "learned:nowhere.json")
    assert p.returncode == 2 and "no such file" in p.stderr and "Traceback" not in p.stderr
    p = run("pressure_drop", "--controller", "learned:no_such_policy")
    assert p.returncode == 2 and "no shipped learned law 'no_such_policy'" in p.stderr
    assert "learned:rimp1000_linear" in p.stderr  # what is allowed
    pol = _policy(tmp_path)
    p = run("electric_painting_line", "--controller", f"learned:{pol}")
    assert p.returncode == 2 and "trained on the rimp1000 arm" in p.stderr, p.stderr
    p = run("pressure_drop", "--controller", f"learned:{pol}", "--set", "controller.period=0.02")
    assert p.returncode == 2 and "[controller].period" in p.stderr and "0.05" in p.stderr


def test_a_learned_law_passes_the_decentralisation_check_a_coupled_one_fails(tmp_path):
    rng = np.random.default_rng(2)
    p = _policy(tmp_path, kind="mlp", theta=rng.normal(0, 0.5, (3, 57)))
    cls = resolve_law(f"learned:{p}")
    assert decentralisation_problem(cls, period=0.05) == ""

    class Coupled(cls):  # negative control: joint 0 reads joint 1's command
        def _law(self, psi, ref, nstep):
            u = super()._law(psi, ref, nstep)
            u[..., 0] += 0.1 * u[..., 1]
            return u

    assert "changing joint 1" in decentralisation_problem(Coupled, period=0.05)


def test_shipped_laws_are_listed_and_run_by_name():
    names = shipped()
    assert {"rimp1000_linear", "rimp1000_mlp", "electric_linear"} <= set(names)
    assert {read_policy(p)["model"] for p in names.values()} == {"rimp1000", "electric"}
    out = subprocess.run(
        [sys.executable, "-m", "rimp_arm", "list"], capture_output=True, text=True, check=True
    ).stdout
    for name, path in names.items():
        data = read_policy(path)
        assert f"learned:{name}" in out
        assert f"trained by: {data['record']['trained_by']}" in out
        assert path.stat().st_size < 64_000  # small enough for the repository
    r = rimp_arm.run("pressure_drop", controller="learned:rimp1000_linear", overrides=SHORT)
    assert not r.metrics["diverged"] and r.metrics["controller"] == "learned:rimp1000_linear"


def test_a_claims_result_is_keyed_by_the_policy_files_content(tmp_path):
    from rimp_arm.studies.claims.declare import parse_claims

    pol = _policy(tmp_path)
    claims = tmp_path / "claims.toml"
    claims.write_text(
        f'[[claim]]\nname = "mine"\nlaw = "learned:{pol.name}"\nscenario = "pressure_drop"\n'
        'statistic = "within_1lsb"\nat_least = 0.95\nconditions = 2\n'
    )
    (claim,) = parse_claims(claims)
    assert claim.law == f"learned:{pol}"  # relative to the claims file
    before = claim.key(False)
    _policy(tmp_path, kp=(1.0, 2.0, 2.0))  # the same name, other weights
    assert claim.key(False) != before


# --------------------------------------------------------------------------- rimp-arm train

TINY = """
[train]
scenario = ["pressure_drop"]
conditions = 2
seed = 3
overrides = { "scenario.duration" = 2.0, "events.0.t" = 1.0 }
[train.family]
"plant.payload_mass" = [0.0, 40.0]
[held_out]
scenario = ["{held}"]
conditions = 1
overrides = { "scenario.duration" = 2.0, "events.0.t" = 1.0 }
[linear]
generations = 2
popsize = 4
[mlp]
generations = 2
popsize = 4
"""


def _cli(cwd, *argv):
    """`rimp-arm ARGV` in this process (the command's main, its exit status and output),
    run in cwd: what a subprocess gives, without starting Python each time."""
    import contextlib
    import io
    from types import SimpleNamespace

    from rimp_arm.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(cwd), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


def _train(tmp_path, *args):
    spec = tmp_path / "tiny.toml"
    held = rimp_arm.config.learned.policies_dir().parent.parent / "scenarios/claims/held_out"
    spec.write_text(TINY.replace("{held}", str(held / "pressure_drop_circle.toml")))
    return _cli(tmp_path, "train", str(spec), "--quiet", *args)


def test_train_writes_a_policy_that_runs_by_path(tmp_path):
    p = _train(tmp_path, "--policy", "mlp", "--out", "mlp")
    assert p.returncode == 0, p.stderr
    out = tmp_path / "mlp"
    data = read_policy(out / "policy.json")
    rec = data["record"]
    assert data["kind"] == "mlp" and data["model"] == "rimp1000"
    assert rec["budget"]["generations"] == 2 and rec["budget"]["episodes"] == 2 * 5 * 2
    assert rec["optimizer"] == "cmaes.SepCMA" and rec["seed"] == 0
    assert set(rec["versions"]) >= {"rimp-arm", "mujoco", "numpy", "cmaes"}
    assert len(rec["train"]["drawn"]) == 2 and len(rec["held_out"]["drawn"]) == 1
    assert (out / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((out / "history.csv").read_text().splitlines()) == 3
    assert "law (24), start" in p.stdout and "learned mlp" in p.stdout
    r = rimp_arm.run("pressure_drop", controller=f"learned:{out / 'policy.json'}", overrides=SHORT)
    assert not r.metrics["diverged"]
    # a kept training is not overwritten by accident
    again = _train(tmp_path, "--policy", "mlp", "--out", "mlp")
    assert again.returncode == 2 and "--resume" in again.stderr


@pytest.mark.parametrize("kind", ["linear", pytest.param("mlp", marks=pytest.mark.slow)])
def test_resume_continues_exactly(tmp_path, kind):
    """CMA-ES (linear) and SepCMA (mlp) keep different state: both resumed exactly."""
    k = ("--policy", kind)
    straight = _train(tmp_path, *k, "--out", "a", "--generations", "4")
    assert straight.returncode == 0, straight.stderr
    first = _train(tmp_path, *k, "--out", "b", "--generations", "2")
    assert first.returncode == 0, first.stderr
    other = _train(tmp_path, *k, "--out", "b", "--generations", "4", "--seed", "1", "--resume")
    assert other.returncode == 2 and "another seed" in other.stderr  # refused, named
    resumed = _train(tmp_path, *k, "--out", "b", "--generations", "4", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    a = read_policy(tmp_path / "a/policy.json")
    b = read_policy(tmp_path / "b/policy.json")
    assert a["weights"] == b["weights"] and a["record"]["reward"] == b["record"]["reward"]
    start = L.law24_weights(kind, rng=np.random.default_rng(0)).tolist()
    assert a["weights"] != start  # it moved: the equality is not of two unchanged starts


@pytest.mark.slow
def test_a_sweep_runs_a_learned_law_as_a_run_does(tmp_path):
    """Dask workers are other processes: the shipped name resolves there too."""
    df = rimp_arm.sweep(
        "pressure_drop",
        controllers=["learned:rimp1000_linear", "fixed_p"],
        grid={"plant.payload_mass": [10.0, 30.0]},
        overrides=SHORT,
        out=str(tmp_path / "sweep"),
        workers=1,
    )
    assert len(df) == 4 and not df.attrs["failed"]
    single = rimp_arm.run(
        "pressure_drop",
        controller="learned:rimp1000_linear",
        overrides=SHORT | {"plant.payload_mass": 30.0},
    )
    row = df[(df["plant.payload_mass"] == 30.0) & (df["controller"] == "learned:rimp1000_linear")]
    got = row.iloc[0]["joints.elbow.rms_error_lsb"]
    assert got == single.metrics["joints"]["elbow"]["rms_error_lsb"]
    other = df[(df["plant.payload_mass"] == 30.0) & (df["controller"] == "fixed_p")]
    assert other.iloc[0]["joints.elbow.rms_error_lsb"] != got  # the laws differ


@pytest.mark.parametrize("name", ["rimp1000_linear", "rimp1000_mlp", "electric_linear"])
def test_a_shipped_policy_scores_as_its_record_says(name):
    """Its held-out reward, evaluated again on the held-out conditions its record lists
    (the training file's), is the one recorded: the file is what the training made."""
    from rimp_arm.studies.train import Evaluator, read_training

    path = shipped()[name]
    data = read_policy(path)
    rec = data["record"]
    spec = read_training(rec["training_file"].removesuffix(".toml"))
    assert rec["held_out"]["drawn"] == spec.held_out.describe()["drawn"]
    ev = Evaluator(spec.held_out, 1, data["kind"], "test")
    np.testing.assert_array_equal(ev.kp_ref, data["kp_ref"])  # the arm's K_p is unchanged
    got = float(ev.score(np.asarray(data["weights"])[None])[0])
    ev.close()
    assert got == pytest.approx(rec["reward"]["held_out"], abs=1e-12)
    assert rec["reward"]["held_out"] != pytest.approx(rec["reward"]["law24_held_out"], abs=1e-4)


@pytest.mark.slow
def test_judge_on_workers_runs_a_learned_law(tmp_path):
    """The claims engine's workers resolve the learned law themselves (a worker process
    starts with the bundled laws only): the verdict equals the one judged here."""
    from rimp_arm.studies.claims.command import judge_file

    claims = tmp_path / "claims.toml"
    claims.write_text(
        '[[claim]]\nname = "learned keeps 1 LSB"\nlaw = "learned:rimp1000_linear"\n'
        'scenario = "pressure_drop"\nstatistic = "within_1lsb"\nat_least = 0.95\n'
        'conditions = 2\noverrides = { "scenario.duration" = 4.0, "events.0.t" = 2.0 }\n'
        '[claim.family]\n"plant.payload_mass" = [0.0, 40.0]\n'
        '[claim.control]\nlaw = "fixed_p"\n'
    )
    here = judge_file(claims, tmp_path / "here", quick=False, resume=False, echo=None, workers=0)
    there = judge_file(claims, tmp_path / "there", quick=False, resume=False, echo=None, workers=1)
    assert [r.verdict for r in here] == [r.verdict for r in there]
    assert here[0].judgement.family == there[0].judgement.family


def test_a_class_budget_that_is_not_a_table_is_refused(tmp_path):
    from rimp_arm.studies.train import read_training

    spec = tmp_path / "t.toml"
    spec.write_text('linear = 3\n[train]\nscenario = "pressure_drop"\n')
    with pytest.raises(ScenarioError, match=r"\[linear\]: allowed: a table of generations"):
        read_training(str(spec))


@pytest.mark.parametrize(
    "edit, says",
    [
        (("[linear]", "[linear]\nepochs = 3"), "[linear].epochs: unknown; allowed: generations"),
        (("[held_out]", "[test]\n[held_out]"), "[test]: unknown table; allowed: [train]"),
        (('"plant.payload_mass" = [0.0, 40.0]', '"plant.payload_mass" = [40.0, 0.0]'), "lo <= hi"),
        (('scenario = ["pressure_drop"]', 'scenario = ["nowhere"]'), "[train].scenario: allowed"),
        (("conditions = 2", "conditions = 0"), "[train].conditions: allowed: an integer in 1..256"),
        (("generations = 2", "generations = -1"), "generations: allowed: an integer in 1..100000"),
        (
            ('"plant.payload_mass" = [0.0, 40.0]', '"events.3.t" = [0.0, 1.0]'),
            "[train]: condition 0",
        ),
        (
            ("conditions = 1\n", 'conditions = 1\n"controller.period" = 0.02\n'),
            "[held_out].controller.period: allowed: one of",
        ),
        (
            (
                'conditions = 1\noverrides = { "scenario.duration" = 2.0',
                'conditions = 1\noverrides = { "controller.period" = 0.02, '
                '"scenario.duration" = 2.0',
            ),
            "the training's arm and [controller].period",
        ),
    ],
)
def test_a_bad_training_file_is_refused_naming_the_key(tmp_path, edit, says):
    spec = tmp_path / "tiny.toml"
    held = rimp_arm.config.learned.policies_dir().parent.parent / "scenarios/claims/held_out"
    text = TINY.replace("{held}", str(held / "pressure_drop_circle.toml"))
    assert edit[0] in text
    spec.write_text(text.replace(edit[0], edit[1], 1))
    p = _cli(tmp_path, "train", str(spec), "--quiet", "--out", "o")
    assert p.returncode == 2 and says in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not (tmp_path / "o" / "policy.json").exists()


def test_the_residual_env_reads_the_preview_its_law_needs():
    """A learned law reads r(t_k + 2 dt): under action "residual" the environment gives it
    that preview by default (the zero residual is the law: a run's reward), and refuses a
    smaller one given explicitly, naming the key."""
    from rimp_arm.env import Environment

    env = Environment(
        "pressure_drop", action="residual", residual_law="learned:rimp1000_linear", overrides=SHORT
    )
    assert env.preview == L.PREVIEW
    ts = env.reset()
    while not ts.last():
        ts = env.step(np.zeros(3))
    run = rimp_arm.run("pressure_drop", controller="learned:rimp1000_linear", overrides=SHORT)
    assert env.metrics()["joints"] == run.metrics["joints"]
    with pytest.raises(ScenarioError, match=r"preview 1: residual_law learned:rimp1000_linear"):
        Environment(
            "pressure_drop",
            action="residual",
            residual_law="learned:rimp1000_linear",
            preview=1,
            overrides=SHORT,
        )
    assert Environment("pressure_drop", action="residual", overrides=SHORT).preview == 1
