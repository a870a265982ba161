"""Figures of a run: learning curves with confidence bands (paper Figs 6, 8, 9), ablation plots (Figs 10,
11) and trajectory pictures of the final policies (Figs 5, 7).

Curves are the interquartile mean over seeds at each evaluation point, with a 95% bootstrap band. Seeds of
one method share their evaluation points (the same budget and interval); where they do not, each seed is
interpolated onto the first seed's points. The references do not learn: they are drawn as dashed lines at
their final value. Matplotlib runs on the Agg backend, so no display is needed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hrgl_bench.agents.registry import COLOURS as METHOD_COLOURS  # noqa: E402
from hrgl_bench.agents.registry import REFERENCE_POLICIES  # noqa: E402
from hrgl_bench.analysis.runs import JobRecord, SuiteResults  # noqa: E402
from hrgl_bench.analysis.stats import curve_band, iqm  # noqa: E402
from hrgl_bench.analysis.tables import DIAGNOSTICS, build_table, suite_metrics  # noqa: E402
from hrgl_bench.envs.grid.render import add_legend, map_legend, render_map_rgb, save_png  # noqa: E402
from hrgl_bench.maps.loader import load_map  # noqa: E402
from hrgl_bench.maps.validation import MapChecks  # noqa: E402
from hrgl_bench.maps.visibility import visible_mask  # noqa: E402
from hrgl_bench.storage import atomic_write  # noqa: E402
from hrgl_bench.typed import param_value  # noqa: E402

COLOURS = METHOD_COLOURS  # the registry's (the paper's Fig. 9, where HRGL is blue)
FIG_SIZE = (7.0, 4.2)
DPI = 110


def _method_meta(suite: SuiteResults) -> list[dict[str, Any]]:
    present = {j.method for j in suite.jobs}
    return [m for m in suite.meta["methods"] if m["name"] in present]


def _jobs_of(suite: SuiteResults, method: str) -> list[JobRecord]:
    return sorted((j for j in suite.jobs if j.method == method), key=lambda j: j.seed)


def aligned_curves(jobs: list[JobRecord], metric: str) -> tuple[np.ndarray, np.ndarray]:
    """``x`` (env steps of the first seed) and ``(seeds, len(x))`` values, interpolated where needed."""
    x = np.array([p["env_steps"] for p in jobs[0].curve], dtype=np.float64)
    ys = []
    for job in jobs:
        jx = np.array([p["env_steps"] for p in job.curve], dtype=np.float64)
        jy = np.array([p[metric] for p in job.curve], dtype=np.float64)
        ys.append(jy if np.array_equal(jx, x) else np.interp(x, jx, jy))
    return x, np.vstack(ys)


def _colour(meta: dict[str, Any], index: int) -> str:
    # suite.json records each method's colour (an external method's is known only to the run that loaded it).
    return meta.get("colour") or COLOURS.get(meta["name"], COLOURS.get(meta["base"], f"C{index % 10}"))


def plot_learning_curves(suite: SuiteResults, metric_key: str, title: str, path: Path,
                         percent: bool) -> Path:
    fig, ax = plt.subplots(figsize=FIG_SIZE)
    for index, meta in enumerate(_method_meta(suite)):
        jobs = _jobs_of(suite, meta["name"])
        colour = _colour(meta, index)
        # A method that never trained (a reference, or an external class that does not learn) is a level, not a curve.
        reference = meta["base"] in REFERENCE_POLICIES
        if reference or all(j.final.get("env_steps") == 0 for j in jobs):
            level = float(iqm(np.array([j.final["final"][metric_key] for j in jobs])))
            ax.axhline(level, color=colour, linestyle="--", linewidth=1.2,
                       label=f"{meta['label']} ({'reference' if reference else 'no training'})")
            continue
        x, ys = aligned_curves(jobs, metric_key)
        centre, low, high = curve_band(ys)
        seeds = f"{len(jobs)} seed{'' if len(jobs) == 1 else 's'}"
        ax.plot(x, centre, color=colour, linewidth=1.8, label=f"{meta['label']} ({seeds})")
        ax.fill_between(x, low, high, color=colour, alpha=0.2, linewidth=0)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(title)
    if percent:
        ax.set_ylim(-0.02, 1.02)
        ax.yaxis.set_major_formatter(matplotlib.ticker.PercentFormatter(1.0))
    ax.set_title(f"{suite.name}: {title} (IQM over seeds, 95% bootstrap band)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return save_figure(fig, path)


def save_figure(fig, path: Path, rect: tuple[float, float, float, float] | None = None) -> Path:
    """The one writer of every figure (report and compare alike): laid out, written atomically at DPI, closed."""
    fig.tight_layout(rect=rect)
    try:
        return atomic_write(path, lambda handle: fig.savefig(handle, dpi=DPI, format="png"))
    finally:
        plt.close(fig)


def _ablation_order(suite: SuiteResults, parameter: str | None) -> list[dict[str, Any]]:
    methods = _method_meta(suite)
    if parameter is None:
        return methods
    return sorted(methods, key=lambda m: float(param_value(m["params"], parameter)))


def plot_ablation(suite: SuiteResults, path: Path) -> Path:
    """Final coverage of each variant with its 95% CI (Fig. 10: against the swept value; Fig. 11: bars)."""
    ablation = suite.meta["ablation"]
    table = build_table(suite, "")
    rows = {r.name: r for r in table.rows}
    order = [m for m in _ablation_order(suite, ablation.get("parameter")) if m["name"] in rows]
    points = [rows[m["name"]].metrics["coverage"].interval for m in order]
    centre = np.array([p.point for p in points])
    err = np.array([[p.point - p.low for p in points], [p.high - p.point for p in points]])
    fig, ax = plt.subplots(figsize=FIG_SIZE)
    xs = np.arange(len(order))
    colours = [_colour(m, i) if ablation.get("parameter") is None else "tab:blue" for i, m in enumerate(order)]
    ax.bar(xs, centre, yerr=err, color=colours, alpha=0.75, capsize=6)
    if ablation.get("parameter") is not None:
        ax.plot(xs, centre, color="black", marker="o", linewidth=1.0)
    ax.set_xticks(xs, [m["label"] for m in order], fontsize=9)
    ax.set_ylim(0, 1.02)
    ax.yaxis.set_major_formatter(matplotlib.ticker.PercentFormatter(1.0))
    ax.set_ylabel("final coverage (IQM, 95% CI)")
    title = ablation.get("title") or suite.name
    ax.set_title(f"{title} ({ablation['figure']})", fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    return save_figure(fig, path)


def _eval_map(job: JobRecord):
    task = job.config["job"]["eval_task"] or job.config["job"]["task"]
    checks = MapChecks(task["sensor_half_size"], task.get("line_of_sight", "segment"),
                       not task.get("random_targets", False))
    return load_map(task["map"], target_map=task.get("target_map"), checks=checks), task


def uncovered_after(gmap, trajectory: list[list[int]], half_size: int, rule: str = "segment") -> np.ndarray:
    """Targets the UAV never saw along ``trajectory`` (the camera acts after each step, not at the start)."""
    seen = np.zeros(gmap.shape, dtype=bool)
    for row, col in trajectory[1:]:
        seen |= visible_mask(gmap, int(row), int(col), half_size, rule)
    return gmap.target & ~seen


def plot_trajectories(suite: SuiteResults, out_dir: Path) -> list[Path]:
    """One picture per method (its first seed's final episode) and a side-by-side montage, each with the colour
    legend below it (the montage's once, across all of them)."""
    paths, images, entries = [], [], []
    for meta in _method_meta(suite):
        job = _jobs_of(suite, meta["name"])[0]
        gmap, task = _eval_map(job)
        uncovered = uncovered_after(gmap, job.trajectory, task["sensor_half_size"],
                                    task.get("line_of_sight", "segment"))
        covered = 1.0 - uncovered.sum() / max(1, gmap.target.sum())
        cell_px = max(4, min(16, 320 // max(gmap.shape)))
        image = render_map_rgb(gmap, uncovered=uncovered, trajectory=[tuple(p) for p in job.trajectory],
                               position=tuple(job.trajectory[-1]), cell_px=cell_px,
                               title=f"{meta['label']} seed {job.seed}: {covered:.0%}")
        drawn = map_legend(gmap, covered=True, trajectory=True, uav=True, footprint=False)
        entries.extend(entry for entry in drawn if entry not in entries)
        paths.append(save_png(add_legend(image, drawn), out_dir / "trajectories" / f"{meta['name']}.png"))
        images.append(image)
    if images:
        height = max(i.shape[0] for i in images)
        padded = [np.pad(i, ((0, height - i.shape[0]), (0, 8), (0, 0)), constant_values=255) for i in images]
        montage = np.concatenate(padded, axis=1)
        paths.append(save_png(add_legend(montage, entries), out_dir / "trajectories.png"))
    return paths


DIAGNOSTIC_PANELS = ("diag_psi_accuracy", "diag_loss_adj", "diag_loss_lm", "diag_subgoal_distance",
                     "diag_arrival", "diag_option_length")
"""The diagnostics drawn over training, one panel each, where some job has them."""


def _nan_iqm(values: np.ndarray) -> np.ndarray:
    """Per column, the IQM of its finite values (NaN where it has none)."""
    return np.array([float(iqm(col[np.isfinite(col)])) if np.isfinite(col).any() else np.nan for col in values.T])


def plot_diagnostics(suite: SuiteResults, path: Path) -> Path | None:
    """The hierarchical methods' mechanism diagnostics over training (IQM over seeds at each curve point), one
    panel per diagnostic; None when no job has any."""
    methods = [m for m in _method_meta(suite) if any(k.startswith("diag_") for k in
                                                     _jobs_of(suite, m["name"])[0].curve[0])]
    panels = [m for m in DIAGNOSTICS if m.key in DIAGNOSTIC_PANELS
              and any(m.key in _jobs_of(suite, meta["name"])[0].curve[0] for meta in methods)]
    if not methods or not panels:
        return None
    cols = 3
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11.0, 3.2 * rows), squeeze=False)
    for ax, metric in zip(axes.flat, panels, strict=False):
        for index, meta in enumerate(methods):
            jobs = _jobs_of(suite, meta["name"])
            if metric.key not in jobs[0].curve[0]:
                continue
            x, ys = aligned_curves(jobs, metric.key)
            ax.plot(x, _nan_iqm(ys), color=_colour(meta, index), linewidth=1.6, label=meta["label"])
        ax.set_title(metric.curve_title, fontsize=9)
        ax.set_xlabel("environment steps", fontsize=8)
        ax.grid(alpha=0.3)
        if metric.percent:
            ax.set_ylim(-0.02, 1.02)
            ax.yaxis.set_major_formatter(matplotlib.ticker.PercentFormatter(1.0))
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    labelled = {}
    for ax in axes.flat:
        for line in ax.get_lines():
            labelled.setdefault(line.get_label(), line)
    fig.legend(list(labelled.values()), list(labelled), fontsize=8, loc="lower center", ncol=len(labelled))
    fig.suptitle(f"{suite.name}: mechanism diagnostics at each curve point (IQM over seeds)", fontsize=10)
    return save_figure(fig, path, rect=(0, 0.05, 1, 0.97))


def plot_suite(suite: SuiteResults, out_dir: Path) -> list[Path]:
    """Every figure of one suite under ``out_dir``."""
    if not suite.jobs:
        return []
    paths = []
    for metric in suite_metrics(float(suite.meta["milestone"])):
        paths.append(plot_learning_curves(suite, metric.key, metric.curve_title,
                                          out_dir / f"curve-{metric.key}.png", metric.percent))
    if suite.meta.get("ablation"):
        paths.append(plot_ablation(suite, out_dir / "ablation.png"))
    diagnostics = plot_diagnostics(suite, out_dir / "diagnostics.png")
    if diagnostics is not None:
        paths.append(diagnostics)
    paths.extend(plot_trajectories(suite, out_dir))
    return paths
