"""Every command, every bad argument: one line on stderr, exit status 2 (user input) or 3 (environment), never a
traceback. Runs ``hrgl_bench.cli.main`` in-process (a fresh interpreter per case would cost minutes)."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from hrgl_bench.cli import main

# Map files that must each be refused with a message naming the file (every kind of bad map through demo --map).
BAD_MAPS = {
    "empty.txt": "",
    "no_landing.txt": "....\n.TT.\n",
    "no_targets.txt": "L...\n....\n",
    "bad_char.txt": "L..T\n..?.\n",
    "ragged.txt": "L..T\n..\n",
    "landing_boxed_in.txt": "L#T\n###\n",
    "unseeable.txt": "L.#T\n..##\n",
    "bad_header.txt": "name tiny\n---\nL..T\n",
    "binary.txt": "\x00\x01\x02\xff",
}


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bad")
    made: dict[str, Path] = {}
    for name, text in BAD_MAPS.items():
        path = root / name
        path.write_bytes(text.encode("latin-1"))
        made[name] = path
    made["latin1.txt"] = root / "latin1.txt"
    made["latin1.txt"].write_bytes(b"L..T\xe9\n")
    made["garbage.pt"] = root / "garbage.pt"
    made["garbage.pt"].write_bytes(b"not a checkpoint at all" * 20)
    made["empty.pt"] = root / "empty.pt"
    made["empty.pt"].write_bytes(b"")
    good = root / "good.pt"
    torch.save({"weights": torch.zeros(3)}, good)
    made["truncated.pt"] = root / "truncated.pt"
    made["truncated.pt"].write_bytes(good.read_bytes()[:100])
    made["foreign.pt"] = good
    made["dir"] = root / "a-directory"
    made["dir"].mkdir()
    made["eight.mcap"] = root / "eight.mcap"
    made["eight.mcap"].write_bytes(b"\x89MCAP0\r\n")
    made["garbage.mcap"] = root / "garbage.mcap"
    made["garbage.mcap"].write_bytes(np.random.default_rng(0).bytes(4096))
    made["a-file"] = root / "a-file"
    made["a-file"].write_text("a file, not a directory")
    made["notrun"] = root / "not-a-run"
    made["notrun"].mkdir()
    (made["notrun"] / "x").write_text("x")
    made["badmanifest"] = root / "bad-manifest"
    made["badmanifest"].mkdir()
    (made["badmanifest"] / "run.json").write_text("{not json")
    made["badsuite"] = root / "bad-suite"
    (made["badsuite"] / "urban").mkdir(parents=True)
    (made["badsuite"] / "run.json").write_text(json.dumps({"format": "hrgl-bench-run", "suites": ["urban"]}))
    (made["badsuite"] / "urban" / "suite.json").write_text("{broken")
    made["badsuites"] = root / "bad-suites"
    made["badsuites"].mkdir()
    (made["badsuites"] / "run.json").write_text(json.dumps({"format": "hrgl-bench-run", "suites": "urban"}))
    made["suite.toml"] = root / "bad.toml"
    made["suite.toml"].write_text("[suite]\nname = 3\n")
    made["out"] = root / "out"
    return made


def _cases(f: dict[str, Path]) -> list[tuple[str, list[str]]]:
    cases = [
        # top level
        ("no command", []),
        ("unknown command", ["nosuch"]),
        ("list with an argument", ["list", "extra"]),
        # eval
        ("eval garbage", ["eval", str(f["garbage.pt"]), "--suite", "urban"]),
        ("eval empty", ["eval", str(f["empty.pt"]), "--suite", "urban"]),
        ("eval truncated", ["eval", str(f["truncated.pt"]), "--suite", "urban"]),
        ("eval foreign", ["eval", str(f["foreign.pt"]), "--suite", "urban"]),
        ("eval directory", ["eval", str(f["dir"]), "--suite", "urban"]),
        ("eval missing", ["eval", str(f["dir"] / "none.pt"), "--suite", "urban"]),
        ("eval unknown suite", ["eval", str(f["garbage.pt"]), "--suite", "nosuch"]),
        ("eval bad suite file", ["eval", str(f["garbage.pt"]), "--suite", str(f["suite.toml"])]),
        ("eval episodes 0", ["eval", str(f["garbage.pt"]), "--suite", "urban", "--episodes", "0"]),
        ("eval episodes abc", ["eval", str(f["garbage.pt"]), "--suite", "urban", "--episodes", "abc"]),
        # demo
        ("demo unknown map", ["demo", "--map", "nosuch"]),
        ("demo unknown policy", ["demo", "--policy", "nosuch"]),
        ("demo negative seed", ["demo", "--seed", "-1"]),
        ("demo seed abc", ["demo", "--seed", "abc"]),
        ("demo map directory", ["demo", "--map", str(f["dir"])]),
        ("demo map missing file", ["demo", "--map", str(f["dir"] / "none.txt")]),
        ("demo map latin-1", ["demo", "--map", str(f["latin1.txt"])]),
        ("demo out into a file", ["demo", "--out", str(f["a-file"] / "x.png")]),
        ("demo out is a directory", ["demo", "--out", str(f["dir"])]),
        # bench
        ("bench sizes abc", ["bench", "env", "--sizes", "abc"]),
        ("bench sizes 0", ["bench", "env", "--sizes", "0"]),
        ("bench sizes empty item", ["bench", "env", "--sizes", "1,,2"]),
        ("bench maps nosuch", ["bench", "env", "--maps", "nosuch"]),
        ("bench maps empty item", ["bench", "env", "--maps", "urban,"]),
        ("bench seconds -1", ["bench", "env", "--seconds", "-1"]),
        ("bench seconds 0", ["bench", "env", "--seconds", "0"]),
        ("bench seconds nan", ["bench", "env", "--seconds", "nan"]),
        ("bench seconds inf", ["bench", "env", "--seconds", "inf"]),
        ("bench unknown target", ["bench", "nosuch"]),
        ("bench train unknown method", ["bench", "train", "--methods", "flat,nosuch"]),
        ("bench train env-steps 0", ["bench", "train", "--env-steps", "0"]),
        ("bench quadrotor control-period 0", ["bench", "quadrotor", "--control-period", "0"]),
        ("bench quadrotor maps nosuch", ["bench", "quadrotor", "--maps", "nosuch"]),
        ("bench render width 0", ["bench", "render", "--width", "0"]),
        ("bench mcap steps -5", ["bench", "mcap", "--steps", "-5"]),
        ("bench soak grid-steps 0", ["bench", "soak", "--grid-steps", "0"]),
        ("bench soak maps nosuch", ["bench", "soak", "--maps", "nosuch"]),
        # export-scene
        ("export-scene to a file", ["export-scene", "urban", str(f["a-file"])]),
        ("export-scene unknown map", ["export-scene", "nosuch", str(f["out"])]),
        ("export-scene bad map", ["export-scene", str(f["bad_char.txt"]), str(f["out"])]),
        # map
        ("map unknown map", ["map", "nosuch"]),
        ("map directory", ["map", str(f["dir"])]),
        ("map missing png", ["map", str(f["dir"] / "none.png")]),
        ("map bad map", ["map", str(f["bad_char.txt"])]),
        ("map battery abc", ["map", "urban", "--battery", "abc"]),
        ("map start one number", ["map", "urban", "--start", "3"]),
        ("map start off the map", ["map", "urban", "--start", "99,99"]),
        ("map sensor -1", ["map", "urban", "--sensor-half-size", "-1"]),
        ("map sensor huge", ["map", "urban", "--sensor-half-size", "100"]),
        ("map to-text into a file", ["map", "urban", "--to-text", str(f["a-file"] / "x.txt")]),
        # inspect
        ("inspect 8-byte file", ["inspect", str(f["eight.mcap"])]),
        ("inspect garbage", ["inspect", str(f["garbage.mcap"])]),
        ("inspect missing", ["inspect", str(f["dir"] / "none.mcap")]),
        ("inspect directory", ["inspect", str(f["dir"])]),
        # report
        ("report missing dir", ["report", str(f["dir"] / "none")]),
        ("report not a run", ["report", str(f["notrun"])]),
        ("report a file", ["report", str(f["a-file"])]),
        ("report corrupt manifest", ["report", str(f["badmanifest"])]),
        ("report corrupt suite.json", ["report", str(f["badsuite"])]),
        ("report corrupt suite list", ["report", str(f["badsuites"])]),
        # run
        ("run unknown suite", ["run", "--suite", "nosuch"]),
        ("run bad suite file", ["run", "--suite", str(f["suite.toml"])]),
        ("run seeds 0", ["run", "--suite", "urban", "--seeds", "0"]),
        ("run workers -1", ["run", "--suite", "urban", "--workers", "-1"]),
        ("run unknown profile", ["run", "--suite", "urban", "--profile", "huge"]),
        ("run unknown method", ["run", "--suite", "urban", "--methods", "nosuch", "--run", str(f["out"] / "r")]),
        ("run out is a file", ["run", "--suite", "urban", "--profile", "smoke", "--run", str(f["a-file"])]),
        ("run out not a run", ["run", "--suite", "urban", "--profile", "smoke", "--run", str(f["notrun"])]),
        ("run empty suite list", ["run", "--suite", ","]),
        # transfer
        ("transfer unknown suite", ["transfer", "--suite", "nosuch"]),
        ("transfer out missing", ["transfer", "--suite", "urban", "--run", str(f["dir"] / "none")]),
        ("transfer --out (the former --run) not a run", ["transfer", "--suite", "urban", "--out", str(f["notrun"])]),
        ("transfer corrupt suite.json", ["transfer", "--suite", "urban", "--run", str(f["badsuite"])]),
        ("transfer episodes 0", ["transfer", "--suite", "urban", "--episodes", "0"]),
        ("transfer mode nosuch", ["transfer", "--suite", "urban", "--mode", "nosuch"]),
        ("transfer workers -1", ["transfer", "--suite", "urban", "--workers", "-1", "--run", str(f["notrun"])]),
        ("transfer variants nosuch", ["transfer", "--suite", "urban", "--variants", "nosuch", "--run",
                                      str(f["notrun"])]),
        # render
        ("render unknown suite", ["render", "--suite", "nosuch", "--method", "hrgl", "--out", "x.mp4"]),
        ("render unknown method", ["render", "--suite", "urban", "--method", "nosuch", "--out", "x.mp4"]),
        ("render negative seed", ["render", "--suite", "urban", "--method", "greedy", "--seed", "-1", "--out",
                                  "x.mp4"]),
        ("render garbage checkpoint", ["render", "--suite", "urban", "--method", "hrgl", "--checkpoint",
                                       str(f["garbage.pt"]), "--out", "x.mp4"]),
        ("render checkpoint directory", ["render", "--suite", "urban", "--method", "hrgl", "--checkpoint",
                                         str(f["dir"]), "--out", "x.mp4"]),
        ("render missing checkpoint", ["render", "--suite", "urban", "--method", "hrgl", "--run",
                                       str(f["dir"] / "none"), "--out", "x.mp4"]),
        ("render unknown variant", ["render", "--suite", "urban", "--method", "greedy", "--variant", "nosuch",
                                    "--out", "x.mp4"]),
        ("render width 0", ["render", "--suite", "urban", "--method", "greedy", "--width", "0", "--out", "x.mp4"]),
        ("render fps -1", ["render", "--suite", "urban", "--method", "greedy", "--fps", "-1", "--out", "x.mp4"]),
    ]
    cases += [(f"demo bad map {name}", ["demo", "--map", str(f[name])]) for name in BAD_MAPS]
    return cases


CASE_COUNT = 98


def _run(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's exit, through our one-line error()
            code = exc.code if isinstance(exc.code, int) else 2
    return code, err.getvalue()


def test_every_bad_argument_of_every_command_is_one_line_and_exit_2_or_3(files, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # default output paths (runs/..., demo-output/) land in the test's folder
    failures = []
    cases = _cases(files)
    for name, argv in cases:
        code, err = _run(argv)
        lines = err.strip().splitlines()
        if code not in (2, 3) or len(lines) != 1 or "Traceback" in err:
            failures.append(f"{name}: exit {code}, stderr {err!r}")
    assert not failures, "\n".join(failures)
    assert len(cases) == CASE_COUNT  # the table above; update both together


def test_messages_name_what_is_wrong(files, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    expect = {
        ("inspect", str(files["eight.mcap"])): (2, f"{files['eight.mcap']}: not a readable MCAP file (8 bytes"),
        ("eval", str(files["dir"]), "--suite", "urban"): (2, "not a checkpoint file"),
        ("eval", str(files["garbage.pt"]), "--suite", "urban"): (2, f"{files['garbage.pt']}: not a readable"),
        ("demo", "--seed", "-1"): (2, "--seed: expected an integer >= 0, got -1"),
        ("demo", "--policy", "nosuch"): (2, "unknown reference policy 'nosuch'"),
        ("bench", "env", "--seconds", "-1"): (2, "--seconds: expected a number > 0, got -1"),
        ("bench", "env", "--maps", "nosuch"): (2, "unknown map name 'nosuch'"),
        ("export-scene", "urban", str(files["a-file"])): (2, f"{files['a-file']}: exists and is not a directory"),
        ("report", str(files["badsuite"])): (2, "urban/suite.json: unreadable"),
        ("demo", "--map", str(files["bad_char.txt"])): (2, str(files["bad_char.txt"])),
        ("render", "--suite", "urban", "--method", "greedy", "--grid", "--fps", "30", "--width", "320", "--out",
         "x.mp4"): (2, "--grid draws the grid rollout at its own size and frame rate and does not use --width, --fps"),
    }
    for argv, (code, words) in expect.items():
        got, err = _run(list(argv))
        assert got == code and words in err, (argv, got, err)


def test_a_bit_flipped_mcap_is_reported_as_damaged_not_as_a_dead_writer(tmp_path):
    from hrgl_bench.agents.planners import make_reference_policy
    from hrgl_bench.envs.config import task_config_for_map
    from hrgl_bench.envs.grid.core import GridCore
    from hrgl_bench.media.mcap_log import log_grid_rollout
    from hrgl_bench.media.mcap_read import McapReadError, read_mcap

    path = tmp_path / "good.mcap"
    log_grid_rollout(make_reference_policy("greedy"), GridCore(task_config_for_map("urban"), 1, seed=0), path)
    data = bytearray(path.read_bytes())
    flipped = tmp_path / "flipped.mcap"
    statuses = []
    for position in np.linspace(40, len(data) - 40, 25).astype(int):
        damaged = bytearray(data)
        damaged[position] ^= 0x10
        flipped.write_bytes(bytes(damaged))
        try:
            statuses.append(read_mcap(flipped).status)
        except McapReadError:
            statuses.append("refused")
    assert "truncated" not in statuses, statuses
    assert "corrupt" in statuses
