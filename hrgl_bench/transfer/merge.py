"""A transfer of some methods (``transfer --methods greedy``) added to the run's earlier transfer, not written over it.

The earlier transfer's episodes are in ``OUT/transfer/transfer.json``. Its units of the methods not evaluated now
are kept as they were and the tables are rebuilt from the union, so a partial transfer leaves the other methods'
rows standing. The two must share what makes their episodes comparable (the episodes per job, the seed base of the
episodes and how subgoals are flown); a transfer that differs in those is refused, naming the file and the setting,
rather than mixing them. The merged tables hold the union of the two transfers' modes and variants; a method
evaluated without one of them shows '-' there.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hrgl_bench.envs.quadrotor.disturbances import VARIANTS
from hrgl_bench.storage import read_json
from hrgl_bench.transfer.evaluate import EvalUnit, UnitResult
from hrgl_bench.transfer.jobs import SuiteJobs, TransferJob
from hrgl_bench.transfer.tables import TRANSFER_DIR
from hrgl_bench.transfer.terms import MODES, TransferError

RESULTS_FILE = "transfer.json"
UNIT_KEYS = ("suite", "method", "seed", "env", "mode", "variant", "episodes")
"""What each unit of ``transfer.json`` must hold to be kept."""

PAIRED_SETTINGS = ("episodes", "eval_seed_base", "subgoal_flight")
"""The settings two transfers must share for their rows to stand in one table (the same episodes, flown alike)."""


@dataclass(frozen=True)
class EarlierTransfer:
    """What a run's earlier transfer wrote: its settings and its units' episodes, as ``transfer.json`` holds them."""

    path: Path
    settings: dict[str, Any]
    units: list[dict[str, Any]]

    @property
    def suites(self) -> list[str]:
        return list(dict.fromkeys(u["suite"] for u in self.units))


def read_earlier(out: Path) -> EarlierTransfer | None:
    """The run's earlier transfer, or None if it has none; a file that is not one is an error naming it."""
    path = Path(out) / TRANSFER_DIR / RESULTS_FILE
    if not path.exists():
        return None
    try:
        document = read_json(path)
        settings, units = dict(document["settings"]), [dict(unit) for unit in document["units"]]
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise TransferError(f"{path}: not a transfer result this version can add to ({type(exc).__name__}: {exc}); "
                            "move it away to start the transfer tables anew") from None
    for i, unit in enumerate(units):
        missing = [key for key in UNIT_KEYS if key not in unit]
        if missing:
            raise TransferError(f"{path}: unit {i} lacks {', '.join(missing)}; move the file away to start the "
                                "transfer tables anew")
    return EarlierTransfer(path, settings, units)


def check_paired(earlier: EarlierTransfer, settings: Mapping[str, Any]) -> None:
    """Refuse to add to an earlier transfer whose episodes are not these (see :data:`PAIRED_SETTINGS`)."""
    for key in PAIRED_SETTINGS:
        if earlier.settings.get(key) != settings[key]:
            raise TransferError(
                f"{earlier.path} holds a transfer with {key} = {earlier.settings.get(key)!r}, this one has "
                f"{settings[key]!r}: its rows would not be the same episodes; rerun with the same setting to add "
                "to it, or move the file away to start the transfer tables anew")


def kept_results(earlier: EarlierTransfer, suites: Sequence[SuiteJobs],
                 evaluated: set[tuple[str, str]]) -> tuple[list[UnitResult], list[str]]:
    """The earlier units of the (suite, method) pairs not in ``evaluated`` whose job the run still holds, as results;
    and the job ids of earlier units left out because their job is no longer complete."""
    jobs: dict[tuple[str, str, int], TransferJob] = {(j.suite, j.method, j.seed): j for s in suites for j in s.jobs}
    kept, gone = [], []
    for unit in earlier.units:
        if (unit["suite"], unit["method"]) in evaluated:
            continue
        job = jobs.get((unit["suite"], unit["method"], int(unit["seed"])))
        if job is None:
            gone.append(f"{unit['suite']}/{unit['method']}/seed{unit['seed']}")
            continue
        eval_unit = EvalUnit(job, unit["env"], unit["mode"], unit["variant"], len(unit["episodes"]))
        kept.append(UnitResult(eval_unit, list(unit["episodes"]), float(unit.get("wall_time", 0.0))))
    return kept, sorted(set(gone))


def merged_axes(earlier: EarlierTransfer, modes: Sequence[str],
                variants: Sequence[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The union of the two transfers' modes (this one's first: its first mode is the robustness table's) and
    variants (in :data:`VARIANTS` order)."""
    all_modes = tuple(dict.fromkeys([*modes, *(m for m in MODES if m in earlier.settings.get("modes", []))]))
    chosen = set(variants) | set(earlier.settings.get("variants", []))
    return all_modes, tuple(v for v in VARIANTS if v in chosen)


def with_results_only(suites: Sequence[SuiteJobs], results: Sequence[UnitResult]) -> list[SuiteJobs]:
    """Each suite restricted to the methods that have results (a run's methods never transferred have no rows)."""
    having = {(r.unit.job.suite, r.unit.job.method) for r in results}
    restricted = []
    for suite in suites:
        jobs = tuple(j for j in suite.jobs if (suite.name, j.method) in having)
        if jobs:
            labels = {m: label for m, label in suite.labels.items() if (suite.name, m) in having}
            restricted.append(replace(suite, jobs=jobs, labels=labels))
    return restricted
