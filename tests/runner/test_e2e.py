"""End to end: `hrgl-bench run` on two suites x all methods x 2 seeds, its tables, files and commands."""

from __future__ import annotations

import csv
import io
import json
import shutil

import pytest

from hrgl_bench import __version__
from hrgl_bench.agents.registry import LEARNED
from hrgl_bench.cli import build_parser
from hrgl_bench.experiment.job import CheckpointLayoutError
from hrgl_bench.runner.catalog import evaluate_checkpoint
from hrgl_bench.runner.suites import load_suite
from tests.runner.helpers import ROOT, cli

pytestmark = pytest.mark.slow  # end-to-end runs: -m "not slow" leaves them out

SUITES = ("urban", "mahan")
JOB_FILES = {"config.json", "curve.json", "curve.csv", "final.json", "trajectory.json", "episodes.csv", "COMPLETE"}


def methods_of(suite: str) -> dict[str, str]:
    return {m.name: m.label for m in load_suite(ROOT / "suites" / f"{suite}.toml").methods.values()}


def suite_section(text: str, suite: str) -> str:
    """The section of printed Markdown for one suite."""
    start = text.index(f"### {suite}:")
    end = text.find("\n### ", start + 1)
    return text[start:] if end < 0 else text[start:end + 1]


def markdown_table(text: str, suite: str) -> str:
    """The suite's section up to its mechanism diagnostics: the results table and its notes."""
    section = suite_section(text, suite)
    return section.split("\nMechanism diagnostics", 1)[0]


def diagnostics_rows(text: str, suite: str) -> list[str]:
    """The rows of the suite's mechanism diagnostics table."""
    section = suite_section(text, suite).split("\nMechanism diagnostics", 1)[1]
    return [line for line in section.splitlines()
            if line.startswith("| ") and not line.startswith(("| Method", "|---"))]


def test_run_succeeds(smoke_run):
    assert smoke_run.proc.returncode == 0, smoke_run.proc.stderr[-3000:]
    jobs = 2 * sum(len(methods_of(suite)) for suite in SUITES)  # 2 seeds of every method: 32 with sb3
    assert f"{jobs} jobs to run, 0 already complete" in smoke_run.proc.stderr


@pytest.mark.parametrize("suite,milestone,max_steps", [("urban", "65%", 100), ("mahan", "55%", 350)])
def test_printed_table(smoke_run, suite, milestone, max_steps):
    table = markdown_table(smoke_run.proc.stdout, suite)
    assert (f"| Method | Seeds | Final coverage | Landed | Crashed | Arrival at {milestone} | Steps to {milestone} |"
            in table)
    assert "With fewer than 4 seeds the interquartile mean trims nothing and is the plain mean" in table
    rows = [line for line in table.splitlines() if line.startswith("| ") and not line.startswith("| Method")]
    assert len(rows) == len(methods_of(suite)) == 8  # 7 and the sb3 row
    for label in methods_of(suite).values():
        assert any(row.startswith(f"| {label}") for row in rows), label
    # Hierarchical methods first, then the reference rows.
    assert [r.split(" |")[0][2:] for r in rows[:3]] == ["HRL", "ACHMP", "HRGL"]
    assert sum("(reference ceiling)" in row for row in rows) == 1
    ceiling = next(row for row in rows if "(reference ceiling)" in row)
    assert ceiling.startswith(("| Greedy frontier", "| Boustrophedon"))
    assert all("| 2 |" in row for row in rows)
    assert f"counts as the max steps ({max_steps})" in table
    assert "interquartile mean over seeds [95% stratified-bootstrap CI]" in table
    paper = {"urban": "Paper (Table 1): HRGL 87.5% final coverage, 29 steps to 65%.",
             "mahan": "HRL 58.2% final coverage, 65.0% arrival at 55%"}[suite]
    assert paper in table
    if suite == "mahan":
        assert "ACHMP 100.0% arrival at 55%, 191 steps to 55%" in table
        assert "HRGL 100.0% arrival at 55%, 99 steps to 55%" in table


@pytest.mark.parametrize("suite", SUITES)
def test_printed_diagnostics_cover_the_hierarchical_methods(smoke_run, suite):
    rows = diagnostics_rows(smoke_run.proc.stdout, suite)
    assert [r.split(" |")[0][2:] for r in rows] == ["HRL", "ACHMP", "HRGL"]
    section = suite_section(smoke_run.proc.stdout, suite).split("\nMechanism diagnostics", 1)[1]
    header = next(line for line in section.splitlines() if line.startswith("| Method | Seeds |"))
    assert "L_TD" in header and "Subgoal dist." in header and "Option len." in header and "Arrival" in header
    if suite == "urban":  # Mahan's smoke budget ends before an episode does, so psi never trains there
        assert "ψ acc." in header and "L_adj" in header and "Hops" in header


@pytest.mark.parametrize("suite", SUITES)
def test_job_directories(smoke_run, suite):
    for method in methods_of(suite):
        for seed in (0, 1):
            root = smoke_run.out / suite / method / f"seed{seed}"
            files = {p.name for p in root.iterdir()}
            expected = JOB_FILES | ({"checkpoint.pt"} if load_suite(ROOT / "suites" / f"{suite}.toml")
                                    .methods[method].base in LEARNED else set())
            assert files == expected, root
            config = json.loads((root / "config.json").read_text())
            assert config["hrgl_bench_version"] == __version__
            assert "git_commit" in config
            assert config["job"]["task"]["milestones"] == [0.65 if suite == "urban" else 0.55]
            curve = json.loads((root / "curve.json").read_text())
            assert len(curve) >= 2 and curve[0]["env_steps"] == 0
            milestone = "0.65" if suite == "urban" else "0.55"
            assert {"coverage", f"arrival_{milestone}", f"steps_to_{milestone}"} <= set(curve[-1])
            rows = list(csv.DictReader(io.StringIO((root / "curve.csv").read_text())))
            assert len(rows) == len(curve)
            final = json.loads((root / "final.json").read_text())
            assert 0.0 <= final["final"]["coverage"] <= 1.0
            marker = json.loads((root / "COMPLETE").read_text())
            assert set(marker["files"]) == files - {"COMPLETE"}


def episodes_of(out, suite: str, method: str, seed: int) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO((out / suite / method / f"seed{seed}" / "episodes.csv").read_text())))


@pytest.mark.parametrize("suite", SUITES)
def test_episode_files_recompute_the_final_metrics_and_pair_methods(smoke_run, suite):
    milestone = "0.65" if suite == "urban" else "0.55"
    for method in methods_of(suite):
        for seed in (0, 1):
            rows = episodes_of(smoke_run.out, suite, method, seed)
            final = json.loads((smoke_run.out / suite / method / f"seed{seed}" / "final.json").read_text())["final"]
            assert len(rows) >= 1
            coverage = sum(float(r["coverage"]) for r in rows) / len(rows)
            landed = sum(r["landed"] == "True" for r in rows) / len(rows)
            assert coverage == pytest.approx(final["coverage"]) and landed == pytest.approx(final["landed"])
            assert {int(r["seed"]) for r in rows} == {seed} and f"steps_to_{milestone}" in rows[0]
    # Paired across methods (the same starts and batteries for one seed), different across seeds.
    starts = {m: [(r["start_row"], r["start_col"], r["start_battery"]) for r in episodes_of(smoke_run.out, suite, m, 0)]
              for m in ("hrl", "greedy", "random")}
    assert starts["hrl"] == starts["greedy"] == starts["random"]
    other = [(r["start_row"], r["start_col"], r["start_battery"]) for r in episodes_of(smoke_run.out, suite, "hrl", 1)]
    assert other != starts["hrl"]


def test_report_files(smoke_run):
    report = smoke_run.out / "report"
    for suite in SUITES:
        data = json.loads((report / f"{suite}.json").read_text())
        assert data["suite"] == suite and data["profile"] == "smoke"
        assert len(data["rows"]) == len(methods_of(suite))
        for row in data["rows"]:
            for metric in row["metrics"].values():
                assert metric["ci_low"] <= metric["iqm"] <= metric["ci_high"]
                assert len(metric["values"]) == 2
        rows = list(csv.DictReader(io.StringIO((report / f"{suite}.csv").read_text())))
        assert [r["method"] for r in rows] == [r["method"] for r in data["rows"]]
        assert sum(r["reference_ceiling"] == "True" for r in rows) == 1
        assert (report / f"{suite}.md").read_text().strip() == suite_section(smoke_run.proc.stdout, suite).strip()
    assert (report / "tables.md").exists()
    manifest = json.loads((smoke_run.out / "run.json").read_text())
    assert manifest["profile"] == "smoke" and manifest["suites"] == ["mahan", "urban"]


@pytest.mark.parametrize("suite", SUITES)
def test_plots(smoke_run, suite):
    plots = smoke_run.out / "plots" / suite
    milestone = "0.65" if suite == "urban" else "0.55"
    for name in ("curve-coverage.png", f"curve-arrival_{milestone}.png", f"curve-steps_to_{milestone}.png",
                 "trajectories.png"):
        assert (plots / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert {p.stem for p in (plots / "trajectories").glob("*.png")} == set(methods_of(suite))


def test_report_command_rebuilds_the_same_tables_from_anywhere(smoke_run, tmp_path):
    copy = tmp_path / "copied-run"
    shutil.copytree(smoke_run.out, copy)
    shutil.rmtree(copy / "report")
    proc = cli("report", str(copy), "--no-plots", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for suite in SUITES:
        assert markdown_table(proc.stdout, suite) == markdown_table(smoke_run.proc.stdout, suite)
    proc = cli("report", str(copy), "--suite", "urban", "--no-plots", cwd=tmp_path)
    assert "### urban:" in proc.stdout and "### mahan:" not in proc.stdout


def test_resume_of_a_complete_run_runs_nothing(smoke_run):
    proc = cli("run", "--suite", "urban,mahan", "--profile", "smoke", "--seeds", "2", "--quiet", "--no-plots",
               "--run", str(smoke_run.out), "--resume")
    assert proc.returncode == 0, proc.stderr
    jobs = 2 * sum(len(methods_of(suite)) for suite in SUITES)
    assert f"0 jobs to run, {jobs} already complete" in proc.stderr
    assert proc.stdout == smoke_run.proc.stdout


def test_existing_output_needs_resume(smoke_run):
    proc = cli("run", "--suite", "urban", "--profile", "smoke", "--seeds", "2", "--run", str(smoke_run.out))
    assert proc.returncode == 2
    assert "already holds a run; pass --resume" in proc.stderr


def test_resume_with_another_profile_is_refused(smoke_run):
    proc = cli("run", "--suite", "urban", "--profile", "quick", "--run", str(smoke_run.out), "--resume")
    assert proc.returncode == 2
    assert "was run with --profile smoke, not quick" in proc.stderr


def test_resume_with_another_configuration_is_refused(smoke_run, tmp_path):
    # The smoke budget lives in the shared layer: change it in a copy beside a copy of the suite.
    shared = (ROOT / "suites" / "_shared.toml").read_text()
    assert "total_env_steps = 400\n" in shared
    (tmp_path / "_shared.toml").write_text(shared.replace("total_env_steps = 400\n", "total_env_steps = 500\n", 1))
    changed = tmp_path / "urban.toml"
    changed.write_text((ROOT / "suites" / "urban.toml").read_text())
    proc = cli("run", "--suite", str(changed), "--profile", "smoke", "--seeds", "2", "--run", str(smoke_run.out),
               "--resume")
    assert proc.returncode == 2
    assert "holds a job with another configuration (train.total_env_steps: 400 in the directory, 500 now)" \
        in proc.stderr


def test_eval_command(smoke_run, tmp_path):
    checkpoint = smoke_run.out / "urban" / "hrgl" / "seed0" / "checkpoint.pt"
    out = tmp_path / "eval.json"
    proc = cli("eval", str(checkpoint), "--suite", "urban", "--episodes", "2", "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "hrgl (seed 0) on urban, 2 episodes: coverage" in proc.stdout
    assert "coverage" in json.loads(out.read_text())["urban"]


def test_eval_refuses_a_checkpoint_of_another_layout(smoke_run):
    checkpoint = smoke_run.out / "urban" / "hrgl" / "seed0" / "checkpoint.pt"
    with pytest.raises(CheckpointLayoutError, match="checkpoint does not fit the task"):
        evaluate_checkpoint(checkpoint, load_suite(ROOT / "suites" / "mahan.toml"), 1, 0, io.StringIO())


def test_list_command():
    proc = cli("list")
    assert proc.returncode == 0
    # Each profile's own seed count (standard sets 10), and greedy described as it plans.
    assert "quick 10000 x 5, standard 50000 x 10" in proc.stdout
    assert "most uncovered targets per step of travel" in proc.stdout
    for name in ("urban", "industrial", "mahan", "metropolis", "generalisation", "urban-lambda", "mahan-landmarks"):
        assert f"  {name} " in proc.stdout
    assert "INVALID" not in proc.stdout
    for word in ("hrl", "achmp", "hrgl", "flat", "greedy", "boustrophedon", "random", "smoke", "quick", "paper"):
        assert word in proc.stdout


def test_help_documents_every_option():
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    run_help = commands["run"].format_help()
    for option in ("--suite", "--methods", "--seeds", "--profile", "--workers", "--threads", "--run", "--resume",
                   "--executor", "--quiet", "--no-plots"):
        assert option in run_help
    for name in ("run", "report", "list", "eval", "demo", "bench"):
        sub = commands[name]
        for action in sub._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help"
