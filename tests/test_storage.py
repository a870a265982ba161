"""The checkpoint format cannot run code, round-trips every type agents store, and names what is wrong."""

from __future__ import annotations

import json
import os
import pickle
import random
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from hrgl_bench import checkpoint
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.checkpoint import read_checkpoint, write_checkpoint
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.experiment.job import JobSpec, load_agent, save_agent
from hrgl_bench.storage import CheckpointError, atomic_write, atomic_write_json


class Payload:
    """Pickling this object makes unpickling call ``os.system``: the classic malicious checkpoint."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _malicious_files(tmp_path: Path) -> list[tuple[Path, Path]]:
    """(file, marker) pairs: a plain pickle, a torch.save of the payload, and one hidden inside an agent-looking
    dict under the old format's name. Loading any of them with full unpickling would create ``marker``."""
    made = []
    for name in ("plain", "torch", "legacy"):
        marker = tmp_path / f"ran-{name}"
        path = tmp_path / f"{name}.pt"
        evil = Payload(marker)
        if name == "plain":
            path.write_bytes(pickle.dumps(evil))
        elif name == "torch":
            torch.save({"container": "hrgl-bench-checkpoint", "version": 2, "kind": "agent", "meta": evil}, path)
        else:
            torch.save({"format": "hrgl-bench-agent", "version": 1, "state": evil}, path)
        made.append((path, marker))
    return made


def test_a_malicious_checkpoint_runs_nothing(tmp_path):
    files = _malicious_files(tmp_path)
    task = TaskConfig(map="urban", battery_range=(50, 100))
    for path, marker in files:
        with pytest.raises(CheckpointError) as caught:
            load_agent(path, task)
        assert not marker.exists(), f"{path.name}: the payload ran"
        message = str(caught.value)
        assert "\n" not in message and str(path) in message
    assert "older version of hrgl-bench" in str(pytest.raises(CheckpointError, load_agent, files[2][0], task).value)


def test_the_payload_would_run_under_a_full_unpickle(tmp_path):
    # Proves the test above tests something: the same file executes when loaded the unsafe way.
    path, marker = _malicious_files(tmp_path)[1]
    torch.load(path, weights_only=False)
    assert marker.exists()


def test_every_stored_type_round_trips(tmp_path):
    rng = np.random.default_rng(3)
    generator = torch.Generator().manual_seed(5)
    payload = {
        "tensor": torch.arange(6, dtype=torch.float32).reshape(2, 3),
        "arrays": [np.arange(0, dtype=np.int64), np.arange(5, dtype=np.uint32).reshape(5, 1),
                   np.array([True, False, True]), np.arange(4, dtype=np.float16)],
        "packed": np.packbits(np.eye(5, dtype=bool)),
        "scalars": (np.int64(-7), np.float32(0.25), np.bool_(True), np.uint8(200)),
        "int_keys": {0: {"step": torch.tensor(3.0)}, 7: "seven"},
        "tagged": {"$t": "not a tag"},
        "bit_generator": rng.bit_generator.state,
        "python_random": random.Random(4).getstate(),
        "numpy_legacy": np.random.RandomState(2).get_state(legacy=False),
        "torch_generator": generator.get_state(),
        "plain": {"none": None, "nan": float("nan"), "big": 2**100, "text": "ü", "nested": [[1, (2, 3)]]},
    }
    path = write_checkpoint(tmp_path / "c.pt", "test", payload)
    back = read_checkpoint(path, "test")
    assert torch.equal(back["tensor"], payload["tensor"])
    for a, b in zip(back["arrays"], payload["arrays"], strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    assert np.array_equal(back["packed"], payload["packed"])
    assert [type(v) for v in back["scalars"]] == [np.int64, np.float32, np.bool_, np.uint8]
    assert back["scalars"] == payload["scalars"]
    assert set(back["int_keys"]) == {0, 7} and torch.equal(back["int_keys"][0]["step"], torch.tensor(3.0))
    assert back["tagged"] == {"$t": "not a tag"}
    restored = np.random.default_rng(0)
    restored.bit_generator.state = back["bit_generator"]
    assert restored.random() == rng.random()
    again = random.Random()
    again.setstate(back["python_random"])
    assert again.random() == random.Random(4).random()
    assert torch.equal(back["torch_generator"], payload["torch_generator"])
    plain = back["plain"]
    assert plain["none"] is None and np.isnan(plain["nan"]) and plain["big"] == 2**100 and plain["text"] == "ü"
    assert plain["nested"] == [[1, (2, 3)]]


def test_unstorable_values_are_refused_by_name(tmp_path):
    with pytest.raises(TypeError, match=r"payload\.state\.opt: cannot store a Payload"):
        write_checkpoint(tmp_path / "x.pt", "test", {"state": {"opt": Payload(tmp_path / "m")}})
    with pytest.raises(TypeError, match="dtype object"):
        write_checkpoint(tmp_path / "x.pt", "test", {"a": np.array([None])})
    assert not (tmp_path / "x.pt").exists()


def _agent_checkpoint(tmp_path: Path) -> tuple[Path, TaskConfig]:
    task = TaskConfig(map="urban", battery_range=(50, 100), global_pool=3)
    agent = build_agent("flat", method_config("flat", {}, 0), task, 0)
    return save_agent(tmp_path / "agent.pt", agent, JobSpec("s", "flat", "flat", 0, task)), task


def _document(path: Path) -> dict:
    return torch.load(path, weights_only=True)


def test_damaged_checkpoints_give_one_line_naming_the_file(tmp_path):
    good, task = _agent_checkpoint(tmp_path)
    data = good.read_bytes()
    document = _document(good)
    meta = json.loads(document["meta"])
    cases: dict[str, tuple[bytes | None, str]] = {
        "missing": (None, "checkpoint not found"),
        "empty": (b"", "empty file"),
        "garbage": (b"\x00garbage" * 10, "not a readable hrgl-bench checkpoint"),
        "truncated": (data[: len(data) // 2], "not a readable hrgl-bench checkpoint"),
    }
    def forged(doc: dict) -> dict:
        """``doc`` with a checksum that matches it, as a careful forger writes: the checks behind it are tested."""
        return {**doc, "sha256": checkpoint._digest(doc["meta"], doc["tensors"])}

    variants = {
        "foreign": ({"weights": torch.zeros(2)}, "not an hrgl-bench checkpoint"),
        "checksum": ({**document, "meta": json.dumps({**meta, "seed": 4})}, "do not match the checksum"),
        "bitflip": ({**document, "tensors": [t.clone().fill_(1) if i == 0 else t
                                             for i, t in enumerate(document["tensors"])]}, "checksum"),
        "older": ({**document, "version": 1}, "older version of hrgl-bench"),
        "newer": ({**document, "version": 3}, "newer hrgl-bench"),
        "kind": ({**document, "kind": "double_dqn"}, "not a 'agent' checkpoint"),
        "meta": (forged({**document, "meta": "{not json"}), "corrupt checkpoint \\(payload"),
        "ref": (forged({**document, "tensors": []}), "tensor reference"),
        "header": (forged({**document, "meta": json.dumps({**meta, "seed": "zero"})}),
                   "'seed' is missing or not a int"),
        "base": (forged({**document, "meta": json.dumps({**meta, "base": "nosuch"})}), "unknown method family"),
        "state": (forged({**document, "meta": json.dumps({**meta, "state": {}})}), "corrupt checkpoint \\(agent state"),
    }
    for name, (content, expected) in cases.items():
        path = tmp_path / f"{name}.pt"
        if content is not None:
            path.write_bytes(content)
        with pytest.raises(CheckpointError, match=expected) as caught:
            load_agent(path, task)
        assert "\n" not in str(caught.value) and str(path) in str(caught.value)
    for name, (doc, expected) in variants.items():
        path = tmp_path / f"{name}.pt"
        torch.save(doc, path)
        with pytest.raises(CheckpointError, match=expected) as caught:
            load_agent(path, task)
        assert "\n" not in str(caught.value) and str(path) in str(caught.value)
    with pytest.raises(CheckpointError, match="directory"):
        load_agent(tmp_path, task)


def test_legacy_agent_checkpoint_is_recognised_without_unpickling(tmp_path):
    # What the previous jobs.save_agent wrote: numpy arrays pickled (weights_only=True refuses them).
    path = tmp_path / "old.pt"
    torch.save({"format": "hrgl-bench-agent", "version": 1, "state": {"visited": np.zeros(3)}}, path)
    with zipfile.ZipFile(path) as archive:
        assert any(n.endswith("data.pkl") for n in archive.namelist())
    with pytest.raises(CheckpointError, match="written by an older version of hrgl-bench"):
        read_checkpoint(path, "agent")


def test_atomic_write_leaves_the_old_file_when_the_writer_fails(tmp_path):
    target = atomic_write_json(tmp_path / "a.json", {"v": 1})

    def failing(handle):
        handle.write(b"partial")
        raise RuntimeError("disk gone")

    with pytest.raises(RuntimeError):
        atomic_write(target, failing)
    assert json.loads(target.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
    mode = target.stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask

