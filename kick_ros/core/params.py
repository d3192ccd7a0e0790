"""Robot and contact parameters: one typed object, the paper's values as defaults.

Units: metres, kilograms, seconds, newtons. Bodies are indexed toe to torso:
1 foot, 2 lower leg, 3 thigh, 4 torso (shared/design/model.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from .errors import ParameterError

__all__ = ["RobotParams", "load_params", "params_from_mapping", "PARAM_LAYOUT"]

N_BODIES = 4


@dataclass(frozen=True)
class RobotParams:
    """The leg and the wall.

    Attributes:
        lengths_m: link lengths l_1..l_4 in m (foot, lower leg, thigh, torso).
        masses_kg: link masses m_1..m_4 in kg.
        com_offsets_m: s_i, distance in m from O_i to the body's centre of gravity;
            empty means a uniform bar (s_i = l_i / 2).
        inertias_kg_m2: I_i in kg m^2 about the centre of gravity; empty means a
            uniform bar (I_i = m_i l_i^2 / 12).
        contact_stiffness_n_per_m: K of the wall's Hooke law (9), N/m.
        friction_coefficient: mu of the Coulomb law (10), dimensionless.
        contact_damping_s_per_m: Hunt-Crossley damping c of the contact, s/m: f_N = K delta
            (1 + c d delta/dt) for a penetration delta = -g_N > 0, never below 0 (an elastic
            toe that dissipates: the coefficient of restitution at impact speed v is about
            1 - 2 c v / 3 for small c v). 0 (the default) is the paper's undamped spring.
    """

    lengths_m: tuple[float, ...] = (0.07, 0.30, 0.30, 0.20)
    masses_kg: tuple[float, ...] = (0.40, 1.58, 1.58, 1.42)
    com_offsets_m: tuple[float, ...] = ()
    inertias_kg_m2: tuple[float, ...] = ()
    contact_stiffness_n_per_m: float = 1.7e7
    friction_coefficient: float = 0.1
    contact_damping_s_per_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lengths_m", "masses_kg", "com_offsets_m", "inertias_kg_m2"):
            value = getattr(self, name)
            seq = _float_tuple(name, value)
            if name in ("lengths_m", "masses_kg") and len(seq) != N_BODIES:
                raise ParameterError(f"robot.{name}: expected {N_BODIES} values, got {len(seq)}")
            if name in ("com_offsets_m", "inertias_kg_m2") and len(seq) not in (0, N_BODIES):
                raise ParameterError(
                    f"robot.{name}: expected {N_BODIES} values or an empty list, got {len(seq)}")
            if any(v <= 0.0 for v in seq):
                raise ParameterError(f"robot.{name}: every value must be > 0, got {list(seq)}")
            object.__setattr__(self, name, seq)
        for name in ("contact_stiffness_n_per_m", "friction_coefficient",
                     "contact_damping_s_per_m"):
            value = _float(name, getattr(self, name))
            if name == "contact_stiffness_n_per_m" and value <= 0.0:
                raise ParameterError(f"robot.{name}: must be > 0, got {value}")
            if name != "contact_stiffness_n_per_m" and value < 0.0:
                raise ParameterError(f"robot.{name}: must be >= 0, got {value}")
            object.__setattr__(self, name, value)
        s = self.s
        if np.any(s > np.asarray(self.lengths_m)):
            raise ParameterError(f"robot.com_offsets_m: each s_i must be <= l_i, got {list(s)}")

    # Derived quantities -------------------------------------------------
    @property
    def l(self) -> np.ndarray:
        """Link lengths in m, shape (4,)."""
        return np.asarray(self.lengths_m, dtype=float)

    @property
    def m(self) -> np.ndarray:
        """Link masses in kg, shape (4,)."""
        return np.asarray(self.masses_kg, dtype=float)

    @property
    def s(self) -> np.ndarray:
        """Centre-of-gravity offsets s_i from O_i in m, shape (4,)."""
        if self.com_offsets_m:
            return np.asarray(self.com_offsets_m, dtype=float)
        return self.l / 2.0

    @property
    def inertia(self) -> np.ndarray:
        """Moments of inertia about each centre of gravity in kg m^2, shape (4,)."""
        if self.inertias_kg_m2:
            return np.asarray(self.inertias_kg_m2, dtype=float)
        return self.m * self.l**2 / 12.0

    @property
    def total_mass(self) -> float:
        """Mass of the whole leg in kg."""
        return float(self.m.sum())

    def to_array(self) -> np.ndarray:
        """Flat float64 array in :data:`PARAM_LAYOUT` order, for the compiled kernels."""
        return np.concatenate([self.l, self.m, self.s, self.inertia,
                               [self.contact_stiffness_n_per_m, self.friction_coefficient]])

    def to_mapping(self) -> dict[str, Any]:
        """Plain mapping of the declared fields (the ``robot:`` block of config/robot.yaml);
        ``contact_damping_s_per_m`` only when set (> 0), so an undamped leg maps (and caches)
        as before the option existed."""
        return {f.name: (list(getattr(self, f.name)) if isinstance(getattr(self, f.name), tuple)
                         else getattr(self, f.name)) for f in fields(self)
                if not (f.name == "contact_damping_s_per_m" and getattr(self, f.name) == 0.0)}

    def replace(self, **changes: Any) -> "RobotParams":
        """A copy with some fields changed (validated again)."""
        return params_from_mapping({**self.to_mapping(), **changes})


#: Index of each quantity in :meth:`RobotParams.to_array`.
PARAM_LAYOUT = {"l": slice(0, 4), "m": slice(4, 8), "s": slice(8, 12), "I": slice(12, 16),
                "K": 16, "mu": 17}


def _float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"robot.{name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"robot.{name}: must be finite, got {value}")
    return value


def _float_tuple(name: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ParameterError(f"robot.{name}: expected a list of numbers, got {value!r}")
    return tuple(_float(name, v) for v in value)


def params_from_mapping(mapping: Mapping[str, Any]) -> RobotParams:
    """Build :class:`RobotParams` from a mapping of field names; unknown keys are errors."""
    if not isinstance(mapping, Mapping):
        raise ParameterError(f"robot: expected a mapping of parameters, got {type(mapping).__name__}")
    known = {f.name for f in fields(RobotParams)}
    for key in mapping:
        if key not in known:
            raise ParameterError(f"robot.{key}: unknown parameter (known: {', '.join(sorted(known))})")
    return RobotParams(**dict(mapping))


def load_params(path: str | Path | None = None) -> RobotParams:
    """Read robot parameters from a YAML file.

    Accepts the ROS parameter-file form (``/**: ros__parameters: robot: {...}``, any node
    name), a mapping with a ``robot:`` block, or a bare mapping of fields. ``None`` gives the
    defaults. Raises :class:`ParameterError` naming the offending field.
    """
    if path is None:
        return RobotParams()
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read parameter file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return params_from_mapping(_robot_block(doc, path))


def _robot_block(doc: Any, path: Path) -> Mapping[str, Any]:
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{path}: expected a mapping at the top level")
    for node_block in doc.values():
        if isinstance(node_block, Mapping) and "ros__parameters" in node_block:
            ros = node_block["ros__parameters"] or {}
            if "robot" in ros:
                return ros["robot"] or {}
            flat = {k[len("robot."):]: v for k, v in ros.items() if k.startswith("robot.")}
            if flat:
                return flat
    if "robot" in doc:
        return doc["robot"] or {}
    return doc
