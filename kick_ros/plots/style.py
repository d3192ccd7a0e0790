"""Shared look of every figure: colours, sizes in pixels, saving, fault marks.

Figures are drawn with matplotlib's Agg backend (no display). Each figure kind has a fixed
size in pixels (:data:`SIZES_PX`), so a PNG's size tells which figure it is and pages that
show them side by side line up. Colours follow the paper's Fig. 7: ankle red, knee blue,
hip green.
"""
from __future__ import annotations

import io
import os
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import matplotlib

matplotlib.use("Agg")  # before pyplot is imported anywhere below us

from kick_ros.contract import PLAN_JOINTS  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .data import Fault

__all__ = ["DPI", "SIZES_PX", "JOINT_COLORS", "JOINT_NAMES", "new_figure", "save_png", "kick_time_end",
           "png_bytes", "mark_faults", "mark_time", "mark_gaps"]

#: Dots per inch of every PNG.
DPI = 100
#: Width and height in pixels of each figure kind (one panel; posture and comparison
#: figures grow in width by one panel per kick, see :func:`posture_size_px`).
SIZES_PX: dict[str, tuple[int, int]] = {
    "posture": (520, 760),        # Fig. 6, per panel
    "torques": (800, 500),        # Fig. 7
    "normal_force": (800, 720),   # Fig. 8: full history and the impact zoomed
    "bag_torques": (800, 820),    # planned vs realised torque, one row per joint
    "bag_angles": (800, 900),     # planned vs realised joint angles and rail
    "budget": (800, 480),         # int sum tau^2 dt of the forwarded commands
    "convergence": (800, 700),    # best velocity and feasible fraction per generation
    "animation": (480, 640),      # GIF frames
    "sweep": (800, 700),          # velocity vs a sweep's grid key, and the hit/push ratio
    "joint_loads": (800, 720),    # joint forces over a kick and around their peak
    "posture_scatter": (1200, 480),  # take-off velocity vs effective mass and sigma_min
}
#: Joint names in wire order (the contract's) and their colours (paper's Fig. 7).
JOINT_NAMES = PLAN_JOINTS
JOINT_COLORS = ("tab:red", "tab:blue", "tab:green")
FAULT_COLOR = "crimson"


def new_figure(kind: str, *, panels: int = 1) -> "Figure":
    """An empty figure of kind ``kind`` (a key of :data:`SIZES_PX`), ``panels`` wide."""
    from matplotlib.figure import Figure

    w, h = SIZES_PX[kind]
    return Figure(figsize=(w * panels / DPI, h / DPI), dpi=DPI)


def save_png(fig: "Figure", path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as a PNG of exactly its size in pixels (no tight bounding box),
    atomically (a reader never sees half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="png", dpi=DPI)
    tmp.replace(path)
    return path


def png_bytes(fig: "Figure") -> bytes:
    """The PNG encoding of ``fig`` (for pages with embedded images)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def mark_time(ax: "Axes", t: float | None, text: str, *, color: str = "0.4",
              style: str = ":", at: str = "top") -> None:
    """A vertical line at time ``t`` (s) labelled ``text`` at the ``top`` or ``bottom`` of
    the axes (two marks close together: put one at each end)."""
    if t is None:
        return
    ax.axvline(t, color=color, ls=style, lw=1.0, zorder=1)
    top = at == "top"
    ax.annotate(text, xy=(t, 1.0 if top else 0.0), xycoords=("data", "axes fraction"),
                xytext=(2, -2 if top else 2), textcoords="offset points", ha="left",
                va="top" if top else "bottom", fontsize=7, color=color, rotation=90,
                clip_on=True)


def mark_gaps(ax: "Axes", gaps: Sequence[tuple[float, float]], *,
              time_scale: float = 1.0) -> None:
    """Shade intervals (s) where a recording has no samples."""
    for k, (t0, t1) in enumerate(gaps):
        ax.axvspan(t0 * time_scale, t1 * time_scale, facecolor="none", edgecolor="0.7",
                   hatch="..", lw=0.0, zorder=0, label="no samples" if k == 0 else None)


def mark_faults(ax: "Axes", faults: Sequence["Fault"], *, label: bool = True,
                time_scale: float = 1.0) -> None:
    """Red vertical lines where faults were reported (with their message when ``label``).

    Args:
        time_scale: factor from s to the axes' time unit (1e3 for ms axes).
    """
    for k, fault in enumerate(faults):
        ax.axvline(fault.t * time_scale, color=FAULT_COLOR, lw=1.5, ls="-", zorder=5,
                   label="fault" if k == 0 else None)
        if label:
            text = fault.message if len(fault.message) <= 48 else fault.message[:45] + "..."
            ax.annotate(text, xy=(fault.t * time_scale, 0.98), xycoords=("data", "axes fraction"),
                        xytext=(-3, 0), textcoords="offset points", ha="right", va="top",
                        rotation=90, fontsize=7, color=FAULT_COLOR, clip_on=True)


def kick_time_end(*, t_f: float | None = None, events: Sequence[float | None] = (),
                  data_end: float | None = None) -> float:
    """Right end of a kick's time axis, s: the paper's 0.1 s when the torques and the
    take-off fit in it, else the next multiple of 0.02 s past them (10 % margin); never
    past the last sample."""
    import math

    marks = [v for v in [t_f, *events] if v is not None and math.isfinite(v)]
    latest = max(marks, default=0.0)
    end = 0.1 if latest <= 0.1 else math.ceil(latest * 1.1 / 0.02 - 1e-9) * 0.02
    if data_end is not None and math.isfinite(data_end) and data_end > 0.0:
        end = min(end, data_end)
    return end
