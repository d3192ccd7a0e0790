"""Convergence of the optimiser: best take-off velocity and feasible fraction per
generation, for one seed or the spread over several.

With several histories each seed is a thin line and the median over seeds a thick one,
with the band between the lowest and highest seed shaded (generations where a seed has
no feasible individual yet, ``nan``, are left out of that generation's statistics).
"""
from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .data import History
from .style import new_figure

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["seed_spread", "figure_convergence"]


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


def figure_convergence(histories: Sequence[History], *, title: str = "") -> "Figure":
    """Best velocity (top) and feasible fraction (bottom) per generation; 800 x 700 px."""
    if not histories:
        raise ValueError("figure_convergence: no history given")
    fig = new_figure("convergence")
    vax, fax = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1.4, 1.0]})
    many = len(histories) > 1
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    for i, h in enumerate(histories):
        color = cmap(i % 10)
        lw, alpha = (0.9, 0.7) if many else (1.6, 1.0)
        vax.plot(h.generation, h.best_velocity, color=color, lw=lw, alpha=alpha, label=h.label)
        fax.plot(h.generation, h.feasible_fraction, color=color, lw=lw, alpha=alpha)
    if many:
        for ax, field in ((vax, "best_velocity"), (fax, "feasible_fraction")):
            g, lo, med, hi = seed_spread(histories, field)
            ax.fill_between(g, lo, hi, color="0.6", alpha=0.25, lw=0, label="min-max over seeds"
                            if ax is vax else None)
            ax.plot(g, med, color="k", lw=2.0, label="median" if ax is vax else None)
        finals = np.array([h.best_velocity[np.isfinite(h.best_velocity)][-1]
                           if np.isfinite(h.best_velocity).any() else np.nan for h in histories])
        ok = finals[np.isfinite(finals)]
        if ok.size:
            vax.set_title(f"{title + ': ' if title else ''}{len(histories)} seeds, final best "
                          f"{np.median(ok):.4g} m/s median, {ok.min():.4g} to {ok.max():.4g}",
                          fontsize=10)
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
    vax.set_ylabel("best take-off velocity (m/s)")
    vax.grid(True, lw=0.3, alpha=0.5)
    vax.legend(loc="lower right", fontsize=7, ncol=2 if len(histories) > 5 else 1)
    fax.set_ylabel("feasible fraction")
    fax.set_ylim(-0.02, 1.02)
    fax.set_xlabel("generation")
    fax.grid(True, lw=0.3, alpha=0.5)
    fig.subplots_adjust(left=0.1, right=0.88, top=0.94, bottom=0.08, hspace=0.1)
    return fig
