"""A kick plan: torque duration, initial posture and Fourier sine coefficients.

The on-disk format is shared/design/model.md's (YAML or JSON)::

    t_f: 0.0874            # s, torque duration
    phi0: [1.2, -0.6, 0.6] # rad, absolute initial angles of bodies 1..3
    a:                     # h rows x 3 columns: a[j][i] = a_{j+1,i+1}, N m
      - [1.6, 0.0, 0.0]

Torques: ``tau_i(t) = sum_j a[j][i] sin((j+1) pi t / t_f)`` on [0, t_f], zero after.
Torque consumption ``J = int_0^t_f sum_i tau_i^2 dt = (t_f / 2) sum a^2`` (N^2 m^2 s).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from .errors import PlanError

__all__ = ["KickPlan", "load_plan", "save_plan", "plan_from_mapping", "PHI0_BOUNDS"]

#: Bounds (19) on the initial absolute angles, rad: (low, high) per body 1..3.
PHI0_BOUNDS = ((0.0, math.pi / 2), (-math.pi / 2, 0.0), (0.0, math.pi / 2))
_REQUIRED = ("t_f", "phi0", "a")


@dataclass(frozen=True)
class KickPlan:
    """One kick.

    Attributes:
        t_f: torque duration in s (> 0).
        phi0: absolute initial angles phi_1..phi_3 in rad, shape (3,), within bounds (19).
        a: sine coefficients in N m, shape (h, 3): ``a[j, i]`` is a_{j+1, i+1}.
        extra: further keys of the file (case, score, seed, provenance), kept verbatim.
    """

    t_f: float
    phi0: np.ndarray
    a: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "phi0", np.array(self.phi0, dtype=float).reshape(-1))
        object.__setattr__(self, "a", np.array(self.a, dtype=float))

    @property
    def h(self) -> int:
        """Number of sine harmonics."""
        return int(self.a.shape[0])

    @property
    def J(self) -> float:
        """Torque consumption int_0^t_f sum tau^2 dt in N^2 m^2 s, exact by orthogonality."""
        return 0.5 * self.t_f * float(np.sum(self.a**2))

    def torque(self, t: np.ndarray | float) -> np.ndarray:
        """Joint torques (ankle, knee, hip) in N m at time(s) t in s; shape (..., 3)."""
        t = np.asarray(t, dtype=float)
        j = np.arange(1, self.h + 1)
        s = np.sin(np.multiply.outer(t, j) * math.pi / self.t_f)
        tau = s @ self.a
        return np.where(((t >= 0.0) & (t <= self.t_f))[..., None], tau, 0.0)

    def scaled_to_budget(self, alpha: float) -> "KickPlan":
        """The same shape of torques rescaled so that J equals ``alpha`` exactly."""
        J = self.J
        if J <= 0.0:
            raise PlanError("a: all coefficients are zero; cannot scale to a budget")
        return KickPlan(self.t_f, self.phi0, self.a * math.sqrt(alpha / J), dict(self.extra))

    def to_mapping(self) -> dict[str, Any]:
        """The plan as a plain mapping in the on-disk format (extra keys after the three)."""
        out: dict[str, Any] = {"t_f": float(self.t_f), "phi0": [float(v) for v in self.phi0],
                               "a": [[float(v) for v in row] for row in self.a]}
        for key, value in self.extra.items():
            if key not in out:
                out[key] = value
        return out


def _number(field_name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PlanError(f"{field_name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise PlanError(f"{field_name}: must be finite, got {value}")
    return value


def plan_from_mapping(doc: Any, *, check_bounds: bool = True) -> KickPlan:
    """Validate a parsed plan document and build a :class:`KickPlan`.

    Raises :class:`PlanError` whose message starts with the offending field.
    """
    if not isinstance(doc, Mapping):
        raise PlanError(f"plan: expected a mapping with keys {', '.join(_REQUIRED)}, "
                        f"got {type(doc).__name__}")
    for key in _REQUIRED:
        if key not in doc:
            raise PlanError(f"{key}: missing (a plan needs {', '.join(_REQUIRED)})")
    t_f = _number("t_f", doc["t_f"])
    if t_f <= 0.0:
        raise PlanError(f"t_f: must be > 0 s, got {t_f}")
    phi0_raw = doc["phi0"]
    if not isinstance(phi0_raw, (list, tuple)) or len(phi0_raw) != 3:
        raise PlanError(f"phi0: expected a list of 3 angles in rad, got {phi0_raw!r}")
    phi0 = [_number(f"phi0[{i}]", v) for i, v in enumerate(phi0_raw)]
    if check_bounds:
        for i, (value, (lo, hi)) in enumerate(zip(phi0, PHI0_BOUNDS)):
            if not lo <= value <= hi:
                raise PlanError(f"phi0[{i}]: {value} rad is outside bound (19) [{lo:.6g}, {hi:.6g}]")
    a_raw = doc["a"]
    if not isinstance(a_raw, (list, tuple)) or len(a_raw) == 0:
        raise PlanError(f"a: expected h >= 1 rows of 3 coefficients, got {a_raw!r}")
    rows = []
    for j, row in enumerate(a_raw):
        if not isinstance(row, (list, tuple)) or len(row) != 3:
            raise PlanError(f"a[{j}]: expected a row of 3 coefficients (ankle, knee, hip), got {row!r}")
        rows.append([_number(f"a[{j}][{i}]", v) for i, v in enumerate(row)])
    extra = {k: v for k, v in doc.items() if k not in _REQUIRED}
    return KickPlan(t_f=t_f, phi0=np.array(phi0), a=np.array(rows), extra=extra)


def load_plan(path: str | Path, *, check_bounds: bool = True) -> KickPlan:
    """Read a plan from a YAML or JSON file (JSON is YAML; ``.json`` is parsed strictly)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise PlanError(f"{path}: cannot read plan ({exc.strerror})") from None
    try:
        doc = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as exc:
        raise PlanError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'} "
                        f"({str(exc).splitlines()[0]})") from None
    return plan_from_mapping(doc, check_bounds=check_bounds)


def save_plan(plan: KickPlan, path: str | Path) -> Path:
    """Write a plan in the model.md format (YAML, or JSON for a ``.json`` path).

    The file is written next to its destination and renamed into place, so a reader never
    sees half a plan.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = plan.to_mapping()
    text = (json.dumps(doc, indent=2) + "\n" if path.suffix == ".json"
            else yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path
