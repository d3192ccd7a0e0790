"""Torque budget: consumption J, the acceptance schedule beta(n) of eq. (13), feasibility.

``J = int_0^t_f sum_i tau_i^2 dt = (t_f / 2) sum_{j,i} a_{j,i}^2`` (N^2 m^2 s), exact by the
orthogonality of the sine harmonics (shared/design/model.md). A design vector meets the budget
in generation n when ``J_c = |J - alpha| <= beta(n)``.

Eq. (13), implemented literally::

    beta(n) = a e^-n + b,  a = (rho - 1) eps / (e^-1 - e^-L),  b = (e^-1 - rho e^-L) eps / (e^-1 - e^-L)

so beta(1) = rho eps and beta(L) = eps. Because the decay is e^-n (not e^-(n/L)), the wide
tolerance lasts only the first few generations, whatever L: with rho = 10, beta / eps is
10, 4.31, 2.22, 1.45, 1.16 for n = 1..5 and within 1 % of 1 from n = 8 on.
"""
from __future__ import annotations

import math

import numpy as np

from .design import DesignLayout
from .errors import OptimizerSettingsError

__all__ = ["beta_schedule", "torque_consumption", "budget_violation", "budget_feasible",
           "scale_to_budget"]


def beta_schedule(n: int | np.ndarray, *, generations: int, eps: float, rho: float) -> float | np.ndarray:
    """Acceptance range beta(n) of eq. (13), N^2 m^2 s, for generation n = 1..L.

    ``generations`` is L. For L = 1, (13) divides by zero; beta(1) is then eps (the final
    tolerance). ``n`` may be an array; values outside 1..L follow the same formula.
    """
    if isinstance(generations, bool) or not isinstance(generations, (int, np.integer)) or generations < 1:
        raise OptimizerSettingsError(f"generations: expected an integer >= 1, got {generations!r}")
    if not eps > 0.0:
        raise OptimizerSettingsError(f"eps: must be > 0, got {eps}")
    if not rho >= 1.0:
        raise OptimizerSettingsError(f"rho: must be >= 1, got {rho}")
    n_arr = np.asarray(n, dtype=float)
    if generations == 1:
        out = np.full(n_arr.shape, float(eps))
    else:
        e1, eL = math.exp(-1.0), math.exp(-float(generations))
        a = (rho - 1.0) * eps / (e1 - eL)
        b = (e1 - rho * eL) / (e1 - eL) * eps
        out = a * np.exp(-n_arr) + b
    return float(out) if out.ndim == 0 else out


def torque_consumption(X: np.ndarray, *, h: int) -> np.ndarray:
    """J of each design vector (rows of X, layout of :class:`DesignLayout`), N^2 m^2 s, shape (n,)."""
    layout = DesignLayout(h)
    X = layout.check(X)
    return 0.5 * X[:, layout.t_f] * np.sum(X[:, layout.coef] ** 2, axis=1)


def budget_violation(X: np.ndarray, *, h: int, alpha: float) -> np.ndarray:
    """J_c = |J - alpha| of each design vector, N^2 m^2 s, shape (n,)."""
    return np.abs(torque_consumption(X, h=h) - alpha)


def budget_feasible(J_c: np.ndarray, beta: float) -> np.ndarray:
    """Whether each J_c is within the acceptance range: ``J_c <= beta`` (bool array)."""
    return np.asarray(J_c, dtype=float) <= beta


def scale_to_budget(X: np.ndarray, *, h: int, alpha: float) -> np.ndarray:
    """Rows of X with the coefficients multiplied by sqrt(alpha / J), so that J == alpha.

    t_f and the angles are unchanged. A row whose coefficients are all zero (J = 0) cannot be
    scaled and is returned unchanged (it then misses the budget by alpha). Returns a new array.
    """
    layout = DesignLayout(h)
    out = np.array(layout.check(X), dtype=float, copy=True)
    J = torque_consumption(out, h=h)
    ok = J > 0.0
    factor = np.ones_like(J)
    factor[ok] = np.sqrt(alpha / J[ok])
    out[:, layout.coef] *= factor[:, None]
    return out
