"""A sweep's table reduced over seeds: best and median velocity per grid value and case.

The x key of a sweep is its first numeric grid key other than ``seed`` (``alpha``, ``K``,
...); the other non-seed keys (``case`` among them) make the groups. Velocities in m/s.

A push (Case 2) cell whose toe left the wall before take-off (``contact_throughout`` false
in results.csv) is a strike, not a pressed push: Case 2's constraint (dphi1/dt < 0) allows
it, but it is another motion, so it is kept apart (:attr:`SweepPoint.strikes`) and left out
of the push's best and median.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .store import RESULTS_FILE, grid_keys_of, read_table

__all__ = ["SweepPoint", "SweepSummary", "summarize", "load_summary", "markdown_table"]


@dataclass(frozen=True)
class SweepPoint:
    """One x value of one group: every seed's velocity and their best, median.

    ``strikes``: velocities of push cells that left the wall (not in ``velocities``)."""

    x: float
    velocities: tuple[float, ...]
    failed: int
    strikes: tuple[float, ...] = ()

    @property
    def best(self) -> float:
        return max(self.velocities) if self.velocities else math.nan

    @property
    def median(self) -> float:
        return float(np.median(self.velocities)) if self.velocities else math.nan


@dataclass(frozen=True)
class SweepSummary:
    """``groups``: group label -> points in increasing x."""

    x_key: str
    groups: dict[str, list[SweepPoint]]

    def ratio(self, num: str, den: str, *, stat: str = "best") -> list[tuple[float, float]]:
        """(x, num / den) of a statistic where both groups have the x value."""
        a = {p.x: getattr(p, stat) for p in self.groups.get(num, [])}
        b = {p.x: getattr(p, stat) for p in self.groups.get(den, [])}
        return [(x, a[x] / b[x]) for x in sorted(set(a) & set(b)) if b[x] > 0]


def _number(text: str) -> float | None:
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def summarize(rows: Sequence[Mapping[str, str]], grid_keys: Sequence[str]) -> SweepSummary:
    """Reduce the rows of a results.csv over seeds."""
    numeric = [k for k in grid_keys if k != "seed" and rows
               and all(_number(r[k]) is not None for r in rows)]
    if not numeric:
        raise ValueError("the sweep has no numeric grid key besides seed to put on the x axis")
    x_key = numeric[0]
    group_keys = [k for k in grid_keys if k not in ("seed", x_key)]
    acc: dict[str, dict[float, list]] = {}
    for r in rows:
        label = ", ".join(r[k] if k == "case" else f"{k}={r[k]}" for k in group_keys) or "all"
        x = float(r[x_key])
        vel = _number(r["velocity"])
        slot = acc.setdefault(label, {}).setdefault(x, [[], 0, []])
        if vel is None:
            slot[1] += 1
        elif r.get("case") == "push" and r.get("contact_throughout") == "False":
            slot[2].append(vel)
        else:
            slot[0].append(vel)
    groups = {label: [SweepPoint(x, tuple(v), f, tuple(s)) for x, (v, f, s) in sorted(pts.items())]
              for label, pts in acc.items()}
    return SweepSummary(x_key=x_key, groups=groups)


def load_summary(root: str | Path) -> SweepSummary:
    """The summary of the sweep folder ``root`` (its sweep.yaml and results.csv)."""
    keys = grid_keys_of(root)
    if keys is None:
        raise ValueError(f"{root}: not a sweep folder (no sweep.yaml with a grid)")
    return summarize(read_table(Path(root) / RESULTS_FILE), keys)


def markdown_table(summary: SweepSummary, *, ratio: tuple[str, str] | None = ("impact", "push")
                   ) -> str:
    """A Markdown table: per x, each group's best and median (n seeds), and the ratio."""
    labels = list(summary.groups)
    xs = sorted({p.x for pts in summary.groups.values() for p in pts})
    head = [summary.x_key] + [f"{g}: best / median (n)" for g in labels]
    has_ratio = ratio is not None and all(r in summary.groups for r in ratio)
    if has_ratio:
        head += [f"{ratio[0]}/{ratio[1]} best", f"{ratio[0]}/{ratio[1]} median"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for x in xs:
        cells = [f"{x:g}"]
        for g in labels:
            p = next((q for q in summary.groups[g] if q.x == x), None)
            cells.append("" if p is None else f"{p.best:.4f} / {p.median:.4f} ({len(p.velocities)})")
        if has_ratio:
            for stat in ("best", "median"):
                r = dict(summary.ratio(ratio[0], ratio[1], stat=stat)).get(x)
                cells.append("" if r is None else f"{r:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
