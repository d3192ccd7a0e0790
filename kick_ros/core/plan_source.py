"""Where the optimiser node's plan came from, as a record (``optimizer.plan_source`` of a
run summary) rather than a sentence to be parsed back.

Kinds: ``given`` (handed to the node in-process), ``file`` (``plan_file``; ``path`` is the
file), ``cache`` (a cached DE run; ``path`` is its result folder), ``de`` (a DE run stored
in the cache, ``path`` its result folder, or not stored: no ``path``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["PLAN_SOURCE_KINDS", "PlanSource"]

PLAN_SOURCE_KINDS = ("given", "file", "cache", "de")


@dataclass(frozen=True)
class PlanSource:
    """Where a plan came from.

    Attributes:
        kind: one of :data:`PLAN_SOURCE_KINDS`.
        path: the plan file (``file``) or the DE run's result folder (``cache``, ``de``);
            None where there is none.
    """

    kind: str
    path: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in PLAN_SOURCE_KINDS:
            raise ValueError(f"plan source kind: expected one of {PLAN_SOURCE_KINDS}, got "
                             f"{self.kind!r}")

    @classmethod
    def given(cls) -> "PlanSource":
        return cls("given")

    @classmethod
    def file(cls, path: str | os.PathLike[str]) -> "PlanSource":
        return cls("file", os.fspath(path))

    @classmethod
    def de_run(cls, folder: str | os.PathLike[str] | None, *, cached: bool) -> "PlanSource":
        """A DE run's result: found in the cache (``cached``) or just run (``folder`` None
        when it was not stored)."""
        return cls("cache" if cached else "de", None if folder is None else os.fspath(folder))

    def __str__(self) -> str:
        """One line for logs and ``/diagnostics``."""
        if self.kind == "given":
            return "given"
        if self.kind == "file":
            return f"file {self.path}"
        if self.path is None:
            return "DE run (not cached)"
        return f"{'cache' if self.kind == 'cache' else 'DE run'} {self.path}"

    def to_json_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "path": self.path}

    @classmethod
    def from_json_dict(cls, value: Any) -> "PlanSource | None":
        """The record :meth:`to_json_dict` wrote, or None for anything else."""
        if not isinstance(value, dict) or value.get("kind") not in PLAN_SOURCE_KINDS:
            return None
        path = value.get("path")
        return cls(value["kind"], path if isinstance(path, str) else None)

    def result_folder(self) -> Path | None:
        """The DE run's result folder, if the plan came from one that still exists."""
        if self.kind not in ("cache", "de") or self.path is None:
            return None
        folder = Path(self.path)
        return folder if folder.is_dir() else None
