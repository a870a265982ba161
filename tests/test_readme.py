"""Every shell and Python block of the README runs as printed, at a tiny budget, in README order.

How the README's blocks are run (README "Tests" says the same):

* in one scratch directory that holds copies of ``suites/``, ``examples/`` and ``docs/maps/``, so the blocks'
  relative paths (``runs/urban-quick``, ``examples/linear_q.py``, ``docs/maps/...``) mean what they say and each
  block sees what the earlier ones wrote (the main job's run, your method's run, ...);
* **the tiny budget is the suites' copy, not the commands**: every profile of the copy's ``_shared.toml``
  (``smoke``, ``quick``, ``standard`` and ``paper``) is :data:`TINY_PROFILE`, a fifth of ``smoke`` with one seed,
  so ``--profile quick`` runs as printed and writes the directory it names, in seconds;
* ``hrgl-bench`` and ``.venv/bin/hrgl-bench`` are this interpreter's ``-m hrgl_bench.cli``; the main job's own
  command (in the heading of the main result) runs first, as ``bash scripts/main.sh`` would;
* a ```` ```toml ```` block whose first line names ``suites/<name>.toml`` is written there;
* ``cp -r SRC DST`` between relative paths is done in the scratch directory (a run copied so that a second transfer
  keeps its own tables); no other shell command is run;
* in a ```` ```bash ```` block with ``$ `` prompts, the lines after a command are its output: each must appear in
  what the command printed, in order (``...`` matches anything);
* a comment ``<!-- readme-test: skip: REASON -->`` right above a block skips it, and shows as a skip with its
  reason; at most :data:`MAX_SKIPS` blocks may be skipped;
* ``<!-- readme-test: COMMAND += OPTIONS; ... -->`` adds budget options to that subcommand in the block below
  (fewer transfer episodes, one method's rows), where the suites' budget cannot reach.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_SKIPS = 2
"""Blocks the test may skip: the set-up's (it installs a venv and runs for minutes) and the SB3 snippet's (its own
test runs it as printed, ``tests/integrations/test_sb3.py``)."""
TINY_PROFILE = """\
total_env_steps = 96
num_envs = 4
eval_every = 96
eval_episodes = 1
eval_envs = 1
final_episodes = 1
seeds = 1
learner = { learning_starts = 16, train_every = 8 }
hierarchy = { pretrain_low_steps = 48, high = { learning_starts = 8 }, adjacency = { pretrain_after_steps = 48, \
pretrain_epochs = 1, retrain_every_steps = 48, retrain_epochs = 1, pairs_per_epoch = 64 }, \
landmarks = { refresh_every = 48 } }
"""
"""Every profile's budget in the test's copy of the suites: every code path of a job, in a second or two."""
PROFILES = ("smoke", "quick", "standard", "paper")
COMMAND_TIMEOUT_S = 300

pytestmark = pytest.mark.slow


@dataclass
class Block:
    line: int
    """The line of its opening fence."""
    language: str
    text: str
    skip: str | None = None
    added: dict[str, list[str]] = field(default_factory=dict)
    """Subcommand -> options the test adds to it (the marker's ``COMMAND += OPTIONS``)."""

    @property
    def name(self) -> str:
        return f"README.md:{self.line} {self.language}"


MARKER = re.compile(r"<!--\s*readme-test:\s*(.*?)\s*-->")


def _marker(block: Block, text: str) -> None:
    if text.startswith("skip:"):
        block.skip = text.removeprefix("skip:").strip()
        return
    for part in text.split(";"):
        command, sep, options = part.partition("+=")
        if not sep:
            raise ValueError(f"README.md:{block.line}: readme-test marker {part!r} is neither skip: nor COMMAND += ...")
        block.added[command.strip()] = shlex.split(options)


def readme_blocks(text: str) -> list[Block]:
    """The fenced bash, python and toml blocks, each with the marker right above it, if any."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        fence = re.fullmatch(r"```(\w*)\s*", lines[i])
        if fence is None:
            i += 1
            continue
        end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
        if fence.group(1) in ("bash", "python", "toml"):
            block = Block(i + 1, fence.group(1), "\n".join(lines[i + 1:end]) + "\n")
            above = MARKER.fullmatch(lines[i - 1].strip()) if i else None
            if above:
                _marker(block, above.group(1))
            blocks.append(block)
        i = end + 1
    return blocks


def main_job_command(text: str) -> str:
    """The main job's command as its heading prints it: ``## The main result: ... (= `hrgl-bench run ...`)``."""
    heading = next(line for line in text.splitlines() if line.startswith("## The main result"))
    return re.search(r"\(= `([^`]+)`\)", heading).group(1)


def tiny_shared_toml(text: str) -> str:
    """``_shared.toml`` with every profile's budget :data:`TINY_PROFILE`, and no large-map profile of its own."""
    out = []
    for section in re.split(r"(?m)^(?=\[)", text):
        header = re.match(r"\[([^\]]+)\]", section)
        name = header.group(1) if header else ""
        if name.startswith("scale.large.profiles."):
            continue
        if name.startswith("profiles.") and name.removeprefix("profiles.") in PROFILES:
            section = f"[{name}]\n{TINY_PROFILE}\n"
        out.append(section)
    return "".join(out)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("readme")
    shutil.copytree(ROOT / "suites", ws / "suites")
    shutil.copytree(ROOT / "examples", ws / "examples")
    shutil.copytree(ROOT / "docs" / "maps", ws / "docs" / "maps")
    shared = ws / "suites" / "_shared.toml"
    shared.write_text(tiny_shared_toml(shared.read_text(encoding="utf-8")), encoding="utf-8")
    code, output = run_command(shlex.split(main_job_command(README.read_text(encoding="utf-8"))), ws, {})
    assert code == 0, f"the main job's command failed:\n{output}"
    return ws


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("HRGL_BENCH_SUITES", None)  # ./suites (the copy) is where names are looked up first
    env.setdefault("MUJOCO_GL", "egl")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def copy_in_workspace(words: list[str], cwd: Path) -> tuple[int, str]:
    """``cp -r SRC DST``, both relative paths inside ``cwd`` (a run directory copied to keep a second set of tables)."""
    if len(words) != 4 or words[1] != "-r" or any(Path(w).is_absolute() or ".." in Path(w).parts for w in words[2:]):
        raise AssertionError(f"a README cp the test does not run (only cp -r SRC DST, relative): {shlex.join(words)}")
    source, target = cwd / words[2], cwd / words[3]
    if not source.is_dir() or target.exists():
        return 1, f"cp: {words[2]} is not a directory or {words[3]} exists"
    shutil.copytree(source, target)
    return 0, ""


def run_command(words: list[str], cwd: Path, added: dict[str, list[str]]) -> tuple[int, str]:
    """One README command (its words), run in ``cwd``; returns its exit status and what it printed."""
    if words[0] == "cp":
        return copy_in_workspace(words, cwd)
    if words[0] not in ("hrgl-bench", ".venv/bin/hrgl-bench"):
        raise AssertionError(f"a README command the test does not know how to run: {shlex.join(words)}")
    args = words[1:]
    subcommand = args[0] if args else ""
    argv = [sys.executable, "-m", "hrgl_bench.cli", *args, *added.get(subcommand, [])]
    # One stream, unbuffered: the order a terminal shows (a map's import warning before the lines after it).
    proc = subprocess.run(argv, cwd=cwd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=COMMAND_TIMEOUT_S)
    return proc.returncode, proc.stdout


def shell_commands(text: str) -> list[tuple[list[str], list[str]]]:
    """A bash block's commands (continuations joined, comments dropped), each with the output printed under it."""
    commands: list[tuple[list[str], list[str]]] = []
    prompted = any(line.startswith("$ ") for line in text.splitlines())
    pending = ""
    for line in text.splitlines():
        if prompted and not line.startswith("$ "):
            if commands and line.strip():
                commands[-1][1].append(line)
            continue
        line = line.removeprefix("$ ") if prompted else line
        pending += line.rstrip("\\").rstrip() + " " if line.rstrip().endswith("\\") else line
        if not line.rstrip().endswith("\\"):
            words = shlex.split(pending, comments=True)
            if words:
                commands.append((words, []))
            pending = ""
    return commands


def _printed(expected: list[str], output: str) -> None:
    """Each expected line appears in ``output``, in order; ``...`` matches anything."""
    lines, at = output.splitlines(), 0
    for want in expected:
        pattern = re.compile(".*".join(re.escape(part) for part in want.strip().split("...")))
        found = next((i for i in range(at, len(lines)) if pattern.fullmatch(lines[i].strip())), None)
        assert found is not None, f"the README says it prints {want!r}; it printed:\n{output}"
        at = found + 1


BLOCKS = readme_blocks(README.read_text(encoding="utf-8"))


def test_the_readme_has_blocks_and_skips_few():
    assert len(BLOCKS) >= 10
    skipped = [b.name for b in BLOCKS if b.skip]
    assert len(skipped) <= MAX_SKIPS, f"more README blocks skipped than {MAX_SKIPS}: {skipped}"


def test_the_tiny_shared_toml_sets_every_profile_to_the_smoke_budget():
    import tomllib

    shared = tomllib.loads(tiny_shared_toml((ROOT / "suites" / "_shared.toml").read_text(encoding="utf-8")))
    tiny = tomllib.loads(TINY_PROFILE)
    assert tiny["seeds"] == 1 and tiny["total_env_steps"] < 100
    for name in PROFILES:
        assert shared["profiles"][name] == tiny, name
    assert "profiles" not in shared["scale"]["large"]


@pytest.mark.parametrize("block", BLOCKS, ids=[b.name for b in BLOCKS])
def test_readme_block_runs_as_printed(block: Block, workspace: Path, monkeypatch):
    if block.skip:
        pytest.skip(f"{block.name}: {block.skip}")
    if block.language == "toml":
        first = block.text.splitlines()[0]
        target = re.match(r"#\s*(suites/[\w.-]+\.toml)", first)
        assert target, f"{block.name}: a toml block's first line names the file it is, got {first!r}"
        (workspace / target.group(1)).write_text(block.text, encoding="utf-8")
        return
    if block.language == "python":
        monkeypatch.chdir(workspace)
        exec(compile(block.text, block.name, "exec"), {"__name__": "__readme__"})
        return
    for words, expected in shell_commands(block.text):
        code, output = run_command(words, workspace, block.added)
        assert code == 0, f"{block.name}: {shlex.join(words)} exited {code}:\n{output}"
        _printed(expected, output)


def inline_invocations(text: str) -> list[str]:
    """The README's inline ``hrgl-bench ...`` code spans outside its blocks that invoke a command with arguments
    (a span naming a command alone, ``hrgl-bench run``, is a name; ``...`` or ``a|b`` spans are patterns)."""
    prose = re.sub(r"```.*?```", "", text, flags=re.S).replace("\n", " ")
    spans = re.findall(r"`([^`]+)`", prose)
    return [span for span in spans if re.match(r"(\.venv/bin/)?hrgl-bench \S+ \S", span)
            and "|" not in span and "..." not in span and not span.split()[1].endswith(":")]


def test_every_inline_command_of_the_readme_parses():
    # The blocks run; the commands quoted in the prose at least name real commands and options.
    from hrgl_bench.cli import build_parser

    commands = inline_invocations(README.read_text(encoding="utf-8"))
    assert len(commands) >= 20
    parser = build_parser()
    refused = []
    for command in commands:
        try:
            parser.parse_args(shlex.split(command)[1:])
        except SystemExit as exc:
            if exc.code:
                refused.append(command)
    assert refused == []


def test_the_readme_cp_copies_inside_the_workspace_only(tmp_path):
    (tmp_path / "runs" / "a").mkdir(parents=True)
    (tmp_path / "runs" / "a" / "run.json").write_text("{}", encoding="utf-8")
    assert run_command(["cp", "-r", "runs/a", "runs/b"], tmp_path, {}) == (0, "")
    assert (tmp_path / "runs" / "b" / "run.json").read_text(encoding="utf-8") == "{}"
    assert run_command(["cp", "-r", "runs/a", "runs/b"], tmp_path, {})[0] == 1  # the target exists
    assert run_command(["cp", "-r", "runs/missing", "runs/c"], tmp_path, {})[0] == 1
    for words in (["cp", "runs/a", "runs/d"], ["cp", "-r", "/etc", "runs/e"], ["cp", "-r", "../x", "runs/f"]):
        with pytest.raises(AssertionError, match="cp the test does not run"):
            run_command(words, tmp_path, {})
