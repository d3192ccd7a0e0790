"""A sweep table reduced over seeds: best, median, and the push that left the wall kept apart."""
from __future__ import annotations

import math

from kick_ros.sweep.summary import markdown_table, summarize


def _row(case: str, alpha: float, seed: int, v: float | None, pressed: bool) -> dict[str, str]:
    return {"case": case, "alpha": repr(alpha), "seed": str(seed),
            "velocity": "" if v is None else repr(v), "contact_throughout": str(pressed)}


def test_a_strike_is_not_a_push_and_a_failed_cell_is_counted():
    rows = [_row("impact", 0.1, 1, 1.4, False), _row("impact", 0.1, 2, 1.5, False),
            _row("push", 0.1, 1, 0.45, True), _row("push", 0.1, 2, 1.28, False),
            _row("push", 0.1, 3, 0.47, True), _row("push", 0.2, 1, None, True),
            _row("push", 0.2, 2, 0.6, True)]
    s = summarize(rows, ["case", "alpha", "seed"])
    assert s.x_key == "alpha" and list(s.groups) == ["impact", "push"]
    p01, p02 = s.groups["push"]
    # the strike (1.28 m/s) is neither the push's best nor in its median
    assert (p01.velocities, p01.strikes, p01.best) == ((0.45, 0.47), (1.28,), 0.47)
    assert math.isclose(p01.median, 0.46)
    assert (p02.velocities, p02.failed, p02.strikes) == ((0.6,), 1, ())
    # a hit leaves the wall by definition: it stays in the impact group
    assert s.groups["impact"][0].velocities == (1.4, 1.5)
    (x, r), = s.ratio("impact", "push")
    assert x == 0.1 and math.isclose(r, 1.5 / 0.47)
    assert "0.4700 / 0.4600 (2)" in markdown_table(s)
