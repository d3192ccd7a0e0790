"""Which figures a source can give, and writing them as PNG files.

:func:`figure_specs` lists, for one :class:`~kick_ros.plots.data.KickData`, every figure
its data allows and a one-line reason for each one it cannot make (a bag without
``/toe_force/wrench`` gives no Fig. 8, and says so). :func:`render_figures` writes them.

Files (fixed pixel sizes, :data:`kick_ros.plots.style.SIZES_PX`):
``posture.png`` (Fig. 6), ``torques.png`` (Fig. 7), ``normal_force.png`` (Fig. 8); with a
bag ``bag_torques.png``, ``bag_angles.png``, ``budget.png``; with optimiser histories
``convergence.png``; over several sources ``posture_compare.png`` and
``convergence_seeds.png``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

from .bag_figures import figure_bag_angles, figure_bag_torques, figure_budget
from .contact import figure_normal_force
from .convergence import figure_convergence, figure_convergence_groups
from .data import History, KickData, KickSeries
from .posture import figure_posture
from .style import save_png
from .torques import figure_torques

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["FigureSpec", "RenderResult", "figure_specs", "render_figures",
           "render_comparison", "posture_choice"]


@dataclass(frozen=True)
class FigureSpec:
    """One figure that can be drawn: file stem, caption, and the function drawing it."""

    name: str
    caption: str
    build: Callable[[], "Figure"]


@dataclass
class RenderResult:
    """Files written and the figures skipped (one line each, naming what was missing)."""

    written: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def posture_choice(kick: KickData) -> tuple[KickSeries | None, KickSeries | None]:
    """The series to draw in Fig. 6 and its faint reference: the recorded kick with the
    prediction behind it, or the prediction alone."""
    rec = kick.recording.series if kick.recording is not None else None
    if rec is not None and rec.posture is not None:
        return rec, kick.predicted if kick.predicted is not None and \
            kick.predicted.posture is not None else None
    if kick.predicted is not None and kick.predicted.posture is not None:
        return kick.predicted, None
    return None, None


def _posture_title(kick: KickData, series: KickSeries) -> str:
    v = series.takeoff_velocity
    speed = f", take-off {v:.4g} m/s" if v is not None else ""
    return f"{kick.name} ({series.label}{speed})"


def figure_specs(kick: KickData) -> tuple[list[FigureSpec], list[str]]:
    """The figures ``kick`` allows and why the others are skipped."""
    specs: list[FigureSpec] = []
    skipped: list[str] = []
    rec = kick.recording
    where = str(rec.path) if rec is not None else str(kick.source)
    if kick.kind != "history":
        main, ghost = posture_choice(kick)
        if main is not None:
            specs.append(FigureSpec(
                "posture", "Fig. 6: posture every 0.02 s from 0 to 0.1 s and at 0.2 s; black "
                "dots: centre of gravity" + ("; dashed grey: the plan's prediction"
                                              if ghost is not None else ""),
                lambda: figure_posture([(_posture_title(kick, main), main, ghost)], kick.params)))
        else:
            skipped.append(f"posture.png: {where} has no /joint_states with ankle, knee, hip "
                           "and rail")
        has_torque = (kick.main_series is not None and kick.main_series.torque is not None) or \
            (kick.predicted is not None and kick.predicted.torque is not None)
        if has_torque:
            specs.append(FigureSpec("torques", "Fig. 7: joint torques (ankle red, knee blue, "
                                    "hip green)", lambda: figure_torques(kick)))
        else:
            skipped.append(f"torques.png: {where} has no /effort_controller/commands and no "
                           "joint efforts")
        has_force = kick.predicted is not None or (rec is not None and
                                                   rec.series.normal_force is not None)
        if has_force:
            specs.append(FigureSpec("normal_force", "Fig. 8: normal contact force, the impact "
                                    "zoomed below", lambda: figure_normal_force(kick)))
        else:
            skipped.append(f"normal_force.png: {where} has no /toe_force/wrench")
    if rec is not None:
        if rec.commands is not None or rec.requests is not None or rec.joint_effort is not None:
            specs.append(FigureSpec("bag_torques", "Planned vs realised torques per joint",
                                    lambda: figure_bag_torques(kick)))
        else:
            skipped.append(f"bag_torques.png: {where} has no torque topic")
        if rec.joint_angles is not None:
            specs.append(FigureSpec("bag_angles", "Planned vs measured joint angles and rail",
                                    lambda: figure_bag_angles(kick)))
        else:
            skipped.append(f"bag_angles.png: {where} has no usable /joint_states")
        if rec.commands is not None:
            specs.append(FigureSpec("budget", "Torque budget used by the forwarded commands "
                                    "(faults in red)", lambda: figure_budget(kick)))
        else:
            skipped.append(f"budget.png: {where} has no /effort_controller/commands")
    if kick.histories:
        specs.append(FigureSpec(
            "convergence", "Optimiser convergence: best velocity and feasible fraction per "
            "generation" + (f", {len(kick.histories)} seeds" if len(kick.histories) > 1 else ""),
            lambda: figure_convergence(kick.histories, title=kick.name)))
    return specs, skipped


def render_figures(kick: KickData, out_dir: str | os.PathLike[str]) -> RenderResult:
    """Write every figure ``kick`` allows into ``out_dir`` as ``<name>.png``."""
    out = Path(out_dir)
    specs, skipped = figure_specs(kick)
    result = RenderResult(skipped=list(skipped))
    for spec in specs:
        fig = spec.build()
        result.written.append(save_png(fig, out / f"{spec.name}.png"))
    return result


def render_comparison(kicks: Sequence[KickData], out_dir: str | os.PathLike[str]) -> RenderResult:
    """Figures across several sources: Fig. 6 side by side (the paper's (a), (b)) and,
    when two or more sources hold optimiser histories, each source's spread over its
    seeds on one figure (one colour per source)."""
    out = Path(out_dir)
    result = RenderResult()
    panels = []
    for kick in kicks:
        main, ghost = posture_choice(kick)
        if main is not None:
            panels.append((_posture_title(kick, main), main, ghost))
    if len(panels) >= 2:
        params = kicks[0].params
        result.written.append(save_png(figure_posture(panels, params),
                                       out / "posture_compare.png"))
    groups: list[tuple[str, Sequence[History]]] = [(k.name, k.histories) for k in kicks
                                                    if k.histories]
    if len(groups) >= 2:  # one spread per source: seeds of different runs are not pooled
        result.written.append(save_png(figure_convergence_groups(groups),
                                       out / "convergence_seeds.png"))
    return result
