"""The optimiser's design vector, its bounds, and the optimiser presets.

Design vector (docs/core_api.md), length ``3 h + 4``::

    X = [a.ravel() (row-major: a[0,0], a[0,1], a[0,2], a[1,0], ...), t_f, phi0_1, phi0_2, phi0_3]

``a[j, i]`` is the sine coefficient a_{j+1, i+1} in N m (i = ankle, knee, hip), ``t_f`` the
torque duration in s, ``phi0`` the absolute initial angles of bodies 1..3 in rad.

Presets live in ``config/optimizer.yaml`` (ROS parameter-file form)::

    optimizer:
      ros__parameters:
        preset: quick
        presets:
          paper: {population_size: 200, generations: 200, ...}
          quick: {...}

:data:`PRESETS` holds the same values in code (a test checks they agree with the file), so the
core works without the file; :func:`load_presets` reads a file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from dataclasses import replace as _dc_replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from .errors import OptimizerSettingsError
from .plan import PHI0_BOUNDS, KickPlan

__all__ = ["DesignLayout", "OptimizerSettings", "OPTIONAL_CONSTRAINTS", "PRESETS", "load_presets", "load_preset",
           "settings_from_mapping", "sample_population", "repair_halfway", "find_config_file"]


@dataclass(frozen=True)
class DesignLayout:
    """Index layout of the design vector for ``h`` harmonics."""

    h: int

    def __post_init__(self) -> None:
        if isinstance(self.h, bool) or not isinstance(self.h, (int, np.integer)) or self.h < 1:
            raise OptimizerSettingsError(f"harmonics: expected an integer >= 1, got {self.h!r}")

    @property
    def size(self) -> int:
        """Length of the design vector, 3 h + 4."""
        return 3 * self.h + 4

    @property
    def coef(self) -> slice:
        """Slice of the 3 h sine coefficients (N m)."""
        return slice(0, 3 * self.h)

    @property
    def t_f(self) -> int:
        """Index of the torque duration t_f (s)."""
        return 3 * self.h

    @property
    def phi0(self) -> slice:
        """Slice of the three initial absolute angles (rad)."""
        return slice(3 * self.h + 1, 3 * self.h + 4)

    def check(self, X: np.ndarray, name: str = "X") -> np.ndarray:
        """``X`` as a float array of shape (n, 3h+4) (a single vector becomes one row)."""
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.size:
            raise OptimizerSettingsError(
                f"{name}: expected shape (n, {self.size}) for h = {self.h}, got {X.shape}")
        return X

    def coefficients(self, X: np.ndarray) -> np.ndarray:
        """Sine coefficients of each row, shape (n, h, 3), N m."""
        X = self.check(X)
        return X[:, self.coef].reshape(X.shape[0], self.h, 3)

    def compose(self, a: np.ndarray, t_f: float, phi0: np.ndarray) -> np.ndarray:
        """One design vector from coefficients (h, 3), t_f (s) and phi0 (3,) rad."""
        a = np.asarray(a, dtype=float)
        if a.shape != (self.h, 3):
            raise OptimizerSettingsError(f"a: expected shape ({self.h}, 3), got {a.shape}")
        phi0 = np.asarray(phi0, dtype=float).reshape(-1)
        if phi0.shape != (3,):
            raise OptimizerSettingsError(f"phi0: expected 3 angles, got {phi0.shape[0]}")
        return np.concatenate([a.ravel(), [float(t_f)], phi0])

    def to_plan(self, x: np.ndarray, extra: Mapping[str, Any] | None = None) -> KickPlan:
        """The kick plan of one design vector (coefficients, t_f, phi0 copied verbatim)."""
        x = self.check(x, "x")
        if x.shape[0] != 1:
            raise OptimizerSettingsError(f"x: expected one design vector, got {x.shape[0]}")
        x = x[0]
        return KickPlan(t_f=float(x[self.t_f]), phi0=x[self.phi0].copy(),
                        a=x[self.coef].reshape(self.h, 3).copy(), extra=dict(extra or {}))

    def from_plan(self, plan: KickPlan) -> np.ndarray:
        """The design vector of a plan (its h must equal this layout's)."""
        if plan.h != self.h:
            raise OptimizerSettingsError(f"plan: has h = {plan.h} harmonics, layout expects {self.h}")
        return self.compose(plan.a, plan.t_f, plan.phi0)


#: Settings that switch on an optional constraint of the kick (None = off).
OPTIONAL_CONSTRAINTS = ("joint_force_limit_n", "knee_bend_min_rad")
#: the DE's kick kernels (the setting ``kernel``): kick_ros.core.simulate.METHODS, named here
#: without importing the compiled kernels
KERNELS = ("dopri5", "dop853")


@dataclass(frozen=True)
class OptimizerSettings:
    """Settings of the paper's DE (section III). Defaults are the ``paper`` preset.

    Attributes:
        name: preset name (informative only).
        population_size: N, individuals per generation (>= 3; >= 4 with distinct_from_target).
        generations: L, number of generations (>= 1).
        harmonics: h, sine harmonics per joint; the design vector has 3 h + 4 elements.
        scale_factor: F of (15), > 0.
        crossover_rate: C of (16), in [0, 1].
        coef_range_nm: [a_min, a_max] in N m, the range the initial coefficients are drawn in.
        t_f_range_s: [low, high] of the torque duration in s (0 < low <= high); a hard bound.
        phi0_low_rad, phi0_high_rad: per-body range of the initial angles in rad, inside (19).
        horizon_s: simulated horizon in s (for the evaluator; take-off after it counts as none).
        alpha: torque budget in N^2 m^2 s.
        eps: final budget tolerance epsilon of (13), N^2 m^2 s.
        rho: ratio beta(1) / beta(L) of (13), >= 1.
        exact_budget: rescale every individual's coefficients so that J == alpha exactly.
        bound_coefficients: treat coef_range_nm as a hard bound too (half-way rule); the paper
            uses it only for the initial draw, so the default leaves coefficients free (the
            budget bounds them anyway: |a| <= sqrt(2 (alpha + beta) / t_f)).
        distinct_from_target: also require r1, r2 != k (the target); the paper only asks
            r1 != r2 != best, which is the default.
        joint_force_limit_n: optional bound in N on the largest joint force (ankle, knee or
            hip, |F| of body i+1 on body i) up to take-off, a gearbox's limit; None = none.
            Kicks over it rank below every kick within it (:mod:`.kick_constraints`).
        knee_bend_min_rad: optional lower bound in rad on the initial knee bend
            ``phi_3(0) - phi_2(0)`` (0 = a straight knee), keeping the start away from the
            stretched leg; None = none.
        last_contact: judge each kick after its last contact within ``horizon_s`` instead
            of at its first take-off (repeated hits; a kick still on the wall at the horizon
            is a failure), in the DE, the re-check and the reported motion. Off by default.
        kernel: the DE's kick kernel (:data:`kick_ros.core.simulate.METHODS`): "dopri5"
            (the default, the Dormand-Prince 5(4) kernel every committed run used) or
            "dop853" (the 8(5,3) kernel at its own screening rtol 2e-8, where its take-off
            velocities are at least as accurate as the 5(4) kernel's at 1e-8
            (:data:`kick_ros.core.simulate.BATCH_TOLERANCES`): 3-5x faster per kick, README
            "Speed"; its DE takes other decisions where two trials are within the kernels'
            difference). The re-check is the same either way.
    """

    name: str = "paper"
    population_size: int = 200
    generations: int = 200
    harmonics: int = 10
    scale_factor: float = 0.6
    crossover_rate: float = 0.9
    coef_range_nm: tuple[float, float] = (-2.5, 2.5)
    t_f_range_s: tuple[float, float] = (0.02, 0.1)
    phi0_low_rad: tuple[float, float, float] = tuple(lo for lo, _ in PHI0_BOUNDS)  # type: ignore[assignment]
    phi0_high_rad: tuple[float, float, float] = tuple(hi for _, hi in PHI0_BOUNDS)  # type: ignore[assignment]
    horizon_s: float = 0.2
    alpha: float = 0.12
    eps: float = 0.012
    rho: float = 10.0
    exact_budget: bool = False
    bound_coefficients: bool = False
    distinct_from_target: bool = False
    joint_force_limit_n: float | None = None
    knee_bend_min_rad: float | None = None
    last_contact: bool = False
    kernel: str = "dopri5"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise OptimizerSettingsError(f"name: expected a string, got {self.name!r}")
        for key in ("population_size", "generations", "harmonics"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise OptimizerSettingsError(f"{key}: expected an integer, got {value!r}")
            object.__setattr__(self, key, int(value))
        min_n = 4 if self.distinct_from_target is True else 3
        if self.population_size < min_n:
            raise OptimizerSettingsError(
                f"population_size: must be >= {min_n} (best, r1, r2{', target' if min_n == 4 else ''} "
                f"distinct), got {self.population_size}")
        if self.generations < 1:
            raise OptimizerSettingsError(f"generations: must be >= 1, got {self.generations}")
        if self.harmonics < 1:
            raise OptimizerSettingsError(f"harmonics: must be >= 1, got {self.harmonics}")
        for key in ("scale_factor", "crossover_rate", "horizon_s", "alpha", "eps", "rho"):
            object.__setattr__(self, key, _number(key, getattr(self, key)))
        if self.scale_factor <= 0.0:
            raise OptimizerSettingsError(f"scale_factor: must be > 0, got {self.scale_factor}")
        if not 0.0 <= self.crossover_rate <= 1.0:
            raise OptimizerSettingsError(f"crossover_rate: must be in [0, 1], got {self.crossover_rate}")
        if self.horizon_s <= 0.0:
            raise OptimizerSettingsError(f"horizon_s: must be > 0 s, got {self.horizon_s}")
        if self.alpha <= 0.0:
            raise OptimizerSettingsError(f"alpha: must be > 0 N^2 m^2 s, got {self.alpha}")
        if self.eps <= 0.0:
            raise OptimizerSettingsError(f"eps: must be > 0 N^2 m^2 s, got {self.eps}")
        if self.rho < 1.0:
            raise OptimizerSettingsError(f"rho: must be >= 1, got {self.rho}")
        lo, hi = _pair("coef_range_nm", self.coef_range_nm)
        if not lo < hi:
            raise OptimizerSettingsError(f"coef_range_nm: need a_min < a_max, got [{lo}, {hi}]")
        object.__setattr__(self, "coef_range_nm", (lo, hi))
        lo, hi = _pair("t_f_range_s", self.t_f_range_s)
        if not 0.0 < lo <= hi:
            raise OptimizerSettingsError(f"t_f_range_s: need 0 < low <= high s, got [{lo}, {hi}]")
        object.__setattr__(self, "t_f_range_s", (lo, hi))
        low = _triple("phi0_low_rad", self.phi0_low_rad)
        high = _triple("phi0_high_rad", self.phi0_high_rad)
        for i, (l_, h_, (blo, bhi)) in enumerate(zip(low, high, PHI0_BOUNDS)):
            if not blo <= l_ <= h_ <= bhi:
                raise OptimizerSettingsError(
                    f"phi0_low_rad/phi0_high_rad[{i}]: need {blo:.6g} <= low <= high <= {bhi:.6g} "
                    f"(bound (19)), got [{l_}, {h_}]")
        object.__setattr__(self, "phi0_low_rad", low)
        object.__setattr__(self, "phi0_high_rad", high)
        if self.kernel not in KERNELS:
            raise OptimizerSettingsError(f"kernel: must be one of {', '.join(KERNELS)}, got {self.kernel!r}")
        if self.kernel == "dop853" and self.last_contact is True:
            raise OptimizerSettingsError("kernel: dop853 does not judge kicks after their last contact "
                                         "(last_contact: true needs kernel dopri5)")
        for key in ("exact_budget", "bound_coefficients", "distinct_from_target", "last_contact"):
            if not isinstance(getattr(self, key), bool):
                raise OptimizerSettingsError(f"{key}: expected true or false, got {getattr(self, key)!r}")
        for key, top in (("joint_force_limit_n", math.inf), ("knee_bend_min_rad", math.pi)):
            value = getattr(self, key)
            if value is None:
                continue
            value = _number(key, value)
            if not 0.0 < value <= top:
                raise OptimizerSettingsError(f"{key}: must be > 0{'' if top == math.inf else f' and <= {top:.6g}'}"
                                             f" (or null for none), got {value}")
            object.__setattr__(self, key, value)

    @property
    def layout(self) -> DesignLayout:
        """Design-vector layout for these settings' h."""
        return DesignLayout(self.harmonics)

    @property
    def lower(self) -> np.ndarray:
        """Lower ends of the initial sampling box, shape (3h+4,)."""
        return np.concatenate([np.full(3 * self.harmonics, self.coef_range_nm[0]),
                               [self.t_f_range_s[0]], self.phi0_low_rad])

    @property
    def upper(self) -> np.ndarray:
        """Upper ends of the initial sampling box, shape (3h+4,)."""
        return np.concatenate([np.full(3 * self.harmonics, self.coef_range_nm[1]),
                               [self.t_f_range_s[1]], self.phi0_high_rad])

    @property
    def bounded(self) -> np.ndarray:
        """Which elements have hard bounds (t_f, angles; coefficients if bound_coefficients)."""
        mask = np.ones(3 * self.harmonics + 4, dtype=bool)
        mask[: 3 * self.harmonics] = self.bound_coefficients
        return mask

    def replace(self, **changes: Any) -> "OptimizerSettings":
        """A copy with some fields changed (validated again; unknown names are errors)."""
        known = {f.name for f in fields(self)}
        for key in changes:
            if key not in known:
                raise OptimizerSettingsError(f"{key}: unknown optimizer setting (known: {', '.join(sorted(known))})")
        return _dc_replace(self, **changes)

    def to_mapping(self) -> dict[str, Any]:
        """Plain mapping (YAML/JSON-ready) of every field; the optional constraints
        (:data:`OPTIONAL_CONSTRAINTS`) only when set, ``last_contact`` only when true and
        ``kernel`` only when not "dopri5", so
        a run without them maps (and caches) as before they existed."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name in OPTIONAL_CONSTRAINTS:
                continue
            if f.name == "last_contact" and value is False:  # the default: maps as before
                continue
            if f.name == "kernel" and value == "dopri5":  # the default: maps as before
                continue
            out[f.name] = [float(v) for v in value] if isinstance(value, tuple) else value
        return out


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise OptimizerSettingsError(f"{key}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise OptimizerSettingsError(f"{key}: must be finite, got {value}")
    return value


def _seq(key: str, value: Any, n: int) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise OptimizerSettingsError(f"{key}: expected a list of {n} numbers, got {value!r}")
    seq = tuple(_number(key, v) for v in value)
    if len(seq) != n:
        raise OptimizerSettingsError(f"{key}: expected {n} numbers, got {len(seq)}")
    return seq


def _pair(key: str, value: Any) -> tuple[float, float]:
    return _seq(key, value, 2)  # type: ignore[return-value]


def _triple(key: str, value: Any) -> tuple[float, float, float]:
    return _seq(key, value, 3)  # type: ignore[return-value]


#: The presets in code; config/optimizer.yaml holds the same values (checked by a test).
PRESETS: dict[str, OptimizerSettings] = {
    "paper": OptimizerSettings(name="paper"),
    # Measured (docs/optimizer.md): Case 1 >= 1.2 m/s on 47 of 48 seeds (median 1.484 m/s,
    # J == alpha), 4,040 simulations, 1-3 s on 2 cores. The paper's tolerance scheme at this
    # size reaches a median of 0.25 m/s, so the quick preset meets the budget exactly, and
    # C = 0.5 (C = 0.9: 0.62 to 1.49 m/s over the same seeds).
    "quick": OptimizerSettings(name="quick", population_size=40, generations=100,
                               crossover_rate=0.5, exact_budget=True),
}


def settings_from_mapping(mapping: Mapping[str, Any], *, name: str = "custom",
                          base: OptimizerSettings | None = None) -> OptimizerSettings:
    """Settings from a mapping of field names over ``base`` (default: the paper values).

    Unknown keys raise :class:`OptimizerSettingsError` naming the key.
    """
    if not isinstance(mapping, Mapping):
        raise OptimizerSettingsError(f"presets.{name}: expected a mapping of settings, "
                                     f"got {type(mapping).__name__}")
    base = base or OptimizerSettings()
    known = {f.name for f in fields(OptimizerSettings)}
    for key in mapping:
        if key not in known:
            raise OptimizerSettingsError(
                f"presets.{name}.{key}: unknown optimizer setting (known: {', '.join(sorted(known))})")
    try:
        return base.replace(**{**dict(mapping), "name": name})
    except OptimizerSettingsError as exc:
        raise OptimizerSettingsError(f"presets.{name}.{exc}") from None


def load_presets(path: str | Path | None = None) -> dict[str, OptimizerSettings]:
    """Read the presets of an optimizer parameter file; ``None`` gives :data:`PRESETS`.

    Accepts the ROS parameter-file form (``<node>: ros__parameters: presets: {...}``, any node
    name, e.g. ``optimizer`` or ``/**``), a mapping with a ``presets:`` block, or a bare mapping
    of preset names. Each preset starts from the paper values; keys it omits keep them.
    """
    if path is None:
        return dict(PRESETS)
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise OptimizerSettingsError(f"{path}: cannot read optimizer file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise OptimizerSettingsError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    block = _presets_block(doc, path)
    if not block:
        raise OptimizerSettingsError(f"{path}: no presets found (expected a 'presets:' mapping)")
    out: dict[str, OptimizerSettings] = {}
    for name, mapping in block.items():
        try:
            out[str(name)] = settings_from_mapping(mapping or {}, name=str(name))
        except OptimizerSettingsError as exc:
            raise OptimizerSettingsError(f"{path}: {exc}") from None
    return out


def load_preset(name: str, path: str | Path | None = None) -> OptimizerSettings:
    """One preset by name (from ``path``, or the built-in :data:`PRESETS`)."""
    presets = load_presets(path)
    if name not in presets:
        raise OptimizerSettingsError(f"preset: unknown preset {name!r} (available: {', '.join(presets)})")
    return presets[name]


def _presets_block(doc: Any, path: Path) -> Mapping[str, Any]:
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise OptimizerSettingsError(f"{path}: expected a mapping at the top level")
    for node_block in doc.values():
        if isinstance(node_block, Mapping) and "ros__parameters" in node_block:
            ros = node_block["ros__parameters"] or {}
            if isinstance(ros, Mapping) and "presets" in ros:
                return _mapping(ros["presets"], path)
    if "presets" in doc:
        return _mapping(doc["presets"], path)
    return doc


def _mapping(block: Any, path: Path) -> Mapping[str, Any]:
    if block is None:
        return {}
    if not isinstance(block, Mapping):
        raise OptimizerSettingsError(f"{path}: presets: expected a mapping of preset names")
    return block


def find_config_file(name: str = "optimizer.yaml") -> Path | None:
    """The package's config file: the source tree's ``config/`` or the installed share dir."""
    import sys

    candidates = [Path(__file__).resolve().parents[2] / "config" / name,
                  Path(sys.prefix) / "share" / "kick_ros" / "config" / name]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    return None


def sample_population(settings: OptimizerSettings, n: int, rng: np.random.Generator) -> np.ndarray:
    """Step (1): ``n`` design vectors drawn uniformly in the sampling box, shape (n, 3h+4).

    Coefficients in coef_range_nm, t_f in t_f_range_s, each angle in its own range. One draw
    of n * (3h+4) uniforms, so the result depends only on the generator's state.
    """
    u = rng.random((n, 3 * settings.harmonics + 4))
    lo, hi = settings.lower, settings.upper
    return lo + u * (hi - lo)


def repair_halfway(trial: np.ndarray, base: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                   bounded: np.ndarray) -> np.ndarray:
    """Bound handling: a bounded element outside [lower, upper] goes half-way from ``base``.

    ``trial`` (n, D), ``base`` (D,) or (n, D), inside the bounds. An element below ``lower``
    becomes ``(base + lower) / 2``, above ``upper`` becomes ``(base + upper) / 2``; unbounded
    elements (``bounded`` False) are left alone. Returns a new array.
    """
    out = np.array(trial, dtype=float, copy=True)
    base = np.broadcast_to(np.asarray(base, dtype=float), out.shape)
    low = (out < lower) & bounded
    high = (out > upper) & bounded
    out = np.where(low, 0.5 * (base + lower), out)
    out = np.where(high, 0.5 * (base + upper), out)
    # A base exactly on a bound can round the midpoint a hair outside; clamp that rounding.
    return np.where(bounded, np.clip(out, lower, upper), out)
