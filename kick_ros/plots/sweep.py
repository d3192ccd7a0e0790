"""A sweep folder's figure: take-off velocity against the grid key, per case.

Top: every seed's velocity (dots), the best over seeds (line) and the median (dashed) per
group, a push that left the wall before take-off (a strike, see
:mod:`kick_ros.sweep.summary`) as a cross outside the push's lines; bottom: the ratio impact / push of the best and of the median (when the sweep has
both cases). A log x axis when the grid values span more than a factor of 10.
"""
from __future__ import annotations

import os
from pathlib import Path

from kick_ros.sweep.store import grid_keys_of
from kick_ros.sweep.summary import SweepSummary, load_summary

from .errors import MissingDataError
from .style import new_figure, save_png

__all__ = ["is_sweep_folder", "figure_sweep", "render_sweep"]

UNITS = {"alpha": "N^2 m^2 s", "K": "N/m", "contact_stiffness_n_per_m": "N/m", "mu": "-",
         "t_f_max_s": "s"}


def is_sweep_folder(path: str | os.PathLike[str]) -> bool:
    """A folder written by ``kick sweep`` (sweep.yaml and results.csv)."""
    p = Path(path)
    return p.is_dir() and (p / "results.csv").is_file() and grid_keys_of(p) is not None


def figure_sweep(summary: SweepSummary, *, title: str = ""):
    fig = new_figure("sweep")
    has_ratio = "impact" in summary.groups and "push" in summary.groups
    axes = fig.subplots(2 if has_ratio else 1, 1, sharex=True, squeeze=False,
                        gridspec_kw={"height_ratios": [2, 1]} if has_ratio else None)[:, 0]
    ax = axes[0]
    xs = sorted({p.x for pts in summary.groups.values() for p in pts})
    log = xs and min(xs) > 0 and max(xs) / min(xs) > 10
    for i, (label, pts) in enumerate(summary.groups.items()):
        color = f"C{i}"
        for p in pts:
            ax.plot([p.x] * len(p.velocities), p.velocities, ".", color=color, alpha=0.45, ms=5)
        strikes = [(p.x, v) for p in pts for v in p.strikes]
        if strikes:
            ax.plot([x for x, _ in strikes], [v for _, v in strikes], "x", color=color, ms=8,
                    label=f"{label}: strike (left the wall), {len(strikes)} cell(s)")
            label = f"{label} (pressed)"
        ax.plot([p.x for p in pts], [p.best for p in pts], "-o", color=color,
                label=f"{label}: best of {max(len(p.velocities) for p in pts)} seeds")
        ax.plot([p.x for p in pts], [p.median for p in pts], "--", color=color, alpha=0.8,
                label=f"{label}: median")
    ax.set_ylabel("take-off velocity dG_y/dt (m/s)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    if title:
        ax.set_title(title)
    if has_ratio:
        rx = axes[1]
        for stat, style in (("best", "-o"), ("median", "--s")):
            pairs = summary.ratio("impact", "push", stat=stat)
            rx.plot([x for x, _ in pairs], [r for _, r in pairs], style, color="k",
                    label=f"impact / push ({stat})")
        rx.set_ylabel("hit / push")
        rx.grid(True, alpha=0.3)
        rx.legend(fontsize=8, loc="upper left")
    unit = UNITS.get(summary.x_key)
    axes[-1].set_xlabel(summary.x_key + (f" ({unit})" if unit else ""))
    if log:
        axes[-1].set_xscale("log")
    fig.tight_layout()
    return fig


def render_sweep(root: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``out_dir/sweep_<key>.png`` for the sweep folder ``root``."""
    try:
        summary = load_summary(root)
    except ValueError as exc:
        raise MissingDataError(f"{root}: {exc}") from None
    if not summary.groups:
        raise MissingDataError(f"{root}: results.csv has no finished cell")
    fig = figure_sweep(summary, title=f"{Path(root).name}: best take-off velocity vs {summary.x_key}")
    return [save_png(fig, Path(out_dir) / f"sweep_{summary.x_key}.png")]
