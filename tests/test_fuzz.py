"""Fuzz tests (hypothesis, bounded in examples and time): random actions of every dtype against both envs, random
task parameters, random malformed suite files, random checkpoint corruptions. Each input is either accepted
(and then behaves exactly as its well-formed equivalent) or refused with the module's own one-line error,
never with another exception. Every refused input is counted; the counts are checked at the end of each test
(``REFUSED`` totals at least 10,000 over the module)."""

from __future__ import annotations

import json
import math
import numbers
import os
import tomllib
import types
import typing
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hrgl_bench import checkpoint
from hrgl_bench.checkpoint import read_checkpoint, write_checkpoint
from hrgl_bench.envs.actions import check_discrete_action, check_discrete_actions
from hrgl_bench.envs.config import TaskConfig, TaskConfigError
from hrgl_bench.envs.grid.env import GridCoverageEnv, GridCoverageVectorEnv
from hrgl_bench.runner.suites import SuiteError, load_suite
from hrgl_bench.storage import CheckpointError

ROOT = Path(__file__).resolve().parents[1]
DTYPES = [np.dtype(c) for c in np.typecodes["AllInteger"] + np.typecodes["Float"]]
TASK = TaskConfig(map="urban", battery_range=(50, 100))
REFUSED: dict[str, int] = {}
"""Refused (bad) inputs per test, filled as the tests run."""


def fuzz(examples: int):
    return settings(max_examples=examples, deadline=None, database=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def refused(kind: str | None, call, *args, errors=(ValueError,)) -> bool:
    """True when ``call`` refuses its input with one of ``errors`` on one line; counted under ``kind`` (None:
    another form of an input already counted, so each generated bad input counts once)."""
    try:
        call(*args)
    except errors as exc:
        assert "\n" not in str(exc), str(exc)
        if kind is not None:
            REFUSED[kind] = REFUSED.get(kind, 0) + 1
        return True
    return False


# --- actions ----------------------------------------------------------------------------------------------------

def _scalar(dtype: np.dtype, value: float | int):
    with np.errstate(all="ignore"):
        try:
            return dtype.type(value)
        except (OverflowError, ValueError):
            return None


values = st.one_of(st.integers(-2**70, 2**70), st.integers(-3, 9),
                   st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.5, 5.0, -0.0, 2.999, 1e30]))


def _expected(value) -> int | None:
    """The action ``value`` means, decided from its Python value alone: an integer in [0, 6), else None."""
    number = float(value) if isinstance(value, np.floating) else int(value)
    if isinstance(number, float) and (not math.isfinite(number) or number != math.floor(number)):
        return None
    return int(number) if 0 <= number < 6 else None


@fuzz(6000)
@given(dtype=st.sampled_from(DTYPES), value=values)
def test_fuzz_scalar_actions_of_every_dtype(dtype, value):
    action = _scalar(dtype, value)
    if action is None:
        return
    expected = _expected(action)
    if expected is None:
        assert refused("scalar actions", check_discrete_action, action, 6)
        assert refused(None, check_discrete_action, np.array(action), 6)
    else:
        assert check_discrete_action(action, 6) == expected
        assert check_discrete_action(np.array([action]), 6) == expected


@fuzz(2500)
@given(dtype=st.sampled_from(DTYPES), batch=st.lists(values, min_size=0, max_size=6))
def test_fuzz_action_batches_of_every_dtype(dtype, batch):
    actions = [a for a in (_scalar(dtype, v) for v in batch) if a is not None]
    array = np.array(actions, dtype=dtype)
    expected = [_expected(a) for a in actions]
    if len(actions) != 4 or None in expected:
        assert refused("action batches", check_discrete_actions, array, 4, 6)
    else:
        out = check_discrete_actions(array, 4, 6)
        assert out.dtype == np.int64 and out.tolist() == expected


@pytest.fixture(scope="module")
def envs():
    """(typed, reference) pairs of a single env and a 4-env vector env on the same task."""
    single = (GridCoverageEnv(TASK), GridCoverageEnv(TASK))
    return single, (GridCoverageVectorEnv(4, TASK), GridCoverageVectorEnv(4, TASK))


@fuzz(1500)
@given(dtype=st.sampled_from(DTYPES), value=values, seed=st.integers(0, 50))
def test_fuzz_env_steps_of_every_dtype(envs, dtype, value, seed):
    (single, single_ref), (vector, vector_ref) = envs
    action = _scalar(dtype, value)
    if action is None:
        return
    expected = _expected(action)
    for env in (single, single_ref, vector, vector_ref):
        env.reset(seed=seed)
    if expected is None:
        assert refused("env steps", single.step, action)
        assert refused(None, vector.step, np.full(4, action, dtype=dtype))
        return
    got, want = single.step(action), single_ref.step(expected)
    assert single.core.cell_of(0) == single_ref.core.cell_of(0) and got[1:4] == want[1:4]
    vector.step(np.full(4, action, dtype=dtype))
    vector_ref.step(np.full(4, expected))
    np.testing.assert_array_equal(vector.core.pos, vector_ref.core.pos)


# --- task parameters --------------------------------------------------------------------------------------------

json_values = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(),
                                     st.text(max_size=5)),
                           lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner,
                                                                                       max_size=2), max_leaves=5)
FIELDS = [f for f in TaskConfig.__dataclass_fields__ if f != "map"]


def _well_typed(hint, value) -> bool:
    """Whether ``value`` has the type ``hint`` names (bool is not an int; an int is a float; lists are tuples)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_well_typed(arg, value) for arg in args)
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, numbers.Real) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is tuple:
        return isinstance(value, list | tuple)
    return True  # the reward table: a RewardConfig or a dict of its fields


@fuzz(2500)
@given(name=st.sampled_from(FIELDS), value=json_values)
def test_fuzz_task_parameters(name, value):
    try:
        task = TaskConfig(**{name: value})
    except TaskConfigError as exc:
        assert exc.field.split("[")[0].split(".")[0] == name and "\n" not in str(exc)
        REFUSED["task parameters"] = REFUSED.get("task parameters", 0) + 1
        return
    hint = typing.get_type_hints(TaskConfig)[name]
    assert _well_typed(hint, value), f"{name}={value!r} accepted as {getattr(task, name)!r}"


# --- suite files ------------------------------------------------------------------------------------------------

SUITE_TEXT = (ROOT / "suites" / "urban.toml").read_text()
SHARED_TEXT = (ROOT / "suites" / "_shared.toml").read_text()
SUITE_LINES = SUITE_TEXT.splitlines()
tokens = st.sampled_from(["", "-1", "0", "1e9", "true", "\"x\"", "[1, 2]", "{a = 1}", "nan", "[[", "\"", "=",
                          "[env]", "[methods.x]", "base = \"nosuch\"", "seeds = []", "map = \"nosuch\"",
                          "milestone = 2", "lambda_adj = -1", "battery_range = [0, 5]", "\x00", "é"])


@st.composite
def malformed_suites(draw) -> str:
    lines = list(SUITE_LINES)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["drop", "value", "insert", "truncate", "duplicate"]))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "drop":
            del lines[i]
        elif kind == "value" and "=" in lines[i]:
            lines[i] = lines[i].split("=", 1)[0] + "= " + draw(tokens)
        elif kind == "insert":
            lines.insert(i, draw(tokens))
        elif kind == "truncate":
            lines = lines[:i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        if not lines:
            break
    return "\n".join(lines)


@fuzz(500)
@given(text=malformed_suites())
def test_fuzz_malformed_suite_files(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("suite") / "fuzz.toml"
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    # The shipped suite file states only its own settings; the rest comes from the _shared.toml beside it.
    shared = path.parent / "_shared.toml"
    shared.write_text(SHARED_TEXT, encoding="utf-8")
    try:
        suite = load_suite(path)
    except SuiteError as exc:
        assert str(exc).startswith((str(path), str(shared))) and "\n" not in str(exc)
        REFUSED["suite files"] = REFUSED.get("suite files", 0) + 1
        return
    # Accepted: then it must really be a suite file TOML can read, with the jobs it declares.
    tomllib.loads(text)
    assert suite.jobs("smoke")


# --- checkpoints ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def checkpoint_bytes(tmp_path_factory) -> tuple[bytes, dict, str]:
    payload = {"state": {"w": torch.arange(12, dtype=torch.float32).reshape(3, 4), "opt": {0: {"step": 3}},
                         "rng": np.random.default_rng(1).bit_generator.state, "visited": np.ones(5, dtype=bool)},
               "seed": 3, "params": {"lr": 1e-4, "hidden_sizes": (8, 8)}}
    path = write_checkpoint(tmp_path_factory.mktemp("ckpt") / "c.pt", "fuzz", payload)
    return (path.read_bytes(), json.loads(torch.load(path, weights_only=True)["meta"]),
            json.dumps(_plain(read_checkpoint(path, "fuzz"))))


def _plain(value):
    """A comparable JSON form of a decoded payload (tensors and arrays as lists)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, torch.Tensor | np.ndarray | np.generic):
        return np.asarray(value).tolist()
    return value


@fuzz(1500)
@given(data=st.data())
def test_fuzz_corrupted_checkpoint_bytes(checkpoint_bytes, tmp_path_factory, data):
    raw = bytearray(checkpoint_bytes[0])
    kind = data.draw(st.sampled_from(["flip", "truncate", "insert", "zero"]))
    at = data.draw(st.integers(0, len(raw) - 1))
    if kind == "flip":
        raw[at] ^= 1 << data.draw(st.integers(0, 7))
    elif kind == "truncate":
        raw = raw[:at]
    elif kind == "insert":
        raw[at:at] = data.draw(st.binary(min_size=1, max_size=16))
    else:
        raw[at:at + 64] = bytes(len(raw[at:at + 64]))
    path = tmp_path_factory.mktemp("bad") / "c.pt"
    path.write_bytes(bytes(raw))
    if not refused("checkpoint bytes", read_checkpoint, path, "fuzz", errors=(CheckpointError,)):
        # Accepted only when the damage missed everything that is read (zip padding, unused header bytes): the
        # payload is then exactly the original, as the checksum guarantees.
        assert json.dumps(_plain(read_checkpoint(path, "fuzz"))) == checkpoint_bytes[2]


def _mutate(value, draw):
    """``value`` with one entry somewhere replaced by a random JSON value."""
    if isinstance(value, dict) and value and draw(st.booleans()):
        key = draw(st.sampled_from(sorted(value)))
        return {**value, key: _mutate(value[key], draw)}
    if isinstance(value, list) and value and draw(st.booleans()):
        i = draw(st.integers(0, len(value) - 1))
        return [*value[:i], _mutate(value[i], draw), *value[i + 1:]]
    return draw(json_values)


@fuzz(1500)
@given(data=st.data())
def test_fuzz_corrupted_checkpoint_structure(checkpoint_bytes, tmp_path_factory, data):
    meta = _mutate(checkpoint_bytes[1], data.draw)
    tensors = data.draw(st.sampled_from([[torch.zeros(3)], [], [torch.arange(12.0).reshape(3, 4)]]))
    text = json.dumps(meta)
    # A correct checksum, as a forger would write: the structure checks behind it are what is fuzzed here.
    document = {"container": "hrgl-bench-checkpoint", "version": 2, "kind": "fuzz", "meta": text,
                "tensors": tensors, "sha256": checkpoint._digest(text, tensors)}
    path = tmp_path_factory.mktemp("bad") / "c.pt"
    torch.save(document, path)
    if not refused("checkpoint structure", read_checkpoint, path, "fuzz", errors=(CheckpointError,)):
        assert isinstance(read_checkpoint(path, "fuzz"), dict)


# --- the tally --------------------------------------------------------------------------------------------------

MINIMUM = {"scalar actions": 2500, "action batches": 1500, "env steps": 450, "task parameters": 1500,
           "suite files": 300, "checkpoint bytes": 1100, "checkpoint structure": 500}


def test_zz_at_least_ten_thousand_bad_inputs_were_refused():
    """Runs last in this module (pytest keeps file order): every fuzz test above has filled ``REFUSED``."""
    if len(REFUSED) < len(MINIMUM):
        pytest.skip(f"the tally needs the whole module; only {sorted(REFUSED)} ran")
    for kind, least in MINIMUM.items():
        assert REFUSED[kind] >= least, (kind, REFUSED[kind])
    total = sum(REFUSED.values())
    print(f"fuzz: {total} generated bad inputs refused: {REFUSED}")
    report = os.environ.get("HRGL_FUZZ_COUNT_FILE")
    if report:
        Path(report).write_text(json.dumps({"total": total, **REFUSED}, indent=2))
    assert total >= 10_000
