"""One exception class per kind of failure of the figure and report tools.

Every message is one line that names the path, topic, file or column that is wrong or
missing. Plan files raise :class:`kick_ros.core.errors.PlanError` and unreadable bags
:class:`kick_ros.bag.errors.BagFormatError`; these classes cover the rest.
"""
from __future__ import annotations

from kick_ros.core.errors import KickError

__all__ = ["PlotError", "SourceError", "MissingDataError", "HistoryError", "OutputError"]


class PlotError(KickError):
    """Base class of every error of :mod:`kick_ros.plots`."""


class SourceError(PlotError, ValueError):
    """A SOURCE is neither a plan file, a run folder, a bag nor a history CSV."""


class MissingDataError(PlotError, ValueError):
    """A source lacks everything a figure needs (a bag without the kick's topics, a run
    folder without plan and bag, a joint state without the joint names of the contract)."""


class HistoryError(PlotError, ValueError):
    """An optimiser history CSV is malformed: missing column, non-numeric value, no rows."""


class OutputError(PlotError, OSError):
    """The output folder cannot be created or a figure cannot be written there."""
