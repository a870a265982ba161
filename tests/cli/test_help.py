"""``--help`` stays cheap: the command table imports a command's module only for that command, and no parser
imports torch, MuJoCo or another heavy library (its handlers do, once the arguments parsed)."""

from __future__ import annotations

import json
import subprocess
import sys

from hrgl_bench.cli import COMMANDS, build_parser
from hrgl_bench.cli.bench import TARGETS

# What a ``--help`` must not load: each costs a tenth of a second to seconds (torch alone 2-3 s on 2 cores).
HEAVY = ("torch", "mujoco", "dm_control", "matplotlib", "scipy", "numba", "mcap")

# In a fresh interpreter: each argv's --help in turn, and after each the heavy modules loaded so far.
PROBE = """
import contextlib, io, json, sys
from hrgl_bench.cli import main
loaded = {}
for argv in json.loads(sys.argv[1]):
    with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):
        main(argv)
    assert "usage: hrgl-bench" in out.getvalue(), argv
    loaded[" ".join(argv)] = sorted(m for m in json.loads(sys.argv[2]) if m in sys.modules)
print(json.dumps(loaded))
"""


def _loaded_after(*argvs: list[str], watch: tuple[str, ...] = HEAVY) -> dict[str, list[str]]:
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(list(argvs)), json.dumps(list(watch))],
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout)


def every_help() -> list[list[str]]:
    return [["--help"]] + [[name, "--help"] for name in COMMANDS] + [["bench", target, "--help"] for target in TARGETS]


def test_the_top_level_help_imports_no_command_module():
    assert _loaded_after(["--help"], watch=("hrgl_bench.cli.runner", "hrgl_bench.cli.bench", *HEAVY)) == {
        "--help": []}


def test_run_help_imports_its_arguments_and_not_its_handler():
    assert _loaded_after(["run", "--help"], watch=("hrgl_bench.cli.runner", "hrgl_bench.cli.runner_handlers")) == {
        "run --help": ["hrgl_bench.cli.runner"]}


def test_no_help_imports_torch_mujoco_or_the_other_heavy_libraries():
    # One interpreter for all of them: a module one help loads would show against every later one too.
    loaded = _loaded_after(*every_help())
    assert {argv: modules for argv, modules in loaded.items() if modules} == {}


def test_the_whole_parser_has_every_command_and_bench_target():
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    assert list(commands) == list(COMMANDS)
    bench_targets = commands["bench"]._subparsers._group_actions[0].choices
    assert list(bench_targets) == list(TARGETS)
    args = parser.parse_args(["bench", "soak", "--maps", "urban", "--grid-steps", "5", "--mujoco-actions", "0"])
    assert (args.maps, args.grid_steps, args.mujoco_actions) == (("urban",), 5, 0)
    assert args.handler == "hrgl_bench.cli.bench_handlers:run_soak"


def test_a_bench_target_takes_only_its_own_options(capsys):
    parser = build_parser("bench")
    try:
        parser.parse_args(["bench", "env", "--frames", "3"])
    except SystemExit as exc:
        assert exc.code == 2
    else:
        raise AssertionError("bench env accepted render's --frames")
    assert "unrecognized arguments: --frames 3" in capsys.readouterr().err


def test_every_command_and_bench_target_has_a_description():
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    targets = commands["bench"]._subparsers._group_actions[0].choices
    missing = [name for name, sub in {**commands, **{f"bench {t}": p for t, p in targets.items()}}.items()
               if not sub.description]
    assert missing == []
    # The four that had none write more than their help line.
    for name in ("demo", "map", "inspect", "export-scene"):
        assert commands[name].description != COMMANDS[name].help, name
    assert "python -m mujoco.viewer --mjcf" in commands["export-scene"].description


def test_a_run_directory_is_named_run_everywhere_and_the_former_names_still_work(tmp_path):
    parser = build_parser()
    for argv in (["run", "--suite", "urban"], ["transfer", "--suite", "urban"],
                 ["render", "--suite", "urban", "--method", "greedy", "--out", "x.mp4"]):
        for option in ("--run", "--out") if argv[0] != "render" else ("--run",):
            assert parser.parse_args([*argv, option, str(tmp_path)]).run == tmp_path, (argv, option)
    # bench train's cProfile switch was --profile, which everywhere else is a training budget.
    assert parser.parse_args(["bench", "train", "--cprofile", "hrgl"]).cprofile == "hrgl"
    assert parser.parse_args(["bench", "train", "--profile", "hrgl"]).cprofile == "hrgl"


def test_run_refuses_transfer_options_it_would_ignore(capsys):
    from hrgl_bench.cli import main

    for argv, named in ((["--transfer-episodes", "3"], "--transfer-episodes is"),
                        (["--transfer-mode", "both", "--transfer-variants", "none"],
                         "--transfer-mode, --transfer-variants are"),
                        (["--transfer-mcap"], "--transfer-mcap is")):
        assert main(["run", "--suite", "urban", "--profile", "smoke", *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"hrgl-bench run: {named} read only by the transfer after the run" in err
    # With --video the MCAP switch is read (one log per method beside its video); episodes still are not.
    assert main(["run", "--suite", "urban", "--video", "--transfer-episodes", "3"]) == 2
    assert "--transfer-episodes is" in capsys.readouterr().err


def test_map_and_demo_run_without_torch(tmp_path):
    # They write through the atomic writer, whose module imports torch only for checkpoints.
    probe = ("import contextlib, io, sys\nfrom hrgl_bench.cli import main\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             f"    assert main(['map', 'urban', '--to-text', {str(tmp_path / 'u.txt')!r}]) == 0\n"
             f"    assert main(['demo', '--out', {str(tmp_path / 'd.png')!r}]) == 0\n"
             "print('torch' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "False" and (tmp_path / "u.txt").is_file() and (tmp_path / "d.png").is_file()
