"""A sweep SPEC: a grid of ``kick optimize`` runs, read and checked before any work starts.

The file (YAML)::

    grid:            # every combination is a cell, in this order (last key fastest)
      case: [impact, push]
      seed: [1, 2, 3]
      alpha: [0.06, 0.12]
    fixed:           # the same in every cell
      preset: quick
      exact_budget: true
    config: FILE     # optional: optimizer parameter file (default: the package's)
    params: FILE     # optional: robot parameter file (default: the paper's robot)

Keys of ``grid`` and ``fixed``: ``case`` (impact | push), ``seed`` (integer >= 0),
``preset`` (a preset of the config file), every optimiser setting that ``kick optimize --set``
takes (``alpha``, ``crossover_rate``, ``population_size``, ``generations``,
``exact_budget``, ``t_f_range_s``, ...) plus ``t_f_max_s`` (the upper ``t_f`` bound alone),
and every robot parameter (``K`` = ``contact_stiffness_n_per_m`` in N/m, ``mu`` =
``friction_coefficient``, ``masses_kg`` (4 values, kg), ``lengths_m``, ``com_offsets_m``,
``inertias_kg_m2``). ``case`` and ``seed`` must be given (grid or fixed).

A bad SPEC raises :class:`SweepSpecError` with one line naming the field.
"""
from __future__ import annotations

import itertools
import json
import math
import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import yaml

from ..core.design import OptimizerSettings, find_config_file, load_presets
from ..core.errors import KickError, OptimizerSettingsError, ParameterError
from ..core.recheck import RECHECK_TOP
from ..core.result_cache import cache_key
from ..core.params import RobotParams, load_params

__all__ = ["SweepSpecError", "Cell", "SweepSpec", "load_spec", "spec_from_mapping",
           "ROBOT_ALIASES", "CELL_KEYS"]

DEFAULT_PRESET = "quick"
TOP_KEYS = ("grid", "fixed", "config", "params")
#: Short names of robot parameters in a SPEC.
ROBOT_ALIASES = {"K": "contact_stiffness_n_per_m", "mu": "friction_coefficient"}
_ROBOT_FIELDS = tuple(f.name for f in fields(RobotParams))
_SETTING_FIELDS = tuple(f.name for f in fields(OptimizerSettings) if f.name != "name")
#: Every key a cell can have.
CELL_KEYS = ("case", "seed", "preset", "t_f_max_s") + _SETTING_FIELDS + tuple(ROBOT_ALIASES) \
    + _ROBOT_FIELDS


class SweepSpecError(KickError, ValueError):
    """A sweep SPEC is malformed: unknown key, empty grid, wrong type, value out of range."""


@dataclass(frozen=True)
class Cell:
    """One run of the sweep.

    Attributes:
        index: position in the grid order (0-based).
        values: the grid keys' values of this cell (SPEC order), JSON-ready.
        case: ``"impact"`` or ``"push"``.
        seed: the DE's seed.
        settings: the optimiser settings of the run.
        params: the robot of the run.
        key: stable hash of everything that decides the run (:func:`cache_key`).
        name: the run folder's name under ``DIR/runs/`` (readable values, then the key).
    """

    index: int
    values: dict[str, Any]
    case: str
    seed: int
    settings: OptimizerSettings
    params: RobotParams
    key: str
    name: str


@dataclass(frozen=True)
class SweepSpec:
    """A checked SPEC: the grid's keys (table columns) and its cells in grid order."""

    grid_keys: tuple[str, ...]
    fixed: dict[str, Any]
    cells: tuple[Cell, ...]
    document: dict[str, Any]


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a SPEC file (relative ``config``/``params`` paths: from its folder)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SweepSpecError(f"{path}: cannot read the SPEC ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise SweepSpecError(f"{path}: not valid YAML{where}") from None
    return spec_from_mapping(doc, base=path.parent)


def spec_from_mapping(doc: Any, *, base: Path | None = None) -> SweepSpec:
    """Check a SPEC document and expand its grid into cells."""
    if not isinstance(doc, Mapping):
        raise SweepSpecError("SPEC: expected a mapping with 'grid' (and 'fixed')")
    for key in doc:
        if key not in TOP_KEYS:
            raise SweepSpecError(f"{key}: unknown SPEC section (known: {', '.join(TOP_KEYS)})")
    grid = doc.get("grid")
    if not isinstance(grid, Mapping) or not grid:
        raise SweepSpecError("grid: expected a non-empty mapping of key: [values]")
    fixed = doc.get("fixed") or {}
    if not isinstance(fixed, Mapping):
        raise SweepSpecError("fixed: expected a mapping of key: value")
    for section, block in (("grid", grid), ("fixed", fixed)):
        for key in block:
            if key not in CELL_KEYS:
                raise SweepSpecError(f"{section}.{key}: unknown key (known: case, seed, preset, "
                                     f"t_f_max_s, K, mu, the optimizer settings and robot fields)")
    for key in grid:
        if key in fixed:
            raise SweepSpecError(f"fixed.{key}: also in grid (give it in one place)")
        values = grid[key]
        if not isinstance(values, list) or not values:
            raise SweepSpecError(f"grid.{key}: expected a non-empty list of values")
        seen = set()
        for v in values:
            token = json.dumps(v, sort_keys=True, default=str)
            if token in seen:
                raise SweepSpecError(f"grid.{key}: duplicate value {v!r}")
            seen.add(token)
    _check_aliases(grid, fixed)
    grid = {k: [_number_text(k, v) for v in vals] for k, vals in grid.items()}
    fixed = {k: _number_text(k, v) for k, v in fixed.items()}
    for need in ("case", "seed"):
        if need not in grid and need not in fixed:
            raise SweepSpecError(f"{need}: missing (give it in grid or fixed)")
    config = _path(doc.get("config"), "config", base)
    params_file = _path(doc.get("params"), "params", base)
    try:
        presets = load_presets(config if config is not None else find_config_file())
    except KickError as exc:
        raise SweepSpecError(f"config: {exc}") from None
    try:
        robot = load_params(params_file)
    except KickError as exc:
        raise SweepSpecError(f"params: {exc}") from None
    keys = tuple(grid)
    cells = []
    for i, combo in enumerate(itertools.product(*(grid[k] for k in keys))):
        values = dict(zip(keys, combo))
        where = {k: f"grid.{k}" for k in keys} | {k: f"fixed.{k}" for k in fixed}
        cells.append(_cell(i, values, dict(fixed), where, presets, robot))
    names = [c.key for c in cells]
    if len(set(names)) != len(names):
        raise SweepSpecError("grid: two cells are the same run (a key that changes nothing?)")
    return SweepSpec(grid_keys=keys, fixed=dict(fixed), cells=tuple(cells),
                     document=json.loads(json.dumps(doc, default=str)))


_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _number_text(key: str, value: Any) -> Any:
    """PyYAML (YAML 1.1) reads ``1.7e5`` (an exponent without its sign) as a string: take
    such a string as the number it spells, for the numeric keys."""
    if key in ("case", "preset") or not isinstance(value, str):
        return value
    return float(value) if _FLOAT.fullmatch(value.strip()) else value


def _check_aliases(grid: Mapping[str, Any], fixed: Mapping[str, Any]) -> None:
    given = set(grid) | set(fixed)
    for short, full in ROBOT_ALIASES.items():
        if short in given and full in given:
            raise SweepSpecError(f"{short}: given twice (also as {full})")
    if "t_f_max_s" in given and "t_f_range_s" in given:
        raise SweepSpecError("t_f_max_s: given twice (also as t_f_range_s)")


def _path(value: Any, name: str, base: Path | None) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise SweepSpecError(f"{name}: expected a file path, got {value!r}")
    p = Path(value)
    return p if p.is_absolute() or base is None else base / p


def _cell(index: int, values: dict[str, Any], fixed: dict[str, Any], where: dict[str, str],
          presets: Mapping[str, OptimizerSettings], robot: RobotParams) -> Cell:
    every = {**fixed, **values}
    case = every["case"]
    if case not in ("impact", "push"):
        raise SweepSpecError(f"{where['case']}: expected impact or push, got {case!r}")
    seed = every["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepSpecError(f"{where['seed']}: expected an integer >= 0, got {seed!r}")
    preset = every.get("preset", DEFAULT_PRESET)
    if not isinstance(preset, str) or preset not in presets:
        raise SweepSpecError(f"{where.get('preset', 'fixed.preset')}: unknown preset {preset!r} "
                             f"(available: {', '.join(presets)})")
    settings = presets[preset]
    for key in _SETTING_FIELDS:
        if key in every:
            settings = _set(settings, key, every[key], where[key])
    if "t_f_max_s" in every:
        hi = every["t_f_max_s"]
        if isinstance(hi, bool) or not isinstance(hi, (int, float)) or not math.isfinite(hi):
            raise SweepSpecError(f"{where['t_f_max_s']}: expected a number of seconds, got {hi!r}")
        settings = _set(settings, "t_f_range_s", (settings.t_f_range_s[0], float(hi)),
                        where["t_f_max_s"])
    changes = {ROBOT_ALIASES.get(k, k): v for k, v in every.items()
               if k in ROBOT_ALIASES or k in _ROBOT_FIELDS}
    params = robot
    if changes:
        try:
            params = robot.replace(**changes)
        except ParameterError as exc:
            field = str(exc).split(":", 1)[0].removeprefix("robot.")
            short = {v: k for k, v in ROBOT_ALIASES.items()}.get(field, field)
            name = where.get(short, where.get(field, field))
            raise SweepSpecError(f"{name}: {str(exc).split(':', 1)[-1].strip()}") from None
    key = cache_key(case, settings, seed, params, recheck_top=RECHECK_TOP)
    return Cell(index=index, values=dict(values), case=case, seed=int(seed), settings=settings,
                params=params, key=key, name=_folder_name(values, key))


def _set(settings: OptimizerSettings, key: str, value: Any, where: str) -> OptimizerSettings:
    if isinstance(value, list):
        value = tuple(value)
    try:
        return settings.replace(**{key: value})
    except OptimizerSettingsError as exc:
        text = str(exc)
        text = text.split(":", 1)[1].strip() if text.startswith(f"{key}:") else text
        raise SweepSpecError(f"{where}: {text}") from None
    except (TypeError, ValueError) as exc:
        raise SweepSpecError(f"{where}: {exc}") from None


def _folder_name(values: Mapping[str, Any], key: str) -> str:
    parts = []
    for k, v in values.items():
        text = ",".join(f"{x:g}" if isinstance(x, float) else str(x) for x in v) \
            if isinstance(v, list) else (f"{v:g}" if isinstance(v, float) else str(v))
        safe = "".join(ch if ch.isalnum() or ch in ".-+," else "_" for ch in text)
        parts.append(safe if k == "case" else f"{k}{safe}")
    return "_".join(parts)[:80] + f"-{key[:12]}"
