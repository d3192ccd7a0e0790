"""Convergence of the optimiser: best take-off velocity and feasible fraction per
generation, for one seed or the spread over several.

With several histories each seed is a thin line and the median over seeds a thick one,
with the band between the lowest and highest seed shaded (generations where a seed has
no feasible individual yet, ``nan``, are left out of that generation's statistics).
Several groups of seeds (e.g. Case 1 and Case 2) get one colour, one median and one band
each (:func:`figure_convergence_groups`): seeds of different problems are never pooled.
"""
from __future__ import annotations

import re
import warnings
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .data import History
from .style import new_figure

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["seed_spread", "final_best", "natural_key", "figure_convergence",
           "figure_convergence_groups", "MAX_SEED_LABELS"]

#: Above this many seeds, single seeds get no legend entry (the legend would hide the
#: curves); they are thin lines under the median and the band.
MAX_SEED_LABELS = 8


def natural_key(text: str) -> tuple:
    """Sort key putting ``seed2`` before ``seed10``."""
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", text))


def seed_spread(histories: Sequence[History], field: str) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray, np.ndarray]:
    """Per generation: (generations, min, median, max) of ``field`` over the histories,
    aligned on the generation number (nan where no history has a value)."""
    gens = np.unique(np.concatenate([h.generation for h in histories]))
    table = np.full((len(histories), gens.size), np.nan)
    for i, h in enumerate(histories):
        idx = np.searchsorted(gens, h.generation)
        table[i, idx] = getattr(h, field)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-nan generations
        return gens, np.nanmin(table, axis=0), np.nanmedian(table, axis=0), \
            np.nanmax(table, axis=0)


def final_best(histories: Sequence[History]) -> np.ndarray:
    """The last finite best velocity of each history (nan if it never had one), m/s."""
    return np.array([h.best_velocity[np.isfinite(h.best_velocity)][-1]
                     if np.isfinite(h.best_velocity).any() else np.nan for h in histories])


def _spread_text(histories: Sequence[History]) -> str:
    ok = final_best(histories)
    ok = ok[np.isfinite(ok)]
    if not ok.size:
        return f"{len(histories)} seeds, none feasible"
    return (f"{len(histories)} seeds, final best {np.median(ok):.4g} m/s median, "
            f"{ok.min():.4g} to {ok.max():.4g}")


def _draw_spread(vax: "Axes", fax: "Axes", histories: Sequence[History], color,
                 name: str | None) -> None:
    """Band (min to max) and median over ``histories`` on both axes."""
    for ax, field in ((vax, "best_velocity"), (fax, "feasible_fraction")):
        g, lo, med, hi = seed_spread(histories, field)
        top = ax is vax
        ax.fill_between(g, lo, hi, color=color, alpha=0.18, lw=0,
                        label=(f"{name}: min to max" if name else "min to max over seeds")
                        if top else None)
        ax.plot(g, med, color=color, lw=2.2, zorder=4,
                label=(f"{name}: median of {len(histories)} seeds" if name else "median")
                if top else None)


def _finish(fig: "Figure", vax: "Axes", fax: "Axes", *, legend_cols: int = 1) -> None:
    vax.set_ylabel("best take-off velocity (m/s)")
    vax.grid(True, lw=0.3, alpha=0.5)
    vax.legend(loc="upper left", fontsize=7, ncol=legend_cols, framealpha=0.85)
    fax.set_ylabel("feasible fraction")
    fax.set_ylim(-0.02, 1.02)
    fax.set_xlabel("generation")
    fax.grid(True, lw=0.3, alpha=0.5)
    fig.subplots_adjust(left=0.1, right=0.88, top=0.94, bottom=0.08, hspace=0.1)


def figure_convergence(histories: Sequence[History], *, title: str = "") -> "Figure":
    """Best velocity (top) and feasible fraction (bottom) per generation; 800 x 700 px."""
    if not histories:
        raise ValueError("figure_convergence: no history given")
    histories = sorted(histories, key=lambda h: natural_key(h.label))
    fig = new_figure("convergence")
    vax, fax = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1.4, 1.0]})
    many = len(histories) > 1
    labelled = len(histories) <= MAX_SEED_LABELS
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    for i, h in enumerate(histories):
        color = cmap(i % 10) if labelled else "0.45"
        lw, alpha = (0.9, 0.7) if many else (1.6, 1.0)
        if not labelled:
            lw, alpha = 0.6, 0.45
        label = h.label if labelled else (f"{len(histories)} seeds, one thin line each"
                                          if i == 0 else None)
        vax.plot(h.generation, h.best_velocity, color=color, lw=lw, alpha=alpha, label=label)
        fax.plot(h.generation, h.feasible_fraction, color=color, lw=lw, alpha=alpha)
    if many:
        _draw_spread(vax, fax, histories, "k", None)
        vax.set_title(f"{title + ': ' if title else ''}{_spread_text(histories)}", fontsize=10)
    else:
        h = histories[0]
        fin = h.best_velocity[np.isfinite(h.best_velocity)]
        who = h.label if not title or title == h.label else f"{title}: {h.label}"
        vax.set_title(f"{who}, final best {fin[-1]:.4g} m/s" if fin.size else
                      f"{who}: no feasible kick", fontsize=10)
    beta = [h for h in histories if np.isfinite(h.beta).any()]
    if beta and not many:
        bax = fax.twinx()
        bax.plot(beta[0].generation, beta[0].beta, color="tab:gray", ls="--", lw=1.0)
        bax.set_ylabel("budget tolerance beta, dashed (N$^2$ m$^2$ s)", fontsize=8,
                       color="tab:gray")
        bax.set_ylim(bottom=0.0)
        bax.tick_params(axis="y", labelsize=8, colors="tab:gray")
    _finish(fig, vax, fax, legend_cols=2 if labelled and len(histories) > 5 else 1)
    return fig


def figure_convergence_groups(groups: Sequence[tuple[str, Sequence[History]]], *,
                              title: str = "") -> "Figure":
    """The spread over seeds of each group (name, histories), one colour per group, on
    one figure; 800 x 700 px. A group of one history is drawn as that line alone."""
    groups = [(name, list(h)) for name, h in groups if h]
    if not groups:
        raise ValueError("figure_convergence_groups: no history given")
    fig = new_figure("convergence")
    vax, fax = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1.4, 1.0]})
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    texts = []
    for i, (name, hs) in enumerate(groups):
        color = cmap(i % 10)
        for h in hs:
            vax.plot(h.generation, h.best_velocity, color=color, lw=0.5, alpha=0.35)
            fax.plot(h.generation, h.feasible_fraction, color=color, lw=0.5, alpha=0.35)
        if len(hs) > 1:
            _draw_spread(vax, fax, hs, color, name)
        else:
            vax.plot(hs[0].generation, hs[0].best_velocity, color=color, lw=2.0,
                     label=f"{name}: {hs[0].label}")
        texts.append(f"{name}: {_spread_text(hs)}")
    head = f"{title}\n" if title else ""
    vax.set_title(head + "\n".join(texts), fontsize=9)
    _finish(fig, vax, fax)
    fig.subplots_adjust(top=0.93 - 0.025 * (len(texts) - 1 + bool(title)))
    return fig
