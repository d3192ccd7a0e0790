"""Where the optimiser's plan came from: a record that survives JSON, and the one line the
logs and ``/diagnostics`` show."""
from __future__ import annotations

import json

import pytest

from kick_ros.core.plan_source import PLAN_SOURCE_KINDS, PlanSource


def test_every_kind_round_trips_through_json(tmp_path):
    sources = [PlanSource.given(), PlanSource.file(tmp_path / "p.yaml"),
               PlanSource.de_run(tmp_path, cached=True), PlanSource.de_run(tmp_path, cached=False),
               PlanSource.de_run(None, cached=False)]
    assert {s.kind for s in sources} == set(PLAN_SOURCE_KINDS)
    for s in sources:
        assert PlanSource.from_json_dict(json.loads(json.dumps(s.to_json_dict()))) == s


def test_the_line_for_logs_and_diagnostics(tmp_path):
    assert str(PlanSource.given()) == "given"
    assert str(PlanSource.file("/a b/p.yaml")) == "file /a b/p.yaml"
    assert str(PlanSource.de_run("/c/k", cached=True)) == "cache /c/k"
    assert str(PlanSource.de_run("/c/k", cached=False)) == "DE run /c/k"
    assert str(PlanSource.de_run(None, cached=False)) == "DE run (not cached)"


def test_result_folder_only_for_an_existing_de_run_folder(tmp_path):
    assert PlanSource.de_run(tmp_path, cached=True).result_folder() == tmp_path
    assert PlanSource.de_run(tmp_path, cached=False).result_folder() == tmp_path
    assert PlanSource.de_run(tmp_path / "gone", cached=True).result_folder() is None
    assert PlanSource.de_run(None, cached=False).result_folder() is None
    assert PlanSource.file(tmp_path).result_folder() is None  # a plan file names no run


def test_anything_else_is_no_source():
    for value in (None, "cache /x", {}, {"kind": "DE run", "path": "/x"}, {"kind": 3}, [1]):
        assert PlanSource.from_json_dict(value) is None
    assert PlanSource.from_json_dict({"kind": "cache", "path": 5}) == PlanSource("cache")
    with pytest.raises(ValueError, match="plan source kind"):
        PlanSource("DE run")
