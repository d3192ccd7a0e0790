"""Figures of the stored study records (:mod:`kick_ros.core.study_records`).

* ``joint_loads``: |F| at the ankle, knee and hip and the wall's f_N over the kick (log
  scale, so the swing's loads and the impact's show together), and the same around the
  largest joint force (linear, zoomed);
* ``posture``: take-off velocity against the toe's effective normal mass (as a fraction of
  the leg's mass) and against the smallest singular value of the toe's joint Jacobian, at
  the contact start, per group of kicks (optimised Case 1, Case 2, random).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from kick_ros.core.study_records import StudyRecordError, read_record

from .errors import MissingDataError
from .style import JOINT_COLORS, JOINT_NAMES, mark_time, new_figure, save_png

__all__ = ["figure_joint_loads", "figure_posture", "render_study"]

_MARKERS = {"case1": ("o", "tab:red"), "case2": ("s", "tab:blue"), "random": (".", "0.55")}


def _array(block: Mapping[str, Any], key: str, where: str) -> np.ndarray:
    if not isinstance(block, Mapping) or key not in block:
        raise MissingDataError(f"{where}: no '{key}'")
    try:
        arr = np.asarray(block[key], dtype=float)
    except (TypeError, ValueError):
        raise MissingDataError(f"{where}.{key}: not a list of numbers") from None
    return arr


def _series(block: Mapping[str, Any], where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = _array(block, "t", where)
    mag = _array(block, "magnitude", where)
    f_n = _array(block, "f_N", where)
    if t.ndim != 1 or mag.shape != (t.size, 3) or f_n.shape != t.shape or t.size < 2:
        raise MissingDataError(f"{where}: expected t (n >= 2), magnitude (n, 3), f_N (n); got "
                               f"{t.shape}, {mag.shape}, {f_n.shape}")
    return t, mag, f_n


def figure_joint_loads(rec: Mapping[str, Any]):
    t, mag, f_n = _series(rec["series"], "series")
    tz, magz, f_nz = _series(rec["zoom"], "zoom")
    kick = rec.get("kick", {})
    fig = new_figure("joint_loads")
    top, bottom = fig.subplots(2, 1)
    for i, name in enumerate(JOINT_NAMES):
        top.plot(t * 1e3, np.maximum(mag[:, i], 1e-3), color=JOINT_COLORS[i], lw=1.0,
                 label=f"|F| {name}")
        bottom.plot(tz * 1e3, magz[:, i], color=JOINT_COLORS[i], lw=1.2, label=f"|F| {name}")
    top.plot(t * 1e3, np.maximum(f_n, 1e-3), color="k", ls="--", lw=0.8, label="f_N (wall)")
    bottom.plot(tz * 1e3, f_nz, color="k", ls="--", lw=0.8, label="f_N (wall)")
    top.set_yscale("log")
    top.set_ylim(1.0, max(10.0, float(np.max(np.concatenate([mag.ravel(), f_n]))) * 2))
    for ax in (top, bottom):
        for key, text in (("contact_start", "contact"), ("takeoff_time", "take-off")):
            v = kick.get(key)
            if v is not None and (ax is top or tz[0] <= v <= tz[-1]):
                mark_time(ax, v * 1e3, text)
        ax.grid(True, alpha=0.3)
        ax.set_ylabel("force (N)")
    top.set_xlim(0.0, t[-1] * 1e3)
    bottom.set_xlim(tz[0] * 1e3, tz[-1] * 1e3)
    top.legend(fontsize=8, loc="lower right", ncol=2)
    bottom.set_xlabel("t (ms)")
    peaks = rec["peaks"].get("peak_n", {})
    top.set_title(f"{rec.get('label', 'kick')}: joint forces (body i+1 on body i); "
                  f"v = {kick.get('takeoff_velocity', float('nan')):.4f} m/s, "
                  f"J = {kick.get('J', float('nan')):.4f}", fontsize=9)
    bottom.set_title("around the largest joint force: peaks " + ", ".join(
        f"{k} {v:.4g} N" for k, v in peaks.items()), fontsize=9)
    fig.tight_layout()
    return fig


def figure_posture(rec: Mapping[str, Any]):
    points = rec["points"]
    if not isinstance(points, list) or not points:
        raise MissingDataError("points: no kick in the record")
    fig = new_figure("posture_scatter")
    axes = fig.subplots(1, 3, sharey=True)
    keys = (("m_eff_ratio_impact", "effective normal mass at contact start / leg mass"),
            ("sigma_min_impact", "sigma_min of the toe Jacobian at contact start (m/rad)"),
            ("m_eff_mean_contact", "effective normal mass, f_N-weighted mean over contact (kg)"))
    groups = sorted({str(p.get("group")) for p in points}, key=lambda g: (g == "random", g))
    for ax, (key, label) in zip(axes, keys):
        for g in groups:
            sel = [p for p in points if str(p.get("group")) == g
                   and p.get(key) is not None and p.get("takeoff_velocity") is not None]
            marker, color = _MARKERS.get(g.split(":")[0], ("^", "tab:purple"))
            extra = ":" in g  # a constrained or special variant of its case: open markers
            if extra:
                marker = "^" if "strike" not in g else "x"
                color = f"C{3 + groups.index(g) % 7}"
            ax.plot([p[key] for p in sel], [p["takeoff_velocity"] for p in sel], marker,
                    color=color, ls="none", ms=4 if marker == "." else 5, alpha=0.8,
                    mfc="none" if extra and marker != "x" else color,
                    label=f"{g} ({len(sel)})")
        ax.set_xlabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[1].set_xscale("log")
    axes[0].set_ylabel("take-off velocity dG_y/dt (m/s)")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(rec.get("title", "take-off velocity against the posture"), fontsize=9)
    fig.tight_layout()
    return fig


def render_study(path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write the figure of the study record at ``path`` into ``out_dir``
    (``<record name>.png``)."""
    try:
        rec = read_record(path)
    except StudyRecordError as exc:
        raise MissingDataError(str(exc)) from None
    name = Path(path).stem
    try:
        fig = figure_joint_loads(rec) if rec["kind"] == "joint_loads" else figure_posture(rec)
    except MissingDataError as exc:
        raise MissingDataError(f"{path}: {exc}") from None
    return [save_png(fig, Path(out_dir) / f"{name}.png")]
