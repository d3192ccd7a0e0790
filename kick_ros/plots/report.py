"""``report.html``: one self-contained page about a run (images embedded as base64).

It holds the run's summary table (take-off velocity predicted and realised, J, t_f,
take-off time, peak f_N, peak joint reaction forces, G_y(0.2 s), faults, seed and
settings), every figure :func:`kick_ros.plots.render.figure_specs` allows, and an
animated GIF of the kick drawn by the same code as Fig. 6.
"""
from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from kick_ros import __version__

from .animation import animation_bytes
from .bag_figures import budget_curve
from .data import KickData
from .render import figure_specs, posture_choice
from .style import png_bytes

__all__ = ["summary_rows", "peak_reactions", "build_report", "write_report"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;
max-width:1100px;color:#222;padding:0 1em}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:2em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;
text-align:left;vertical-align:top;font-size:0.92em}th{background:#f3f3f3}
td.num{text-align:right;font-family:ui-monospace,Menlo,Consolas,monospace}
figure{margin:1.2em 0}figcaption{font-size:0.9em;color:#444}img{max-width:100%;
border:1px solid #eee}pre{background:#f7f7f7;padding:0.6em;font-size:0.85em;overflow:auto}
.warn{color:#a40}.fault{color:#b00;font-weight:bold}
"""


def _fmt(value: Any, unit: str = "", digits: int = 5) -> str:
    if value is None:
        return "&ndash;"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            return "&ndash;"
        return html.escape(f"{v:.{digits}g}" + (f" {unit}" if unit else ""))
    return html.escape(str(value))


def peak_reactions(kick: KickData) -> dict[str, float] | None:
    """Largest joint reaction forces of the simulated kick over the horizon:
    ``|F|`` in N at the ankle, knee and hip, the rail's x force in N and its moment in N m
    (the paper's Q^c; sampled densely, the impact included)."""
    if kick.predicted is None or kick.predicted.reactions is None:
        return None
    r = kick.predicted.reactions.y
    out = {}
    for k, name in enumerate(("ankle", "knee", "hip")):
        out[name] = float(np.max(np.hypot(r[:, 2 * k], r[:, 2 * k + 1])))
    out["rail force"] = float(np.max(np.abs(r[:, 6])))
    out["rail moment"] = float(np.max(np.abs(r[:, 7])))
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value)


def _realised(kick: KickData) -> tuple[float | None, str, float | None]:
    """Realised take-off velocity, where it comes from, and take-off time."""
    rec = kick.recording
    t_rec = rec.series.takeoff_time if rec is not None else None
    v = kick.summary.get("realised_velocity")
    if _is_number(v):
        t = kick.summary.get("realised_takeoff_time")
        src = kick.summary.get("realised_velocity_source")
        return float(v), "summary.json" + (f" ({src})" if isinstance(src, str) else ""), \
            float(t) if _is_number(t) else t_rec
    if rec is not None:
        dv = rec.diagnostic_float("takeoff_realised_mps")
        if dv is not None:
            return dv, "/diagnostics (monitor)", rec.diagnostic_float("takeoff_time_s") or t_rec
        if rec.series.takeoff_velocity is not None:
            return rec.series.takeoff_velocity, "recorded samples", t_rec
    return None, "", t_rec


def summary_rows(kick: KickData) -> list[tuple[str, str, str]]:
    """The summary table: (quantity, predicted or planned, realised or recorded) as HTML."""
    res, plan, rec = kick.result, kick.plan, kick.recording
    rows: list[tuple[str, str, str]] = []
    v_pred = res.takeoff_velocity if res is not None else kick.summary.get("predicted_velocity")
    v_real, v_src, t_real = _realised(kick)
    ratio = ""
    if isinstance(v_pred, (int, float)) and v_real is not None and v_pred:
        ratio = f" ({100.0 * (v_real / v_pred - 1.0):+.2f} % vs predicted)"
    rows.append(("take-off velocity dG_y/dt", _fmt(v_pred, "m/s"),
                 _fmt(v_real, "m/s") + html.escape(ratio) +
                 (f" <small>from {html.escape(v_src)}</small>" if v_src else "")))
    zoh = kick.summary.get("predicted_zoh_velocity")
    if _is_number(zoh):
        rows.append(("take-off velocity, torques held over each control period",
                     _fmt(zoh, "m/s"), ""))
    rows.append(("take-off time", _fmt(res.takeoff_time if res else None, "s"),
                 _fmt(t_real, "s")))
    j_applied = kick.summary.get("J_applied")
    if j_applied is None and rec is not None and rec.commands is not None:
        j_applied = float(budget_curve(rec.commands).y[-1])
    rows.append(("torque consumption J (N^2 m^2 s)", _fmt(plan.J if plan else None),
                 _fmt(j_applied) + (" <small>applied</small>" if j_applied is not None else "")))
    rows.append(("t_f (torque duration)", _fmt(plan.t_f if plan else None, "s"), ""))
    if plan is not None:
        rows.append(("initial angles phi0 (rad)", html.escape(
            ", ".join(f"{v:.4f}" for v in plan.phi0)), ""))
        rows.append(("harmonics h", _fmt(plan.h), ""))
    rec_peak = None
    if rec is not None and rec.series.normal_force is not None and len(rec.series.normal_force):
        rec_peak = float(np.nanmax(rec.series.normal_force.y))
    rows.append(("peak normal force f_N", _fmt(res.peak_normal_force if res else None, "N"),
                 _fmt(rec_peak, "N") + (" <small>max of samples</small>" if rec_peak is not None
                                         else "")))
    rows.append(("contact (start to take-off)",
                 html.escape(f"{res.contact_start:.6f} to {res.contact_end:.6f} s")
                 if res is not None and res.contact_start is not None and
                 res.contact_end is not None else "&ndash;",
                 html.escape(f"{rec.series.contact_window[0]:.4f} to "
                             f"{rec.series.contact_window[1]:.4f} s")
                 if rec is not None and rec.series.contact_window else ""))
    rows.append(("G_y at 0.2 s", _fmt(res.G_y_at_0_2 if res else None, "m"), ""))
    if res is not None:
        rows.append(("dphi1/dt max, min (rad/s)", html.escape(
            f"{res.max_dphi1:.4g}, {res.min_dphi1:.4g}"), ""))
    peaks = peak_reactions(kick)
    if peaks is not None:
        for name, value in peaks.items():
            unit = "N m" if name == "rail moment" else "N"
            label = f"peak joint reaction, {name}" if name in ("ankle", "knee", "hip") else \
                f"peak {name} on the torso"
            rows.append((label, _fmt(value, unit), ""))
    faults = list(kick.summary.get("faults") or []) if isinstance(kick.summary.get("faults"),
                                                                  list) else []
    bag_faults = [f"{f.t:.4f} s: {f.message}" for f in kick.faults]
    shown = bag_faults or [str(f) for f in faults]
    if rec is not None or kick.summary:
        rows.append(("faults", "", "<span class='fault'>" + "<br>".join(
            html.escape(f) for f in shown) + "</span>" if shown else "none"))
    extra = dict(plan.extra) if plan is not None else {}
    for key in ("case", "seed", "score", "preset"):
        if key in extra:
            rows.append((key, _fmt(extra[key]), ""))
    return rows


def _settings_block(kick: KickData) -> str:
    doc: dict[str, Any] = {}
    if kick.plan is not None:
        doc["plan extra keys"] = {k: v for k, v in kick.plan.extra.items()}
    for name, content in kick.documents.items():
        doc[name] = content
    if kick.summary and "summary.json" not in doc:
        doc["summary.json"] = kick.summary
    doc["robot"] = kick.params.to_mapping()
    if kick.recording is not None:
        doc["bag"] = {"path": str(kick.recording.path), "messages": kick.recording.counts,
                      "missing topics": list(kick.recording.missing),
                      "time base": kick.recording.time_base}
    return "<pre>" + html.escape(json.dumps(doc, indent=2, default=str)) + "</pre>"


def _img(data: bytes, mime: str, alt: str) -> str:
    b64 = base64.b64encode(data).decode("ascii")
    return f"<img src=\"data:{mime};base64,{b64}\" alt=\"{html.escape(alt)}\">"


def build_report(kick: KickData, *, animation: bool = True, frame_dt: float = 0.002,
                 extra_warnings: Sequence[str] = ()) -> str:
    """The HTML text of the report of ``kick``."""
    specs, skipped = figure_specs(kick)
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>kick report: {html.escape(kick.name)}</title><style>{_CSS}</style>"
             f"</head><body>",
             f"<h1>Kick report: {html.escape(kick.name)}</h1>",
             f"<p>Source <code>{html.escape(str(kick.source))}</code> ({html.escape(kick.kind)})"
             f"; written {html.escape(_dt.datetime.now().isoformat(timespec='seconds'))} by "
             f"kick_ros {html.escape(__version__)}.</p>"]
    notes = list(kick.warnings) + list(skipped) + list(extra_warnings)
    if notes:
        parts.append("<ul class='warn'>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes)
                     + "</ul>")
    if kick.kind != "history":
        parts.append("<h2>Summary</h2><table><tr><th>quantity</th><th>predicted / planned</th>"
                     "<th>realised / recorded</th></tr>")
        for name, a, b in summary_rows(kick):
            parts.append(f"<tr><th>{html.escape(name)}</th><td class='num'>{a}</td>"
                         f"<td class='num'>{b}</td></tr>")
        parts.append("</table>")
    if animation:
        main, _ = posture_choice(kick)
        if main is not None:
            gif = animation_bytes(main, kick.params, frame_dt=frame_dt,
                                  title=f"{kick.name} ({main.label})")
            parts.append("<h2>Animation</h2><figure>" + _img(gif, "image/gif", "kick animation")
                         + f"<figcaption>The {html.escape(main.label)} kick, one frame every "
                         f"{frame_dt * 1e3:g} ms of kick time (played slowed down), the frame "
                         "of the peak contact force added; red arrow: f_N.</figcaption>"
                         "</figure>")
    parts.append("<h2>Figures</h2>")
    for spec in specs:
        fig = spec.build()
        parts.append("<figure>" + _img(png_bytes(fig), "image/png", spec.name) +
                     f"<figcaption>{html.escape(spec.caption)} "
                     f"(<code>{spec.name}.png</code>)</figcaption></figure>")
    parts.append("<h2>Settings</h2>" + _settings_block(kick))
    parts.append("</body></html>\n")
    return "\n".join(parts)


def write_report(kick: KickData, path: str | os.PathLike[str], **options) -> Path:
    """Write :func:`build_report` to ``path`` atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = build_report(kick, **options)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path
