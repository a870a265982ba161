"""``--help`` stays cheap: the command table imports a command's module only for that command, and no parser
imports torch (its handlers do, once the arguments parsed)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hrgl_bench.cli import COMMANDS, build_parser
from hrgl_bench.cli.bench import TARGETS

# In a fresh interpreter: each argv's --help in turn, and after each the heavy modules loaded so far.
PROBE = """
import contextlib, io, json, sys
from hrgl_bench.cli import main
loaded = {}
for argv in json.loads(sys.argv[1]):
    with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):
        main(argv)
    assert "usage: hrgl-bench" in out.getvalue(), argv
    loaded[" ".join(argv)] = sorted(m for m in ("torch", "hrgl_bench.cli.runner", "hrgl_bench.cli.bench")
                                    if m in sys.modules)
print(json.dumps(loaded))
"""


def _loaded_after(*argvs: list[str]) -> dict[str, list[str]]:
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(list(argvs))], capture_output=True, text=True,
                          check=True)
    return json.loads(proc.stdout)


# Their parsers read the run profiles (``--profile``), and runner/profiles.py imports TrainConfig from
# experiment/train.py, which imports torch (through methods.build_agent) since the step loop moved there.
PROFILE_COMMANDS = ("run", "report", "list", "eval", "transfer", "render")


def test_help_imports_no_command_module_nor_torch():
    assert _loaded_after(["--help"]) == {"--help": []}


@pytest.mark.xfail(strict=True, reason="runner/profiles.py -> experiment/train.py -> torch; TrainConfig needs a "
                                       "torch-free home for `run --help` to stay cheap")
def test_run_help_does_not_import_torch():
    # run's help imports run's arguments, not its handler.
    assert _loaded_after(["run", "--help"]) == {"run --help": ["hrgl_bench.cli.runner"]}


def test_no_other_command_or_bench_target_help_imports_torch():
    argvs = [[name, "--help"] for name in COMMANDS if name not in PROFILE_COMMANDS]
    argvs += [["bench", target, "--help"] for target in TARGETS]
    loaded = _loaded_after(*argvs)
    assert [argv for argv, modules in loaded.items() if "torch" in modules] == []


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
