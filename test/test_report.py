"""``kick report RUN_DIR``: one self-contained page with the figures, the summary table and
an animation; bad input is one line and exit 2."""
from __future__ import annotations

import base64
import io
import json
import re
import struct
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("rosbags")

from kick_ros.cli.main import main  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.plots import load_source  # noqa: E402
from kick_ros.plots.report import peak_reactions, summary_rows  # noqa: E402
from synthetic_bags import SyntheticFault, write_synthetic_bag, write_synthetic_run  # noqa: E402

PLAN = Path(__file__).resolve().parents[1] / "kick_ros" / "data" / "default_plan.yaml"


class _Page(HTMLParser):
    """Collects every src/href of a page, and the text of its table cells."""

    def __init__(self) -> None:
        super().__init__()
        self.srcs: list[str] = []
        self.links: list[str] = []
        self.cells: list[str] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "src" in attrs:
            self.srcs.append(attrs["src"])
        if "href" in attrs:
            self.links.append(attrs["href"])
        if tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.cells.append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def _embedded(page: _Page, mime: str) -> list[bytes]:
    prefix = f"data:{mime};base64,"
    return [base64.b64decode(s[len(prefix):], validate=True) for s in page.srcs
            if s.startswith(prefix)]


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("report") / "run_seed7"
    plan = load_plan(PLAN)
    plan.extra.update({"seed": 7, "case": "impact"})
    write_synthetic_run(run, plan, duration=0.1,
                        faults=[SyntheticFault(0.09, "estop", "operator pressed e-stop")])
    lines = ["generation,best_velocity,feasible_fraction,beta"]
    lines += [f"{g},{0.3 + 0.01 * g},{min(1.0, g / 10)},{0.012 + 0.1 * np.exp(-g)}"
              for g in range(1, 21)]
    (run / "history.csv").write_text("\n".join(lines) + "\n")
    return run


def test_report_is_one_self_contained_page(run_dir, capsys):
    assert main(["report", str(run_dir), "--frame-ms", "10"]) == 0
    out = capsys.readouterr()
    path = run_dir / "report.html"
    assert out.out.strip() == str(path)
    page = _parse(path)
    # nothing is fetched from anywhere: every image is a data: URI
    assert page.srcs and all(s.startswith("data:") for s in page.srcs)
    assert all(not re.match(r"^(https?:|file:|/|\.)", h) for h in page.links)
    pngs = _embedded(page, "image/png")
    sizes = sorted(_png_size(p) for p in pngs)
    # Fig. 6, 7, 8, the three bag figures and the convergence figure
    assert sizes == sorted([(520, 760), (800, 500), (800, 720), (800, 820), (800, 900),
                            (800, 480), (800, 700)])
    (gif,) = _embedded(page, "image/gif")
    from PIL import Image

    with Image.open(io.BytesIO(gif)) as im:
        assert im.format == "GIF" and im.size == (480, 640)
        assert im.n_frames >= 11  # 0 to 0.1 s every 10 ms, and the impact


def test_report_table_holds_the_run_summary(run_dir):
    if not (run_dir / "report.html").exists():
        assert main(["report", str(run_dir), "--no-animation"]) == 0
    page = _parse(run_dir / "report.html")
    cells = page.cells
    summary = json.loads((run_dir / "summary.json").read_text())
    kick = load_source(run_dir)

    def row(name: str) -> list[str]:
        k = cells.index(name)
        return cells[k:k + 3]

    v = row("take-off velocity dG_y/dt")
    assert v[1] == f"{kick.result.takeoff_velocity:.5g} m/s"
    assert v[2].startswith(f"{summary['realised_velocity']:.5g} m/s")
    assert "summary.json" in v[2]
    assert row("torque consumption J (N^2 m^2 s)")[1] == f"{kick.plan.J:.5g}"
    assert row("torque consumption J (N^2 m^2 s)")[2].startswith(f"{summary['J_applied']:.5g}")
    assert row("t_f (torque duration)")[1] == f"{kick.plan.t_f:.5g} s"
    assert row("take-off time")[1] == f"{kick.result.takeoff_time:.5g} s"
    assert row("peak normal force f_N")[1] == f"{kick.result.peak_normal_force:.5g} N"
    assert "estop: operator pressed e-stop" in row("faults")[2]
    assert row("seed")[1] == "7" and row("case")[1] == "impact"
    for joint in ("ankle", "knee", "hip"):
        assert row(f"peak joint reaction, {joint}")[1].endswith(" N")


def test_peak_reactions_bound_the_wall_force_at_the_ankle(run_dir):
    # Newton on the foot: the ankle's reaction balances the wall's force on the toe plus
    # the foot's inertia, so over an impact it is of the order of the peak f_N, not zero
    kick = load_source(run_dir)
    peaks = peak_reactions(kick)
    r = kick.predicted.reactions
    assert peaks["ankle"] == pytest.approx(np.hypot(r.y[:, 0], r.y[:, 1]).max())
    assert 0.1 * kick.result.peak_normal_force < peaks["ankle"] < 2 * kick.result.peak_normal_force
    # the rail's moment on the torso is the hip motor's reaction: |tau_hip| at most
    hip = np.abs(kick.predicted.torque.y[:, 2]).max()
    assert peaks["rail moment"] == pytest.approx(hip, abs=1e-9)


def test_report_of_a_bag_missing_topics_warns_and_still_writes(tmp_path, capsys):
    bag = tmp_path / "partial_bag"
    write_synthetic_bag(bag, load_plan(PLAN), duration=0.05,
                        topics=["/joint_states", "/effort_controller/commands"])
    assert main(["report", str(bag), "--no-animation", "--out", str(tmp_path / "r.html")]) == 0
    err = capsys.readouterr().err
    assert "/toe_force/wrench" in err
    page = _parse(tmp_path / "r.html")
    assert len(_embedded(page, "image/png")) == 5  # posture, torques, bag x3: no Fig. 8
    rows = summary_rows(load_source(bag))
    assert rows[0][0] == "take-off velocity dG_y/dt"


def test_report_bad_input_is_one_line_exit_2(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing_run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing_run" in err[0]
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "plan.yaml").write_text("t_f: 0.08\n")
    assert main(["report", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "phi0" in err[0]
    assert not (tmp_path / "run" / "report.html").exists()
