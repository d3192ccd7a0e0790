"""Figures of a kick (kick_ros.plots, ``kick plot``): every figure type from a short plan
and from a short recorded bag, PNG validity and size, the drawing checked against the
model, and bad input."""
from __future__ import annotations

import math
import os
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("rosbags")

from kick_ros.cli.main import main  # noqa: E402
from kick_ros.core.model import body_points  # noqa: E402
from kick_ros.core.params import RobotParams  # noqa: E402
from kick_ros.core.plan import KickPlan, load_plan, save_plan  # noqa: E402
from kick_ros.core.simulate import simulate  # noqa: E402
from kick_ros.plots import load_source  # noqa: E402
from kick_ros.plots.animation import animation_times, write_animation  # noqa: E402
from kick_ros.plots.bag_figures import budget_curve, figure_bag_torques  # noqa: E402
from kick_ros.plots.contact import figure_normal_force  # noqa: E402
from kick_ros.plots.data import Signal  # noqa: E402
from kick_ros.plots.posture import POSTURE_TIMES, figure_posture, whole_cog  # noqa: E402
from synthetic_bags import SyntheticFault, write_synthetic_bag, write_synthetic_run  # noqa: E402
from kick_ros.plots.torques import figure_torques  # noqa: E402

# Pixel sizes every figure kind is documented to have (kick_ros/plots/style.py).
SIZES = {
    "posture.png": (520, 760),
    "torques.png": (800, 500),
    "normal_force.png": (800, 720),
    "bag_torques.png": (800, 820),
    "bag_angles.png": (800, 900),
    "budget.png": (800, 480),
    "convergence.png": (800, 700),
    "posture_compare.png": (1040, 760),
    "convergence_seeds.png": (800, 700),
}
KICK_FIGURES = ("posture.png", "torques.png", "normal_force.png")
BAG_FIGURES = ("bag_torques.png", "bag_angles.png", "budget.png")


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk, after checking signature and CRC."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG signature"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13, f"{path}: first chunk is not IHDR"
    body = data[16:16 + 13]
    (crc,) = struct.unpack(">I", data[29:33])
    assert zlib.crc32(kind + body) & 0xFFFFFFFF == crc, f"{path}: IHDR CRC mismatch"
    assert data[-12:-8] == b"\x00\x00\x00\x00" and data[-8:-4] == b"IEND", f"{path}: no IEND"
    width, height = struct.unpack(">II", body[:8])
    return width, height


def impact_plan() -> KickPlan:
    """The shipped impact kick (take-off near 0.065 s, a 0.3 ms impact)."""
    return load_plan(Path(__file__).resolve().parents[1] / "kick_ros" / "data" /
                     "default_plan.yaml")


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("plots")


@pytest.fixture(scope="module")
def plan_file(work) -> Path:
    return save_plan(impact_plan(), work / "impact.yaml")


@pytest.fixture(scope="module")
def bag(work) -> Path:
    """A short recorded bag (0.1 s at 1 kHz) with a fault injected at 0.08 s."""
    write_synthetic_bag(work / "kick_bag", impact_plan(), duration=0.1,
                        faults=[SyntheticFault(0.08, "stale", "no valid command for 12 ms")])
    return work / "kick_bag"


@pytest.fixture(scope="module")
def run_dir(work) -> Path:
    run = work / "run"
    write_synthetic_run(run, impact_plan(), duration=0.1)
    write_history(run / "history.csv", seed=1)
    return run


def write_history(path: Path, *, seed: int, generations: int = 30) -> Path:
    rng = np.random.default_rng(seed)
    lines = ["generation,best_velocity,feasible_fraction,beta,best_J,n_simulated"]
    v = 0.2
    for g in range(1, generations + 1):
        feasible = min(1.0, max(0.0, (g - 5) / 10))
        v += rng.uniform(0.0, 0.05) if feasible else 0.0
        best = repr(v) if feasible else "nan"
        beta = 0.108 * math.exp(-(g - 1) / 5) + 0.012
        lines.append(f"{g},{best},{feasible},{beta},0.12,{200 * g}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def run_cli(*args: str) -> int:
    return main([str(a) for a in args])


# ------------------------------------------------------------------ every figure type
def test_plot_from_plan_renders_paper_figures(plan_file, work, capsys):
    out = work / "fig_plan"
    assert run_cli("plot", plan_file, "--out", out) == 0
    printed = capsys.readouterr().out.split()
    assert sorted(Path(p).name for p in printed) == sorted(KICK_FIGURES)
    for name in KICK_FIGURES:
        assert png_size(out / name) == SIZES[name], name
    assert not any((out / n).exists() for n in BAG_FIGURES)  # a plan has no bag


def test_plot_from_bag_renders_every_kick_and_bag_figure(bag, work, capsys):
    out = work / "fig_bag"
    assert run_cli("plot", bag, "--out", out, "--gif") == 0
    captured = capsys.readouterr()
    assert "warning" not in captured.err
    for name in KICK_FIGURES + BAG_FIGURES:
        assert png_size(out / name) == SIZES[name], name
    assert (out / "animation.gif").read_bytes()[:6] == b"GIF89a"


def test_plot_from_run_folder_and_several_sources(run_dir, plan_file, work, capsys):
    other = work / "seeds"
    for seed in (2, 3, 4):
        write_history(other / f"seed{seed}" / "history.csv", seed=seed)
    out = work / "fig_many"
    assert run_cli("plot", run_dir, plan_file, other, "--out", out) == 0
    assert capsys.readouterr().err == ""
    for name in KICK_FIGURES + BAG_FIGURES + ("convergence.png",):
        assert png_size(out / "run" / name) == SIZES[name], name
    for name in KICK_FIGURES:
        assert png_size(out / "impact" / name) == SIZES[name]
    assert png_size(out / "seeds" / "convergence.png") == SIZES["convergence.png"]
    assert png_size(out / "posture_compare.png") == SIZES["posture_compare.png"]
    assert png_size(out / "convergence_seeds.png") == SIZES["convergence_seeds.png"]


def test_default_out_dir_of_a_run_folder(run_dir):
    assert run_cli("plot", run_dir) == 0
    assert png_size(run_dir / "figures" / "budget.png") == SIZES["budget.png"]


# ------------------------------------------------------------------ the drawing vs the model
def _posture_lines(fig):
    ax = fig.axes[0]
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 5]


@pytest.mark.parametrize("params", [RobotParams(), RobotParams(lengths_m=(0.1, 0.25, 0.35, 0.15))],
                         ids=["paper", "other-lengths"])
def test_posture_drawing_matches_model(params, work):
    plan = impact_plan()
    kick = load_source(save_plan(plan, work / "p.yaml"), params=params)
    fig = figure_posture([("x", kick.predicted, None)], params)
    lines = _posture_lines(fig)
    assert len(lines) == len(POSTURE_TIMES)
    # the toe of the first posture (t = 0) sits on the wall y = 0
    toe0 = lines[0].get_xydata()[0]
    assert abs(toe0[1]) <= 1e-12
    # every drawn link has the model's length, in the picture's data coordinates (m)
    for line in lines:
        xy = line.get_xydata()
        lengths = np.hypot(*np.diff(xy, axis=0).T)
        np.testing.assert_allclose(lengths, params.l, rtol=0, atol=1e-12)
    # the black dots are the whole-leg centre of gravity at the paper's instants
    traj = simulate(plan, params, sample_rate_hz=1000.0).trajectory
    dots = [ln for ln in fig.axes[0].get_lines() if len(ln.get_xdata()) == 1]
    assert len(dots) == len(POSTURE_TIMES)
    for t, dot in zip(POSTURE_TIMES, dots):
        k = int(round(t * 1000))
        assert dot.get_ydata()[0] == pytest.approx(traj.G_y[k], abs=1e-9)
        assert dot.get_color() in ("k", "black", (0.0, 0.0, 0.0, 1.0))
    # and equal scales on both axes, the wall inside the view
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    assert ax.get_ylim()[0] < 0.0 < ax.get_ylim()[1]


def test_recorded_posture_starts_on_the_wall(bag):
    kick = load_source(bag)
    rec = kick.recording.series
    fig = figure_posture([("rec", rec, None)], kick.params)
    lines = _posture_lines(fig)
    assert abs(lines[0].get_xydata()[0][1]) <= 1e-12
    for line in lines:
        lengths = np.hypot(*np.diff(line.get_xydata(), axis=0).T)
        np.testing.assert_allclose(lengths, kick.params.l, atol=1e-12)
    # 0.2 s is past this 0.1 s recording: only the instants it covers are drawn
    assert len(lines) == sum(1 for t in POSTURE_TIMES if t <= 0.1 + 1e-9)


def test_whole_cog_is_mass_weighted():
    params = RobotParams()
    z = np.array([0.5, 1.0, -0.4, 0.3])
    pts = body_points(params, z)
    # uniform bars: each COG is the midpoint of its link
    mids = 0.5 * (pts[:-1] + pts[1:])
    expect = (params.m[:, None] * mids).sum(axis=0) / params.m.sum()
    np.testing.assert_allclose(whole_cog(params, z), expect, atol=1e-15)


def test_torque_figure_colours_and_values(plan_file):
    kick = load_source(plan_file)
    fig = figure_torques(kick)
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("$\\tau")]
    assert [ln.get_color() for ln in lines] == ["tab:red", "tab:blue", "tab:green"]
    t = lines[0].get_xdata()
    expect = kick.plan.torque(t)
    for k, ln in enumerate(lines):
        np.testing.assert_allclose(ln.get_ydata(), expect[:, k], atol=1e-12)


def test_normal_force_figure_resolves_the_impact(plan_file):
    kick = load_source(plan_file)
    res = kick.result
    assert res.takeoff and res.takeoff_time - res.contact_start < 1e-3  # an impact
    fig = figure_normal_force(kick)
    zoom = fig.axes[1]
    (line,) = [ln for ln in zoom.get_lines() if ln.get_label().startswith("simulated")]
    t_ms, f_kn = line.get_xdata(), line.get_ydata()
    in_contact = f_kn > 0.0
    assert in_contact.sum() >= 100  # the 0.3 ms impact is resolved by many samples
    assert f_kn.max() * 1e3 == pytest.approx(res.peak_normal_force, rel=1e-3)
    lo, hi = zoom.get_xlim()
    assert lo <= res.contact_start * 1e3 and res.contact_end * 1e3 <= hi
    assert hi - lo < 2.0  # ms: a zoom, not the whole kick


def test_budget_curve_is_the_zero_order_hold_integral():
    # each command is held until the next one; the last one for one median period
    t = np.array([0.0, 1e-3, 3e-3, 6e-3])
    tau = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0], [1.0, 1.0, 0.0]])
    curve = budget_curve(Signal(t, tau))
    holds = np.array([1e-3, 2e-3, 3e-3, 2e-3])
    expect = np.concatenate([[0.0], np.cumsum((tau ** 2).sum(axis=1) * holds)])
    np.testing.assert_allclose(curve.t, np.append(t, 8e-3), atol=1e-15)
    np.testing.assert_allclose(curve.y, expect, rtol=1e-12)


def test_bag_budget_and_fault_match_what_was_recorded(bag):
    kick = load_source(bag)
    rec = kick.recording
    # the monitor's own count (on /diagnostics) agrees with the integral of the commands
    curve = budget_curve(rec.commands)
    np.testing.assert_allclose(curve.at(rec.budget_used.t), rec.budget_used.y, atol=1e-8)
    # the fault is found at its time with its message, and drawn there
    assert [(round(f.t, 9), f.message) for f in rec.faults] == \
        [(0.08, "stale: no valid command for 12 ms")]
    assert np.all(rec.commands.y[rec.commands.t >= 0.08] == 0.0)
    fig = figure_bag_torques(kick)
    for ax in fig.axes:
        marks = [ln for ln in ax.get_lines() if ln.get_color() == "crimson"]
        assert [ln.get_xdata()[0] for ln in marks] == [pytest.approx(0.08)]


def test_recorded_takeoff_matches_the_synthetic_run(work):
    kick_info = write_synthetic_bag(work / "bag_takeoff", impact_plan(), duration=0.1)
    rec = load_source(work / "bag_takeoff").recording.series
    assert rec.takeoff_time == pytest.approx(kick_info.realised_takeoff_time, abs=1e-9)
    assert rec.takeoff_velocity == pytest.approx(kick_info.realised_velocity, rel=1e-9)
    # and the stepped kick is close to the offline prediction (1 kHz zero-order hold)
    assert rec.takeoff_velocity == pytest.approx(kick_info.predicted_velocity, rel=0.02)


def test_gaps_in_a_recording_are_shown_not_bridged(work, capsys):
    t = np.concatenate([np.arange(0, 51) * 1e-3, np.arange(150, 201) * 1e-3])
    sig = Signal(t, np.column_stack([t, -t, t, 0.5 + t]))
    assert sig.gaps() == [(pytest.approx(0.05), pytest.approx(0.15))]
    broken = sig.broken_at_gaps()
    assert len(broken) == len(sig) + 1 and np.isnan(broken.y).sum() == 4
    from kick_ros.plots.posture import postures_at

    shown, _ = postures_at(sig, POSTURE_TIMES)
    assert shown == [0.0, 0.02, 0.04, 0.2]  # 0.06 to 0.1 s fall in the gap
    # a bag that lost messages: plotted with a warning naming the topics and the gap
    path = work / "bag_gap"
    write_synthetic_bag(path, impact_plan(), duration=0.1, drop=(0.07, 0.09))
    assert run_cli("plot", path, "--out", work / "fig_gap") == 0
    err = capsys.readouterr().err
    assert "/joint_states has gaps" in err and "0.0700-0.0900 s" in err
    assert "/toe_force/wrench has gaps" in err
    kick = load_source(path)
    fig = figure_posture([("gap", kick.recording.series, None)], kick.params)
    assert len(_posture_lines(fig)) == 5  # 0, 0.02, 0.04, 0.06, 0.1 (0.08 is in the gap)


def test_animation_frames_follow_the_kick(plan_file, work):
    from PIL import Image

    kick = load_source(plan_file)
    times = animation_times(kick.predicted, frame_dt=0.02)
    peak_t = kick.predicted.normal_force.t[np.argmax(kick.predicted.normal_force.y)]
    assert np.any(np.isclose(times, peak_t, atol=0, rtol=0))  # the impact is a frame
    path = write_animation(kick.predicted, kick.params, work / "a.gif", frame_dt=0.02)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == (480, 640)
        assert im.n_frames == len(times)


# ------------------------------------------------------------------ bad input
def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def test_bag_missing_some_topics_gives_the_figures_it_can(work, capsys):
    path = work / "bag_partial"
    write_synthetic_bag(path, impact_plan(), duration=0.05, topics=["/joint_states", "/clock"])
    out = work / "fig_partial"
    assert run_cli("plot", path, "--out", out) == 0
    err = capsys.readouterr().err
    assert "/toe_force/wrench" in err and "/effort_controller/commands" in err
    assert png_size(out / "posture.png") == SIZES["posture.png"]
    assert png_size(out / "bag_angles.png") == SIZES["bag_angles.png"]
    # torques come from the joint states' efforts when no commands were recorded
    assert png_size(out / "torques.png") == SIZES["torques.png"]
    assert not (out / "normal_force.png").exists() and not (out / "budget.png").exists()


def test_bag_without_the_kick_topics_is_an_error(work, capsys):
    path = work / "bag_useless"
    write_synthetic_bag(path, impact_plan(), duration=0.02, topics=["/clock", "/diagnostics"])
    assert run_cli("plot", path, "--out", work / "fig_useless") == 2
    _one_line_error(capsys, "/joint_states", "/toe_force/wrench", "/effort_controller/commands")
    assert not (work / "fig_useless").exists()


def test_truncated_bag_is_an_error(bag, work, capsys):
    cut = work / "bag_cut"
    shutil.copytree(bag, cut)
    mcap = next(cut.glob("*.mcap"))
    os.truncate(mcap, mcap.stat().st_size // 2)
    assert run_cli("plot", cut, "--out", work / "fig_cut") == 2
    _one_line_error(capsys, str(cut), "kick bag recover")


@pytest.mark.parametrize("text, field", [
    ("t_f: 0.08\nphi0: [1.2, -0.6, 0.6]\n", "a"),
    ("t_f: [unclosed\n", "not valid YAML"),
    ("t_f: -1\nphi0: [1.2, -0.6, 0.6]\na: [[1, 0, 0]]\n", "t_f"),
])
def test_unreadable_plan_is_an_error(text, field, work, capsys):
    path = work / "bad_plan.yaml"
    path.write_text(text)
    assert run_cli("plot", path, "--out", work / "fig_bad") == 2
    _one_line_error(capsys, field)


def test_an_output_folder_that_cannot_be_made_is_an_error(plan_file, work, capsys):
    blocker = work / "a_file"
    blocker.write_text("")
    assert run_cli("plot", plan_file, "--out", blocker / "figures") == 2
    _one_line_error(capsys, "--out", "a_file", "cannot create")
    assert not (blocker.parent / "figures").exists()


def test_nothing_there_and_bad_history_are_errors(work, capsys):
    assert run_cli("plot", work / "no_such_thing") == 2
    _one_line_error(capsys, "no_such_thing", "no such file")
    csv = work / "bad_history.csv"
    csv.write_text("generation,best_velocity\n1,0.5\n")
    assert run_cli("plot", csv) == 2
    _one_line_error(capsys, "feasible_fraction")
    empty = work / "empty_dir"
    empty.mkdir()
    assert run_cli("plot", empty) == 2
    _one_line_error(capsys, "plan.yaml", "history.csv")


# ------------------------------------------------------------------ optimiser runs
def test_seed_folders_sort_naturally_and_many_seeds_keep_the_legend_short(work):
    from kick_ros.plots.convergence import MAX_SEED_LABELS, figure_convergence

    folder = work / "twelve_seeds"
    for seed in range(1, 13):
        write_history(folder / f"seed{seed}" / "history.csv", seed=seed)
    kick = load_source(folder)
    assert [h.label for h in kick.histories] == [f"seed{s}" for s in range(1, 13)]
    fig = figure_convergence(kick.histories, title="twelve")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert len(labels) <= MAX_SEED_LABELS and not any(lb.startswith("seed") for lb in labels)
    assert "12 seeds" in fig.axes[0].get_title()
    # few seeds: each one named in the legend
    few = figure_convergence(kick.histories[:3])
    assert [t.get_text() for t in few.axes[0].get_legend().get_texts()][:3] == \
        ["seed1", "seed2", "seed3"]


def test_spread_over_seeds_of_several_sources_is_not_pooled(work):
    from kick_ros.plots.convergence import figure_convergence_groups, seed_spread

    a = [load_source(write_history(work / "grpA" / f"s{k}" / "history.csv", seed=k))
         .histories[0] for k in (1, 2, 3)]
    b = [load_source(write_history(work / "grpB" / f"s{k}" / "history.csv", seed=10 + k))
         .histories[0] for k in (1, 2)]
    fig = figure_convergence_groups([("A", a), ("B", b)])
    vax = fig.axes[0]
    medians = [ln for ln in vax.get_lines() if ln.get_linewidth() > 2.0]
    assert len(medians) == 2 and medians[0].get_color() != medians[1].get_color()
    for line, hs in zip(medians, (a, b)):  # each median is over its own group only
        _, _, med, _ = seed_spread(hs, "best_velocity")
        np.testing.assert_allclose(line.get_ydata(), med, equal_nan=True)
    assert "A: 3 seeds" in vax.get_title() and "B: 2 seeds" in vax.get_title()
    # kick plot over the two folders writes that figure
    assert run_cli("plot", work / "grpA", work / "grpB", "--out", work / "fig_grp") == 0
    assert png_size(work / "fig_grp" / "convergence_seeds.png") == SIZES["convergence_seeds.png"]


def test_kick_run_folder_borrows_the_optimiser_history(work, capsys):
    import json

    run = work / "run_cached"
    write_synthetic_run(run, impact_plan(), duration=0.05)
    assert not (run / "history.csv").exists()
    cache = work / "cache_entry"
    write_history(cache / "history.csv", seed=7)
    summary = json.loads((run / "summary.json").read_text())
    summary["optimizer"] = {"plan_source": {"kind": "cache", "path": str(cache)}}
    (run / "summary.json").write_text(json.dumps(summary))
    kick = load_source(run)
    assert len(kick.histories) == 1 and kick.histories[0].path == cache / "history.csv"
    assert any("optimiser's folder" in w for w in kick.warnings)
    out = work / "fig_cached"
    assert run_cli("plot", run, "--out", out) == 0
    assert png_size(out / "convergence.png") == SIZES["convergence.png"]
    # the cache entry gone: no convergence, the other figures still drawn
    (cache / "history.csv").unlink()
    assert load_source(run).histories == ()
