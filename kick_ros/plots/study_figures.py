"""Figures of the stored study records (:mod:`kick_ros.core.study_records`).

* ``joint_loads``: |F| at the ankle, knee and hip and the wall's f_N over the kick (log
  scale, so the swing's loads and the impact's show together), and the same around the
  largest joint force (linear, zoomed);
* ``posture``: take-off velocity against the toe's effective normal mass (as a fraction of
  the leg's mass) and against the smallest singular value of the toe's joint Jacobian, at
  the contact start, per group of kicks (optimised Case 1, Case 2, random);
* ``soft_toe``: take-off velocity and peak normal force against the contact stiffness K
  per case (and damping), and velocity against peak force with the Pareto front;
* ``repeated_hits``: f_N and dG_y/dt over a kick with several contacts, and the leg at each
  contact start.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from kick_ros.core.study_records import StudyRecordError, read_record

from .errors import MissingDataError
from .style import JOINT_COLORS, JOINT_NAMES, mark_time, new_figure, save_png

__all__ = ["figure_joint_loads", "figure_posture", "figure_soft_toe", "figure_repeated_hits",
           "render_study"]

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


def _points(rec: Mapping[str, Any]) -> list:
    points = rec["points"]
    if not isinstance(points, list) or not points:
        raise MissingDataError("points: no kick in the record")
    return points


def figure_posture(rec: Mapping[str, Any]):
    points = _points(rec)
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


def figure_soft_toe(rec: Mapping[str, Any]):
    points = _points(rec)
    need = ("case", "K", "velocity", "peak_f_N")
    for i, p in enumerate(points):
        if not isinstance(p, Mapping) or any(p.get(k) is None for k in need):
            raise MissingDataError(f"points[{i}]: needs {', '.join(need)}")
    fig = new_figure("posture_scatter")
    ax_v, ax_f, ax_p = fig.subplots(1, 3)
    style = {"impact": ("o", "tab:red", "Case 1 hit"), "push": ("s", "tab:blue", "Case 2 push")}
    groups = sorted({(str(p["case"]), float(p.get("c_HC") or 0.0)) for p in points})
    for case, c in groups:
        sel = [p for p in points if p["case"] == case and float(p.get("c_HC") or 0.0) == c
               and p.get("motion") != "strike"]
        if not sel:
            continue
        marker, color, name = style.get(case, ("^", "tab:purple", case))
        label = name + ("" if c == 0.0 else f", c_HC = {c:g} s/m")
        mfc = color if c == 0.0 else "none"
        K = np.array([p["K"] for p in sel])
        v = np.array([p["velocity"] for p in sel])
        f = np.array([p["peak_f_N"] for p in sel])
        for ax, y in ((ax_v, v), (ax_f, f)):
            ax.plot(K, y, marker, color=color, mfc=mfc, ls="none", alpha=0.8, label=label)
            ks = np.unique(K)
            best = [np.max(y[K == k]) if ax is ax_v else f[K == k][np.argmax(v[K == k])]
                    for k in ks]
            ax.plot(ks, best, "-", color=color, lw=0.8, alpha=0.6 if c == 0.0 else 0.3)
        ax_p.plot(f, v, marker, color=color, mfc=mfc, ls="none", alpha=0.8, label=label)
        order = sorted(range(len(sel)), key=lambda i: (f[i], -v[i]))
        fx, fy, top = [], [], -np.inf
        for i in order:
            if v[i] > top:
                fx.append(f[i]); fy.append(v[i]); top = v[i]
        ax_p.step(fx, fy, where="post", color=color, lw=1.0, alpha=0.7)
    strikes = [p for p in points if p.get("motion") == "strike"]
    if strikes:
        ax_p.plot([p["peak_f_N"] for p in strikes], [p["velocity"] for p in strikes], "x",
                  color="0.3", ls="none", label=f"Case 2 strike ({len(strikes)})")
    for ax in (ax_v, ax_f):
        ax.set_xscale("log")
        ax.set_xlabel("contact stiffness K (N/m)", fontsize=8)
        ax.grid(True, alpha=0.3, which="both")
    ax_f.set_yscale("log")
    ax_p.set_xscale("log")
    ax_v.set_ylabel("take-off velocity (m/s)")
    ax_f.set_ylabel("peak normal force f_N (N)")
    ax_p.set_xlabel("peak normal force f_N (N); line: the Pareto front", fontsize=8)
    ax_p.set_ylabel("take-off velocity (m/s)")
    ax_p.grid(True, alpha=0.3, which="both")
    ax_v.legend(fontsize=7, loc="best")
    fig.suptitle(rec.get("title", "an elastic toe"), fontsize=9)
    fig.tight_layout()
    return fig


def figure_repeated_hits(rec: Mapping[str, Any]):
    ser = rec["series"]
    t = _array(ser, "t", "series")
    f_n = _array(ser, "f_N", "series")
    dgy = _array(ser, "dG_y", "series")
    if t.ndim != 1 or t.size < 2 or f_n.shape != t.shape or dgy.shape != t.shape:
        raise MissingDataError("series: expected t (n >= 2), f_N (n), dG_y (n)")
    legs = rec["legs"]
    if not isinstance(legs, list) or not legs:
        raise MissingDataError("legs: no posture in the record")
    fig = new_figure("posture_scatter")
    ax_f, ax_l = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.2, 1]})
    ax_f.plot(t * 1e3, f_n / 1e3, color="k", lw=0.9, label="f_N (max per 50 us)")
    ax_v = ax_f.twinx()
    ax_v.plot(t * 1e3, dgy, color="tab:red", lw=1.2, label="dG_y/dt")
    ax_v.set_ylabel("dG_y/dt (m/s)", color="tab:red")
    for k, c in enumerate(rec["contacts"]):
        ax_f.annotate(f"{k + 1}: {c['peak_f_N'] / 1e3:.1f} kN\n-> {c['dG_y_after']:.3f} m/s",
                      (c["from_s"] * 1e3, c["peak_f_N"] / 1e3), fontsize=7,
                      xytext=(4, -18), textcoords="offset points")
    ax_f.set_xlabel("t (ms)")
    ax_f.set_ylabel("normal force f_N (kN)")
    ax_f.set_xlim(0.0, t[-1] * 1e3)
    ax_f.grid(True, alpha=0.3)
    first, last = rec.get("first_takeoff") or {}, rec.get("last_takeoff") or {}
    ax_f.set_title(f"first take-off {first.get('v', float('nan')):.4f} m/s, after the last "
                   f"contact {last.get('v', float('nan')):.4f} m/s; J = {rec.get('J', float('nan')):.4f}",
                   fontsize=9)
    cmap = __import__("matplotlib").colormaps["viridis"]
    for i, leg in enumerate(legs):
        pts = np.asarray(leg["points"], dtype=float)
        if pts.shape != (5, 2):
            raise MissingDataError(f"legs[{i}].points: expected (5, 2), got {pts.shape}")
        ax_l.plot(pts[:, 0], pts[:, 1], "-o", ms=2.5, lw=1.2, color=cmap(i / max(1, len(legs) - 1)),
                  label=f"t = {leg['t'] * 1e3:.1f} ms")
    ax_l.axhspan(-0.05, 0.0, color="0.85")
    ax_l.axhline(0.0, color="k", lw=1.0)
    # the foot and the lower leg (the thigh and torso stand almost straight up)
    ax_l.set_xlim(-0.2, 0.2)
    ax_l.set_ylim(-0.04, 0.36)
    ax_l.set_aspect("equal", adjustable="box")
    ax_l.set_xlabel("x (m)")
    ax_l.set_ylabel("y (m), wall at y = 0")
    ax_l.grid(True, alpha=0.3)
    ax_l.legend(fontsize=7, loc="upper left")
    ax_l.set_title("foot and lower leg at t = 0, each contact start, the last take-off",
                   fontsize=8)
    fig.suptitle(rec.get("title", "repeated hits"), fontsize=9)
    fig.tight_layout()
    return fig


_FIGURES = {"joint_loads": figure_joint_loads, "posture": figure_posture,
            "soft_toe": figure_soft_toe, "repeated_hits": figure_repeated_hits}


def render_study(path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write the figure of the study record at ``path`` into ``out_dir``
    (``<record name>.png``)."""
    try:
        rec = read_record(path)
    except StudyRecordError as exc:
        raise MissingDataError(str(exc)) from None
    name = Path(path).stem
    try:
        fig = _FIGURES[rec["kind"]](rec)
    except MissingDataError as exc:
        raise MissingDataError(f"{path}: {exc}") from None
    return [save_png(fig, Path(out_dir) / f"{name}.png")]
