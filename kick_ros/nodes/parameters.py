"""ROS parameters described once, declared with descriptors, checked before a node starts.

Describe each parameter once with a :class:`ParamSpec` (default, description, unit,
inclusive range, array length, string choices, read-only). :func:`declare_parameters`
declares them all with a ``ParameterDescriptor`` (``FloatingPointRange`` /
``IntegerRange`` for scalars, ranges of array elements in ``additional_constraints``)
and checks every override itself first, so that a bad value gives one line naming the
parameter (``"parameter alpha_n2m2s: -1 is outside (0, 1000]"``) instead of an
exception from the constructor; integers given for a double are taken as doubles.
Unknown overrides (a misspelt key in the YAML) are errors too. A node records the
errors and fails its configure transition: it never starts half-configured.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from ..core.errors import ParameterError

__all__ = ["ParamSpec", "declare_parameters", "read_parameters"]

#: Parameters every rclpy node declares itself; overrides of them are never "unknown".
_BUILTIN_PARAMETERS = ("use_sim_time", "start_type_description_service")


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    Attributes:
        name: parameter name.
        default: default value; its Python type fixes the parameter type (bool, int,
            float, str, or a non-empty list of one of float / int / str).
        description: what it is, one sentence (the unit is appended from ``unit``).
        unit: SI unit text, e.g. ``"s"``, ``"N m"``; empty if dimensionless.
        range: inclusive ``(low, high)`` for a number or each element of a number array.
        low_open: the low end is excluded (``> low`` rather than ``>= low``).
        length: required length of an array (None: any non-empty length).
        choices: allowed values of a string.
        read_only: the value can only be given at start-up.
    """

    name: str
    default: Any
    description: str
    unit: str = ""
    range: tuple[float, float] | None = None
    low_open: bool = False
    length: int | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    @property
    def kind(self) -> type:
        """Element type: bool, int, float or str."""
        value = self.default[0] if isinstance(self.default, (list, tuple)) else self.default
        return type(value)

    @property
    def is_array(self) -> bool:
        """True for array parameters."""
        return isinstance(self.default, (list, tuple))

    def constraints(self) -> str:
        """Human-readable constraints (``additional_constraints`` of the descriptor)."""
        parts = []
        if self.range is not None:
            lo, hi = self.range
            what = "each element" if self.is_array else "value"
            parts.append(f"{what} in {'(' if self.low_open else '['}{lo:g}, {hi:g}]")
        if self.length is not None:
            parts.append(f"exactly {self.length} elements")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        return "; ".join(parts)

    def descriptor(self) -> ParameterDescriptor:
        """The ``ParameterDescriptor`` declared for this parameter."""
        text = self.description + (f" [{self.unit}]" if self.unit else "")
        desc = ParameterDescriptor(description=text, read_only=self.read_only,
                                   additional_constraints=self.constraints())
        if self.range is not None and not self.is_array:
            lo, hi = self.range
            if self.kind is float:
                desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                                to_value=float(hi), step=0.0)]
            elif self.kind is int:
                desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        return desc

    def coerce(self, value: Any) -> Any:
        """``value`` converted to this parameter's type and checked; raises ParameterError
        whose one-line message names the parameter."""
        where = f"parameter {self.name}"
        if self.is_array:
            if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise ParameterError(f"{where}: expected a list of {self._type_name()}, "
                                     f"got {value!r}")
            items = [self._scalar(v, f"{where}[{i}]") for i, v in enumerate(value)]
            if not items:
                raise ParameterError(f"{where}: expected a non-empty list of {self._type_name()}")
            if self.length is not None and len(items) != self.length:
                raise ParameterError(f"{where}: expected {self.length} values, got {len(items)}")
            return items
        return self._scalar(value, where)

    def _type_name(self) -> str:
        return {bool: "booleans", int: "integers", float: "numbers", str: "strings"}[self.kind] \
            if self.is_array else {bool: "a boolean", int: "an integer", float: "a number",
                                   str: "a string"}[self.kind]

    def _scalar(self, value: Any, where: str) -> Any:
        kind = self.kind
        if kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{where}: expected true or false, got {value!r}")
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ParameterError(f"{where}: expected a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ParameterError(f"{where}: expected one of {', '.join(self.choices)}, "
                                     f"got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{where}: expected {'an integer' if kind is int else 'a number'}"
                                 f", got {value!r}")
        if kind is int:
            if isinstance(value, float):
                raise ParameterError(f"{where}: expected an integer, got {value!r}")
            number: float = int(value)
        else:
            number = float(value)
            if not math.isfinite(number):
                raise ParameterError(f"{where}: must be finite, got {number}")
        if self.range is not None:
            lo, hi = self.range
            if (number <= lo if self.low_open else number < lo) or number > hi:
                raise ParameterError(f"{where}: {number:g} is outside "
                                     f"{'(' if self.low_open else '['}{lo:g}, {hi:g}]")
        return number


def declare_parameters(node: Node, specs: Sequence[ParamSpec], *,
                       ignore_prefixes: Sequence[str] = ()) -> list[str]:
    """Declare every spec on ``node``; return one-line errors (empty when all are good).

    Each override (``-p``, ``--params-file``, ``parameter_overrides=``) is checked and
    converted by :meth:`ParamSpec.coerce` first; a bad one is reported and the default is
    declared instead, so the node exists and its configure step can fail cleanly.
    Overrides of names no spec declares are reported as unknown, except names starting
    with one of ``ignore_prefixes`` (e.g. ``"robot."`` for a shared ``/**`` file that a
    node reads by other means) and ``qos_overrides.``.
    """
    overrides: Mapping[str, Any] = getattr(node, "_parameter_overrides", {}) or {}
    errors: list[str] = []
    for spec in specs:
        value = spec.coerce(spec.default)
        if spec.name in overrides:
            try:
                value = spec.coerce(overrides[spec.name].value)
            except ParameterError as exc:
                errors.append(str(exc))
        try:
            node.declare_parameter(spec.name, value, spec.descriptor(), ignore_override=True)
        except Exception as exc:  # rclpy's own checks; should not happen after coerce()
            errors.append(f"parameter {spec.name}: {exc}")
    known = {spec.name for spec in specs}
    for name in overrides:
        if (name in known or name in _BUILTIN_PARAMETERS
                or name.startswith(("qos_overrides.", *ignore_prefixes))):
            continue
        errors.append(f"parameter {name}: unknown to node {node.get_name()} "
                      f"(known: {', '.join(sorted(known))})")
    return errors


def read_parameters(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Current values of the specs' parameters, checked again; raises ParameterError."""
    return {spec.name: spec.coerce(node.get_parameter(spec.name).value) for spec in specs}
