"""A researcher's own method on fair ground, through the real command line: the two examples run beside a built-in
method on the smoke profile, appear as rows of the report with intervals, play the same final episodes as the
built-in rows, load back with ``eval``, and ``compare`` sets two runs side by side. Bad input is one line."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from hrgl_bench.cli import main
from tests.runner.helpers import ROOT, cli

pytestmark = pytest.mark.slow  # two tiny runs through fresh interpreters (about half a minute)

WALKER = "examples/nearest_target.py:NearestTarget"
LINEAR = "examples/linear_q.py:LinearQ"
ROW_WITH_INTERVALS = re.compile(r"^\| (?P<label>[^|]+) \| (?P<seeds>\d+) \|( [0-9.]+%? \[[0-9.]+, [0-9.]+\] \|){5}$")


@dataclass
class Runs:
    mine: Path
    other: Path
    proc: object


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Runs:
    root = tmp_path_factory.mktemp("own")
    mine, other = root / "mine", root / "other"
    # One worker process: the classes are loaded again there, from the jobs' bases, as on any run.
    proc = cli("run", "--suite", "urban", "--profile", "smoke", "--seeds", "2", "--methods", "greedy", "--method",
               WALKER, "--method", f"lq={LINEAR}", "--workers", "1", "--quiet", "--no-plots", "--run", str(mine))
    assert proc.returncode == 0, proc.stderr[-3000:]
    second = cli("run", "--suite", "urban", "--profile", "smoke", "--seeds", "2", "--methods", "random", "--method",
                 WALKER, "--workers", "0", "--quiet", "--no-plots", "--run", str(other))
    assert second.returncode == 0, second.stderr[-3000:]
    return Runs(mine, other, proc)


def table_rows(markdown: str) -> dict[str, str]:
    return {m.group("label"): line for line in markdown.splitlines() if (m := ROW_WITH_INTERVALS.match(line))}


def test_own_methods_are_rows_of_the_run_with_the_same_intervals(runs):
    rows = table_rows(runs.proc.stdout)
    assert set(rows) == {"Greedy frontier (reference ceiling)", "Nearest target (example)", "Linear Q (example)"}
    assert all(re.search(r"^\| [^|]+ \| 2 \|", row) for row in rows.values())
    with open(runs.mine / "report" / "urban.csv") as handle:
        report = {r["method"]: r for r in csv.DictReader(handle)}
    assert report["nearest-target"]["role"] == report["lq"]["role"] == "external"
    assert report["lq"]["base"] == f"{ROOT}/{LINEAR}"
    for row in report.values():
        assert float(row["coverage_ci_low"]) <= float(row["coverage_iqm"]) <= float(row["coverage_ci_high"])
    # The learner trained on the profile's budget and left a checkpoint; the scripted one did not train.
    learned = json.loads((runs.mine / "urban" / "lq" / "seed0" / "final.json").read_text())
    scripted = json.loads((runs.mine / "urban" / "nearest-target" / "seed0" / "final.json").read_text())
    assert learned["env_steps"] == 400 and learned["gradient_updates"] > 0 and scripted["env_steps"] == 0
    assert (runs.mine / "urban" / "lq" / "seed0" / "checkpoint.pt").exists()


def test_own_methods_play_the_same_final_episodes_as_the_built_in_ones(runs):
    def starts(method: str, seed: int) -> list[tuple[str, ...]]:
        with open(runs.mine / "urban" / method / f"seed{seed}" / "episodes.csv") as handle:
            return [(r["start_row"], r["start_col"], r["start_battery"]) for r in csv.DictReader(handle)]

    for seed in (0, 1):
        assert starts("greedy", seed) == starts("nearest-target", seed) == starts("lq", seed)
    assert starts("greedy", 0) != starts("greedy", 1)


def test_eval_scores_a_scripted_class_and_loads_a_learner_s_checkpoint_only_with_its_class(runs):
    code, out, err = run_main("eval", "--method", WALKER, "--suite", "urban", "--episodes", "2")
    assert code == 0 and out.startswith("Nearest target (example) on urban, 2 episodes: coverage "), err
    # Its progress on stderr, a line a tenth of the episodes (here each one), ending with all of them.
    assert err.splitlines()[-1] == "hrgl-bench eval: Nearest target (example) on urban: 2/2 episodes", err
    code, _, err = run_main("eval", "--method", WALKER, "--suite", "urban", "--episodes", "30")
    counts = [int(line.rsplit(": ", 1)[1].split("/")[0]) for line in err.splitlines()
              if line.startswith("hrgl-bench eval:")]
    # At most one line per tenth (episodes finish in lockstep batches, so a tenth may be skipped), all of them last.
    assert code == 0 and 5 <= len(counts) <= 10 and counts == sorted(set(counts)) and counts[-1] == 30, err
    assert len({k // 3 for k in counts}) == len(counts)
    checkpoint = str(runs.mine / "urban" / "lq" / "seed0" / "checkpoint.pt")
    code, out, err = run_main("eval", checkpoint, "--method", LINEAR, "--suite", "urban", "--episodes", "2")
    assert code == 0 and out.startswith("lq (seed 0) on urban, 2 episodes"), err
    code, _, err = run_main("eval", "--method", LINEAR, "--suite", "urban")
    assert code == 2 and "the class learns; give the checkpoint.pt" in err


def test_compare_sets_two_runs_side_by_side_with_each_run_s_own_cells(runs, tmp_path):
    out = tmp_path / "cmp"
    code, printed, err = run_main("compare", str(runs.mine), str(runs.other), "--labels", "A,B", "--out", str(out))
    assert code == 0, err
    cells = {}
    for line in printed.splitlines():
        parts = [p.strip() for p in line.strip("|").split("|")]
        if len(parts) == 8 and parts[1] in ("A", "B"):
            cells[(parts[0], parts[1])] = parts[2:]
    walker = "Nearest target (example)"
    assert set(cells) == {("Greedy frontier", "A"), (walker, "A"), (walker, "B"), ("Linear Q (example)", "A"),
                          ("Random", "B")}
    # Each cell is the one its run's own report printed.
    for label, run in (("Nearest target (example)", runs.mine), ("Random", runs.other)):
        own = table_rows((run / "report" / "urban.md").read_text())[label]
        side = "A" if run == runs.mine else "B"
        assert own.endswith(" | ".join(cells[(label, side)]) + " |")
    # Same seeds and task: the walker's rows of both runs are the same episodes, so the same numbers.
    assert cells[("Nearest target (example)", "A")] == cells[("Nearest target (example)", "B")]
    assert "Seeds 0, 1 ran in every run on the same task" in printed
    assert {p.name for p in out.iterdir()} == {"urban.md", "urban.csv", "urban.png", "compare.md"}
    assert (out / "urban.png").stat().st_size > 10_000


def test_compare_refuses_runs_on_different_tasks(runs, tmp_path):
    # A suite file of the same name whose episodes are shorter: the same seeds, other episodes.
    suites = tmp_path / "suites"
    suites.mkdir()
    (suites / "_shared.toml").write_text((ROOT / "suites" / "_shared.toml").read_text())
    (suites / "urban.toml").write_text((ROOT / "suites" / "urban.toml").read_text().replace("max_steps = 100",
                                                                                            "max_steps = 60"))
    third = tmp_path / "third"
    code, _, err = run_main("run", "--suite", str(suites / "urban.toml"), "--profile", "smoke", "--seeds", "1",
                            "--methods", "random", "--workers", "0", "--quiet", "--no-plots", "--run", str(third))
    assert code == 0, err
    code, _, err = run_main("compare", str(runs.other), str(third), "--out", str(tmp_path / "x"))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert ("suite 'urban', seed 0: the runs other and third ran on different tasks (task.max_steps: 100 in other, 60 "
            "in third)") in err


def run_main(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 2
    return code, out.getvalue(), err.getvalue()


BAD_CLASSES = {
    "noact.py": "class NoAct:\n    def begin_episodes(self, state, envs):\n        pass\n",
    "crash.py": ("import numpy as np\nclass Crash:\n    def __init__(self, context): pass\n"
                 "    def begin_episodes(self, state, envs): pass\n"
                 "    def act(self, obs, state, explore=False): raise KeyError('oops')\n"),
}


def test_bad_methods_are_one_line_naming_the_value(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written: every case fails before a run starts
    for name, text in BAD_CLASSES.items():
        (tmp_path / name).write_text(text)
    cases = {
        ("run", "--method", "nosuch_pkg.agent:Mine"): "--method nosuch_pkg.agent:Mine: no module named 'nosuch_pkg'",
        ("run", "--method", "missing.py:Mine"): f"--method missing.py:Mine: no such file {tmp_path}/missing.py",
        ("run", "--method", "noact.py:NoAct"): "--method noact.py:NoAct: class NoAct has no act method",
        ("run", "--method", "noact.py:Other"): "--method noact.py:Other: ",
        ("run", "--method", "crash.py:Crash"): "--method crash.py:Crash: act failed on one step of the suite's task: "
                                               "KeyError: 'oops' (",
        ("run", "--method", "greedy=noact.py:NoAct"): "class NoAct has no act method",
        ("run", "--method", "nosuch"): "--method nosuch: unknown method 'nosuch'",
        ("run", "--method", "two words=x.py:X"): "method name 'two words' may use letters",
        ("eval", "--method", "noact.py:NoAct"): "--method noact.py:NoAct: class NoAct has no act method",
        ("compare", str(tmp_path)): "compare needs at least two run directories",
        ("compare", str(tmp_path), str(tmp_path / "none")): "holds no run.json",
    }
    for argv, words in cases.items():
        full = [*argv, "--suite", "urban"] if argv[0] in ("run", "eval") else list(argv)
        code, _, err = run_main(*full)
        assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, code, err)
        assert words in err, (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(BAD_CLASSES)


def test_a_bad_method_through_a_fresh_interpreter_has_no_traceback():
    proc = cli("run", "--suite", "urban", "--profile", "smoke", "--method", "examples/nosuch.py:Mine")
    assert proc.returncode == 2 and proc.stderr.strip() == (
        f"hrgl-bench run: --method examples/nosuch.py:Mine: no such file {ROOT}/examples/nosuch.py")


def test_transfer_flies_your_own_methods_beside_the_built_in_ones(runs, tmp_path):
    import shutil

    run = shutil.copytree(runs.mine, tmp_path / "mine")  # the transfer's files stay out of the shared run
    code, out, err = run_main("transfer", "--suite", "urban", "--run", str(run), "--episodes", "1", "--variants",
                              "none", "--workers", "1")
    assert code == 0, err
    labels = {line.split("|")[1].strip() for line in out.splitlines() if line.startswith("| ")}
    # The scripted class is built again from its file, the learner loaded from its checkpoint with its class.
    assert {"Greedy frontier", "Nearest target (example)", "Linear Q (example)"} <= labels, out
