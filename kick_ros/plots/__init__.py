"""Pictures of a kick: the paper's figures from a plan, a run folder or a bag, and a report.

* :func:`load_source` reads a SOURCE (plan file, ``kick run`` folder, MCAP bag, history
  CSV) into one :class:`KickData`;
* :func:`render_figures` writes the PNGs it allows (Fig. 6 posture, Fig. 7 torques,
  Fig. 8 normal force, bag figures, convergence), :func:`write_report` the self-contained
  ``report.html`` with an animated GIF.

matplotlib runs with the Agg backend (no display); figures are ``matplotlib.figure.Figure``
objects that never touch pyplot's global state.
"""
from . import style as _style  # noqa: F401  (selects the Agg backend first)
from .data import Fault, History, KickData, KickSeries, PlanPoints, Recording, Signal
from .errors import HistoryError, MissingDataError, PlotError, SourceError
from .render import RenderResult, figure_specs, render_comparison, render_figures
from .report import build_report, write_report
from .sources import load_source

__all__ = ["load_source", "render_figures", "render_comparison", "figure_specs",
           "write_report", "build_report", "RenderResult", "KickData", "KickSeries",
           "Recording", "Signal", "Fault", "History", "PlanPoints", "PlotError",
           "SourceError", "MissingDataError", "HistoryError"]
