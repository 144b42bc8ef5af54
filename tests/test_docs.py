"""Every command in the README and in docs/ runs, as written, in a temporary folder.

The rules a page follows (docs/index.md, "Writing these pages"):

- a ```sh block is run line by line in the page's folder (a line ending in `\\` continues;
  `# ...` after a command is a comment; a line ending in `&` starts a background process,
  stopped when the block ends); a ```python block is run as a script there;
- `<!-- file: NAME -->` on the line before a block writes the block to NAME in that folder
  instead (a claims file, a controller, a scenario), for the commands after it;
- the blocks of one page run in order in one folder, so a later command may read what an
  earlier one wrote; every page gets its own folder, so examples cannot collide;
- what is not run as written is declared below, each with its reason: `QUICK` runs a long
  command in its quick form (marked slow when it still takes minutes), `EXPECT` a command
  whose documented outcome on this headless machine is an error (no display for a viewer).
  Every entry must match a command in the pages (no stale entries).

The quick start's `make demo` runs here on the README's own terms (its recipe, in a
temporary folder); `make test` is this suite, which CI runs.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
BIN = Path(sys.executable).parent
TIMEOUT_S = 900

# (regex of a command, replacement): the form the suite runs of a command that takes
# minutes as written. The replacement keeps every option the page shows.
QUICK: list[tuple[str, str]] = [
    # the full reproduction is 11 min on 2 cores; --quick runs every section on short runs,
    # on 2 workers (the machine's cores: 3.6 min in one process, the suite's longest step)
    (
        r"^rimp-arm reproduce(?!.*--quick)(?!.*--workers)(.*)$",
        r"rimp-arm reproduce --quick --workers 2\1",
    ),
    # one section of the reproduction (docs/commands/reproduce.md): the README's
    # reproduce --quick runs every section already; here the options shown must exist
    (r"^rimp-arm reproduce --section \w+ --quick .*$", "rimp-arm reproduce --help"),
    # the 10^4-run Monte Carlo (4 min on 2 workers): the same command with 40 draws
    (r"--samples 10000", "--samples 40"),
    # benchmarks that take minutes (their figures are in docs/measurements.md): the script
    # must exist and accept the options shown; `--help` lists them
    (
        r"^(\.venv/bin/python|python) (benchmarks/(bench_targets|bench_step_accuracy|"
        r"bench_lean|bench_logging|bench_memory|bench_sweep|bench_vec_env|bench_substeps|"
        r"mutate_mrac|mutate_judges|plant_tables|anti_windup)"
        r"\.py)(.*)$",
        r"\1 \2 --help",
    ),
    (r"benchmarks/fuzz_cli\.py 3000", "benchmarks/fuzz_cli.py 20"),
    # a training is minutes (docs/commands/train.md has the times): one generation of two
    # candidates, with the file, class and folder shown (a --generations shown is
    # overridden: the last one counts)
    (
        r"^(rimp-arm train (?!.*--help).*)$",
        r"\1 --generations 1 --popsize 2 --eval-every 1",
    ),
]

# (regex of a command, exit status, regex of stderr): documented outcomes on a machine
# without a display (CI's): the viewer commands say why they cannot start and what to do.
EXPECT: list[tuple[str, int, str]] = [
    (r"^rimp-arm view ", 1, r"no display"),
    (r"--spawn", 2, r"no display to start a Rerun viewer"),
    (r"--connect", 2, r"no Rerun viewer listens there"),
]

# commands that take minutes even in their quick form: their page is marked slow
SLOW = [r"^rimp-arm reproduce", r"^dask ", r"benchmarks/fuzz_cli"]


@dataclass
class Block:
    page: Path
    line: int  # of the opening fence, 1-based
    lang: str
    text: str
    file: str | None  # <!-- file: NAME -->

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


FENCE = re.compile(r"^```(\w*)\s*$")
FILE = re.compile(r"^<!--\s*file:\s*(\S+)\s*-->\s*$")


def blocks(page: Path) -> list[Block]:
    out, lines, i = [], page.read_text().splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m or not m.group(1):
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != "```":
            j += 1
        f = FILE.match(lines[i - 1]) if i else None
        out.append(
            Block(page, i + 1, m.group(1), "\n".join(lines[i + 1 : j]) + "\n", f and f.group(1))
        )
        i = j + 1
    return out


def commands(block: Block) -> list[str]:
    """The commands of a ```sh block: continuations joined, comments dropped."""
    out, cur = [], ""
    for raw in block.text.splitlines():
        line = raw.rstrip()
        if not cur and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if line.endswith("\\"):
            cur += line[:-1].strip() + " "
            continue
        out.append(_strip_comment(cur + line.strip()))
        cur = ""
    assert not cur, f"{block.where}: a continued line with nothing after it"
    return out


def _strip_comment(cmd: str) -> str:
    """Drop a trailing `# ...` outside quotes: cut at the first ` #` whose head splits
    (shlex) into the words of the whole line without its comment."""
    words = shlex.split(cmd, comments=True)
    for m in re.finditer(r"\s#", cmd):
        head = cmd[: m.start()]
        try:
            if shlex.split(head) == words:
                return head.rstrip()
        except ValueError:  # the cut is inside quotes
            continue
    return cmd


def runnable(page: Path) -> list[Block]:
    return [b for b in blocks(page) if b.lang in ("sh", "python") or b.file]


def all_commands() -> list[tuple[Block, str]]:
    return [(b, c) for p in PAGES for b in runnable(p) if b.lang == "sh" and not b.file
            for c in commands(b)]  # fmt: skip


def quick_form(cmd: str) -> str:
    for pat, rep in QUICK:
        cmd = re.sub(pat, rep, cmd)
    return cmd


def expected(cmd: str) -> tuple[int, str | None]:
    for pat, rc, err in EXPECT:
        if re.search(pat, cmd):
            return rc, err
    return 0, None


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"
    for k in ("DISPLAY", "WAYLAND_DISPLAY"):
        env.pop(k, None)
    return env


def _make_demo(folder: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    """`make demo` is the Makefile's recipe after the install: run that recipe (the
    install is this suite's own environment) in the page's folder."""
    text = (ROOT / "Makefile").read_text()
    recipe = re.search(r"^demo: .*\n((?:\t.*\n)+)", text, re.M)
    assert recipe, "Makefile: no demo target"
    cmd = " ".join(ln.strip().rstrip("\\").strip() for ln in recipe.group(1).splitlines()).replace(
        "$(BIN)/", ""
    )
    return subprocess.run(cmd, shell=True, cwd=folder, env=env, capture_output=True, text=True)


def run_page(page: Path, folder: Path) -> list[str]:
    """Run every block of the page in order; return one line per command run."""
    env, ran, background = _env(), [], []
    try:
        for b in runnable(page):
            if b.file:
                target = folder / b.file
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_text(b.text)
                continue
            if b.lang == "python":
                script = folder / f"_block_{b.line}.py"
                script.write_text(b.text)
                p = subprocess.run([sys.executable, script.name], cwd=folder, env=env,
                                   capture_output=True, text=True, timeout=TIMEOUT_S)  # fmt: skip
                assert p.returncode == 0, f"{b.where}: python block failed:\n{p.stderr[-3000:]}"
                ran.append(f"{b.where}: python block")
                continue
            for cmd in commands(b):
                if cmd == "make test":  # this suite itself
                    continue
                if cmd == "make demo":
                    p = _make_demo(folder, env)
                    assert p.returncode == 0, f"{b.where}: make demo:\n{p.stderr[-3000:]}"
                    ran.append(f"{b.where}: make demo")
                    continue
                form = quick_form(cmd)
                if form.endswith("&"):
                    background.append(subprocess.Popen(
                        form[:-1], shell=True, cwd=folder, env=env, start_new_session=True,
                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))  # fmt: skip
                    ran.append(f"{b.where}: {form}")
                    continue
                here = folder
                if form.startswith(".venv/bin/python "):  # a benchmark, from the repository
                    form, here = shlex.quote(sys.executable) + form[len(".venv/bin/python") :], ROOT
                p = subprocess.run(["bash", "-c", form], cwd=here, env=env,
                                   capture_output=True, text=True, timeout=TIMEOUT_S)  # fmt: skip
                rc, err = expected(cmd)
                assert p.returncode == rc, (
                    f"{b.where}: `{form}` exited {p.returncode} (expected {rc}):\n"
                    f"{p.stderr[-3000:]}"
                )
                if err:
                    assert re.search(err, p.stderr), f"{b.where}: `{form}`: {p.stderr}"
                if form.endswith(" --help") and not cmd.endswith(" --help"):
                    for opt in re.findall(r"\s(--[\w-]+)", cmd):  # the options shown exist
                        assert opt in p.stdout, f"{b.where}: `{cmd}`: no option {opt}"
                ran.append(f"{b.where}: {form}")
                if check := CHECKS.get(cmd):
                    check(folder, p)
    finally:
        for proc in background:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(timeout=20)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(proc.pid, signal.SIGKILL)
    return ran


def _check_reproduce(folder: Path, p: subprocess.CompletedProcess) -> None:
    """The README's reproduction: every section's report, metrics, plots and map."""
    import json

    out = folder / "out" / "reproduce"
    report = (out / "report.md").read_text()
    assert "## Claims" in report and "HOLD" in report
    blob = json.loads((out / "metrics.json").read_text())
    assert len(blob["claims"]) == 5
    assert set(blob["results"]) == {
        "nominal",
        "pressure -20%",
        "payload change",
        "payload pickup",
        "combined",
    }
    assert len(blob["results"]["combined"]) == 8
    pngs = list(out.glob("*.png"))
    assert len(pngs) == 10 and all(png.stat().st_size > 10_000 for png in pngs)
    verdicts = blob["boundary"]["verdicts"]
    assert set(verdicts) == {"(i) (22)+(23)", "(ii) (24)+(23)", "fixed-gain (24)"}
    assert len(blob["boundary"]["cells"]) == 3 * 4 * 2  # laws x sizings x periods (quick)
    assert "## Where the sampled laws hold" in report and "boundary_map.png" in report
    assert (out / "boundary" / "results.parquet").is_file()
    assert "### `rimp1000`" in report and "### `rimp1000_rated60`" in report
    # section 4's declared claims, judged inside reproduce (quick: the 6 claims, no variants)
    assert "## The claims declared: held-out families, intervals, sensitivity" in report
    assert len(blob["declared"]) == 6 and "(declared)" in p.stdout
    assert (out / "declared" / "report.md").is_file()
    assert "within 1 LSB" in p.stdout
    s3 = blob["section3"]
    labels = [c["claim"].split(")")[0] + ")" for c in s3["claims"]]
    assert labels == ["(a1)", "(a2)", "(b)", "(c)", "(c')", "(d1)", "(d2)"]
    assert all(isinstance(c["holds"], bool) and c["evidence"] for c in s3["claims"])
    assert "## Section 3" in report and "| pick-up 4 kg | (21) SPR |" in report
    assert "(a2) with a non-SPR h" in p.stdout
    assert {"section3_pickup.png", "section3_waist_spr.png", "section3_gains_painting.png",
            "section3_gains_pickup.png"} <= {png.name for png in pngs}  # fmt: skip
    assert "### (b): the gain grid" in report and "lag floor" in report
    assert "| pick-up 4 kg | (21) SPR | " in report.split("### Adaptation")[1]
    # section 3's declared claims (quick: the 11 claims, no variants), the comparisons'
    # ratios judged with their intervals
    assert "### The claims declared" in report.split("## Section 3")[1]
    assert len(blob["declared3"]) == 11 and (out / "declared3" / "report.md").is_file()
    d3 = {r["name"].split(")")[0] + ")": r for r in blob["declared3"]}
    assert {"(a1)", "(a2)", "(b)", "(c)", "(c')", "(d1)", "(d2)"} <= set(d3)
    assert all(r["verdict"] in ("HOLDS", "FAILS", "UNDECIDED") for r in blob["declared3"])
    # the map's hypothesis declared: above and below the Nyquist frequency
    assert len(blob["declared_map"]) == 2 and (out / "declared_map" / "report.md").is_file()
    assert "The claims declared" in report.split("## Where the sampled laws hold")[1]


def _check_env_example(folder: Path, p: subprocess.CompletedProcess) -> None:
    assert "equals rimp-arm run: True" in p.stdout, p.stdout


# extra checks of what a command wrote, keyed by the command as the page shows it
CHECKS = {
    "rimp-arm reproduce --out out/reproduce": _check_reproduce,
    ".venv/bin/python benchmarks/env_example.py": _check_env_example,
}


def _slow(page: Path) -> bool:
    cmds = [c for b in runnable(page) if b.lang == "sh" for c in commands(b)]
    return any(re.search(p, c) for p in SLOW for c in cmds)


@pytest.mark.parametrize(
    "page",
    [pytest.param(p, marks=[pytest.mark.slow] if _slow(p) else [], id=str(p.relative_to(ROOT)))
     for p in PAGES],
)  # fmt: skip
def test_every_command_of_the_page_runs(page, tmp_path):
    ran = run_page(page, tmp_path)
    if not runnable(page):
        pytest.skip(f"{page.relative_to(ROOT)} shows no commands")
    assert ran


def test_declared_exceptions_match_commands():
    """Every QUICK, EXPECT, SLOW and CHECKS entry is about a command a page shows: a
    renamed or removed example cannot leave an exception behind."""
    cmds = [c for _, c in all_commands()]
    for pat, *_ in [*QUICK, *EXPECT]:
        assert any(re.search(pat, c) for c in cmds), f"no command matches {pat!r}"
    for pat in SLOW:
        assert any(re.search(pat, c) for c in cmds), f"no command matches {pat!r}"
    for cmd in CHECKS:
        assert cmd in cmds, f"no page shows `{cmd}`"


def test_readme_is_short_and_has_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    quick = text.split("## Quick start")[1].split("\n## ")[0]
    sh = [b for b in blocks(ROOT / "README.md") if b.lang == "sh"][0]
    assert sh.text in quick and commands(sh) == ["make demo", "make test"]


def test_command_parsing():
    """The parser itself, on a hand-made page (negative controls: a comment inside quotes
    is kept; a block written to a file is not run)."""
    page = ROOT / "tests" / "_docs_parse_fixture.md"
    page.write_text(
        "text\n\n```sh\nrimp-arm run x  # a comment\nrimp-arm sweep x --random 'a=choice(1,2)' \\\n"
        "  --out o   # more\n# only a comment\necho '# not a comment'\n```\n\n"
        "<!-- file: c.toml -->\n```toml\n[x]\n```\n\n```text\nnot run\n```\n"
    )
    try:
        bs = blocks(page)
        assert [b.lang for b in bs] == ["sh", "toml", "text"]
        assert bs[1].file == "c.toml" and bs[0].file is None
        assert commands(bs[0]) == [
            "rimp-arm run x",
            "rimp-arm sweep x --random 'a=choice(1,2)' --out o",
            "echo '# not a comment'",
        ]
        assert [b.lang for b in runnable(page)] == ["sh", "toml"]
    finally:
        page.unlink()
    want = "rimp-arm reproduce --quick --workers 2 --out d"
    assert quick_form("rimp-arm reproduce --out d") == want
    assert quick_form("rimp-arm reproduce --quick") == "rimp-arm reproduce --quick"
    assert quick_form("rimp-arm reproduce --section 4 --quick --out o") == (
        "rimp-arm reproduce --help"
    )
    assert expected("rimp-arm view out/x.rrd") == (1, "no display")
    assert expected("rimp-arm run x") == (0, None)


def test_the_site_builds_without_warnings(tmp_path):
    """`make docs`: MkDocs in strict mode (a broken link or anchor is an error), every page
    in the nav and every nav entry a page."""
    env = _env() | {"NO_MKDOCS_2_WARNING": "1"}
    p = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT, env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "WARNING" not in p.stderr, p.stderr
    nav = re.findall(r":\s*(\S+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), re.M)
    pages = {str(q.relative_to(ROOT / "docs")) for q in (ROOT / "docs").rglob("*.md")}
    assert set(nav) == pages
    assert (tmp_path / "commands" / "run" / "index.html").is_file()
