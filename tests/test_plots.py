"""Figures: `plots.plot(result, ax=None)` returns the figure registered for the result's type (drawn
on the axes given, if any), and `plots.save` writes a figure or an animation whole or not at all."""

import os
import stat
import subprocess
import sys
from dataclasses import replace

import matplotlib

matplotlib.use("Agg")  # the tests draw without a display
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from spikearm import loop, plots
from spikearm.cli import main
from spikearm.experiments import recordings
from spikearm.experiments.sweeps import sweep_wta
from spikearm.loop.results import Comparison
from spikearm.robot import kinematics
from spikearm.robot.joints import JOINTS

RANGE = (-60.0, 60.0)


def task(name="J1", points=(0, 3, 1, 2)):
    return loop.JointTask(JOINTS[name], points, range_deg=RANGE)


@pytest.fixture(scope="module")
def snn_run():
    return loop.run([task()], "snn", seed=0, mismatch_cv=0.0)


@pytest.fixture(scope="module")
def two_joint_runs():
    tasks = [task("J1"), task("J2", (0, 1, 2, 3))]
    return [loop.run(tasks, c) for c in ("direct", "stepped")]


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def points_of(ax):
    """Every scatter point drawn on `ax`, as rows (x, y)."""
    return np.concatenate([c.get_offsets() for c in ax.collections] or [np.empty((0, 2))])


def tick_rows(ax):
    """Population label → its row (the label's tick position)."""
    return {t.get_text(): y for t, y in zip(ax.get_yticklabels(), ax.get_yticks())}


def test_sweep_raster_shows_each_case_winner_in_its_column(nominal):
    result = sweep_wta(4, 1, "wrap", nominal)
    fig = plots.plot(result)
    assert isinstance(fig, Figure) and len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.get_title().startswith("Shifted WTA sweep — positions 4, offset 1, boundary wrap")
    assert [t.get_text() for t in ax.texts] == ["ref 0", "ref 1", "ref 2", "ref 3"]
    width = ax.get_xlim()[1] / 4
    first_inR = tick_rows(ax)["inR"] - 1.5  # the label sits in the middle of its 4 rows
    xy = points_of(ax)
    for k in range(4):
        in_case = (xy[:, 0] >= k * width) & (xy[:, 0] < (k + 1) * width)
        inner = xy[in_case & (xy[:, 1] >= first_inR) & (xy[:, 1] < first_inR + 4)]
        assert set(inner[:, 1]) == {first_inR + (k + 1) % 4}  # input k wins inR[k + offset]


def test_plot_draws_on_the_axes_or_the_empty_figure_given(nominal):
    result = sweep_wta(4, 1, "wrap", nominal)
    fig, ax = plt.subplots()
    assert plots.plot(result, ax=ax) is fig and fig.axes == [ax] and ax.collections
    empty = plt.figure()
    assert plots.plot(result, ax=empty) is empty and len(empty.axes) == 1 and empty.axes[0].collections
    with pytest.raises(ValueError, match="already holds 1 axes; pass an empty figure"):
        plots.plot(result, ax=empty)
    with pytest.raises(ValueError, match="a sweep raster draws on 1 axes, not on 2 axes"):
        plots.plot(result, ax=plt.subplots(2, 1)[1])
    for wrong, given in (([], "0 axes"), ("top", "a str")):
        with pytest.raises(ValueError, match=f"draws on 1 axes, not on {given}: pass 1 matplotlib axes"):
            plots.plot(result, ax=wrong)


def test_recording_raster_puts_the_chip_above_the_model(nominal):
    name = "wta_ring4_offset1"
    comparison = recordings.comparison(name, nominal)
    replayed = comparison.replayed
    fig, axes = plt.subplots(2, 1)
    assert plots.plot(comparison, ax=axes) is fig
    chip, model = axes
    assert (chip.get_ylabel(), model.get_ylabel()) == ("chip (recorded)", "model (replayed)")
    assert chip.get_title().startswith("wta_ring4_offset1 — fitted; model seed 0, mismatch CV 0")
    assert len(points_of(chip)) == sum(len(spikes) for _, spikes in recordings.read(name))
    assert len(points_of(model)) == sum(len(spikes) for _, spikes in replayed)
    assert [t.get_text() for t in chip.texts] == [f"ref {i}" for i in range(4)]


def test_loop_figure_holds_the_run(snn_run):
    fig = plots.plot(snn_run)
    angle_ax, raster_ax, drive_ax = fig.axes
    lines = {line.get_label(): line for line in angle_ax.get_lines()}
    np.testing.assert_array_equal(lines["joint angle"].get_xdata(), snn_run.t_s)
    np.testing.assert_array_equal(lines["joint angle"].get_ydata(), snn_run.angle_deg[:, 0])
    centres = task().cell_centre_deg(snn_run.reference_cell[:, 0])
    np.testing.assert_array_equal(lines["reference cell"].get_ydata(), centres)
    assert "commanded cell (interpolated)" in lines and "next point requested" in lines
    assert angle_ax.get_title(loc="left").startswith("J1 snn: points [0, 3, 1, 2], C=4 F=4 offset 1 — done in")
    signal = snn_run.chip.ids("signal")
    n_signal = int(np.isin(snn_run.spikes.ids, signal).sum())
    assert n_signal >= 4  # one answer (or more) per point
    assert len(points_of(raster_ax)) == len(snn_run.spikes.times_s) + n_signal  # each signal spike marked too
    marked = [c for c in raster_ax.collections if len(c.get_offsets()) == n_signal and c.get_sizes()[0] > 10]
    assert len(marked) == 1 and np.allclose(marked[0].get_offsets()[:, 1], marked[0].get_offsets()[0, 1])
    rows = tick_rows(raster_ax)
    assert "inR" in rows and "signal" in rows and rows["signal"] == marked[0].get_offsets()[0, 1]
    gaps = np.diff(sorted(rows.values()))
    assert gaps.min() > 0.05 * (raster_ax.get_ylim()[1] - raster_ax.get_ylim()[0])  # labels apart
    np.testing.assert_array_equal(drive_ax.get_lines()[0].get_ydata(), snn_run.drive_V[:, 0])
    assert drive_ax.get_xlabel() == "time (s)"
    robot = replace(snn_run, settings=replace(snn_run.settings, transport="udp://127.0.0.1:25000"))
    assert len(plots.plot(robot).axes) == 2  # a robot reports no drive: no panel for it


def test_a_baseline_run_has_no_raster_and_takes_one_axes_per_panel(two_joint_runs):
    direct = two_joint_runs[0]
    labels = [ax.get_ylabel() for ax in plots.plot(direct).axes]
    assert labels == ["J1 (deg)", "J2 (deg)", "motor drive (V,\n1 ms mean)"]
    fig, axes = plt.subplots(3, 1)
    assert plots.plot(direct, ax=axes) is fig
    angle = [line for line in axes[1].get_lines() if line.get_label() == "joint angle"]
    np.testing.assert_array_equal(angle[0].get_ydata(), direct.angle_deg[:, 1])
    with pytest.raises(ValueError, match=r"the loop figure \(a panel per joint, the drive\) draws on 3 axes, not on 2"):
        plots.plot(direct, ax=axes[:2])


def test_side_by_side_overlays_the_controllers_per_joint(two_joint_runs):
    fig = plots.plot(Comparison(tuple(two_joint_runs)))
    assert len(fig.axes) == 2
    for j, ax in enumerate(fig.axes):
        lines = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
        assert [line.get_label().split(":")[0] for line in lines] == ["direct", "stepped"]
        for line, run in zip(lines, two_joint_runs):
            np.testing.assert_array_equal(line.get_ydata(), run.angle_deg[:, j])
    assert fig.axes[0].get_title(loc="left") == "J1: points [0, 3, 1, 2] (dotted: cell centres)"
    fig, axes = plt.subplots(2, 1)
    assert plots.plot(Comparison(tuple(two_joint_runs)), ax=axes) is fig and axes[1].get_lines()


def test_side_by_side_refuses_runs_of_other_tasks(two_joint_runs, snn_run):
    with pytest.raises(ValueError, match="the snn run.* followed other tasks than the direct run"):
        Comparison((two_joint_runs[0], snn_run))
    with pytest.raises(ValueError, match="no results to compare"):
        Comparison(())


def test_arm_animation_draws_the_arm_at_each_frame_and_saves_as_gif(snn_run, tmp_path):
    fig, (side, top) = plt.subplots(1, 2)
    anim = plots.arm_animation(snn_run, ax=(side, top), fps=10, max_s=0.5)
    out = plots.save(anim, tmp_path / "arm.gif")
    with Image.open(out) as gif:
        assert gif.n_frames == 6  # 0, 0.1, ..., 0.5 s
    assert not plt.fignum_exists(fig.number)
    last = np.searchsorted(snn_run.t_s, 0.5)
    expected = kinematics.link_points_m([snn_run.angle_deg[last, 0]])
    arm = side.get_lines()[0]
    np.testing.assert_allclose(arm.get_xdata(), expected[:, 0])
    np.testing.assert_allclose(arm.get_ydata(), expected[:, 2])
    assert fig.texts[0].get_text() == f"ED-Scorbot, snn controller — t = {snn_run.t_s[last]:.2f} s"


def test_arm_animation_refuses_what_it_cannot_draw(snn_run):
    with pytest.raises(ValueError, match="fps 0 must be > 0"):
        plots.arm_animation(snn_run, fps=0)
    wrist = loop.run([loop.JointTask(JOINTS["J5"], (0, 1), range_deg=(-30.0, 30.0))], "direct")
    with pytest.raises(ValueError, match=r"joints \['J5'\] have no DH links to draw"):
        plots.arm_animation(wrist)


def test_save_writes_the_png_and_closes_the_figure(two_joint_runs, tmp_path):
    fig = plots.plot(two_joint_runs[0])
    with pytest.raises(ValueError, match=r"cannot write '.*sub/run.png': folder '.*sub' does not exist; create it"):
        plots.save(fig, tmp_path / "sub" / "run.png")  # no folder made behind the user's back
    assert list(tmp_path.iterdir()) == [] and plt.fignum_exists(fig.number)
    (tmp_path / "sub").mkdir()
    out = plots.save(fig, tmp_path / "sub" / "run.png")
    with Image.open(out) as png:
        assert png.format == "PNG" and png.size == (1100, round((2.2 * 2 + 1.4 + 0.8) * 110))
    assert not plt.fignum_exists(fig.number)
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["run.png"]
    umask = os.umask(0o022)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask  # readable as any new file, not private


def test_save_refuses_a_wrong_suffix_and_keeps_the_figure(two_joint_runs, tmp_path):
    fig = plots.plot(two_joint_runs[0])
    with pytest.raises(ValueError, match=r"a figure is written as \.png; name the file \*\.png"):
        plots.save(fig, tmp_path / "run.gif")
    anim = plots.arm_animation(two_joint_runs[0], max_s=0.1)
    with pytest.raises(ValueError, match=r"an? animation is written as \.gif"):
        plots.save(anim, tmp_path / "arm.png")
    with pytest.raises(ValueError, match="save takes a matplotlib Figure or animation, not str"):
        plots.save("figure", tmp_path / "run.png")
    assert list(tmp_path.iterdir()) == [] and plt.fignum_exists(fig.number)
    plots.save(anim, tmp_path / "arm.gif")  # still whole after the refusal
    assert [p.name for p in tmp_path.iterdir()] == ["arm.gif"]


def test_save_into_an_unwritable_folder_is_one_clear_error_and_leaves_nothing(two_joint_runs, tmp_path):
    (tmp_path / "notes").write_text("a file where the folder should be")
    fig = plots.plot(two_joint_runs[0])
    with pytest.raises(ValueError, match=r"cannot write '.*notes/run.png'.*choose a folder one can write to"):
        plots.save(fig, tmp_path / "notes" / "run.png")
    assert [p.name for p in tmp_path.iterdir()] == ["notes"]
    assert plt.fignum_exists(fig.number)  # still open: it can be saved elsewhere
    plots.save(fig, tmp_path / "run.png")
    assert (tmp_path / "run.png").stat().st_size > 10_000


def test_a_write_failing_half_way_leaves_the_old_file_and_no_partial_one(two_joint_runs, tmp_path, monkeypatch):
    target = tmp_path / "run.png"
    target.write_bytes(b"the previous figure")

    def fail_half_way(self, fname, **kw):
        with open(fname, "wb") as f:
            f.write(b"\x89PNG half")
        raise OSError("No space left on device")

    monkeypatch.setattr(Figure, "savefig", fail_half_way)
    with pytest.raises(OSError, match="No space left"):
        plots.save(plots.plot(two_joint_runs[0]), target)
    assert [p.name for p in tmp_path.iterdir()] == ["run.png"]
    assert target.read_bytes() == b"the previous figure"


def test_cli_refuses_a_figure_path_it_cannot_write_before_running(tmp_path, capsys):
    for option, name, fix in (("--plot", "run.pdf", "*.png"), ("--gif", "arm.png", "*.gif")):
        with pytest.raises(SystemExit) as code:
            main(["run", "--trajectory", "0,1", "--range", "-60,60", option, str(tmp_path / name)])
        assert code.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and name in err and f"name the file {fix}" in err
    assert list(tmp_path.iterdir()) == []


def test_cli_run_writes_the_figure_and_the_animation(tmp_path, capsys):
    main(["run", "--trajectory", "0,1", "--range", "-10,10", "--controller", "direct",
          "--plot", str(tmp_path / "run.png"), "--gif", str(tmp_path / "arm.gif")])
    with Image.open(tmp_path / "run.png") as png, Image.open(tmp_path / "arm.gif") as gif:
        assert png.format == "PNG" and gif.format == "GIF" and gif.n_frames > 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.gif", "run.png"]


def test_importing_spikearm_does_not_import_matplotlib():
    code = ("import sys, spikearm, spikearm.cli, spikearm.plots, spikearm.loop, spikearm.experiments.sweeps, "
            "spikearm.experiments.recordings; print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_plot_is_chosen_by_the_result_type_and_refuses_what_has_none(two_joint_runs):
    assert plots.plot(two_joint_runs[0]).axes[0].get_ylabel() == "J1 (deg)"  # the loop figure
    with pytest.raises(ValueError, match=r"no figure for a dict: plot draws .*LoopResult.*SweepResult"):
        plots.plot({"controller": "direct"})


def test_no_result_imports_plotting():
    code = ("import sys, spikearm.loop, spikearm.scorbot.remote, spikearm.experiments.demo, "
            "spikearm.experiments.board, spikearm.experiments.calibrate, spikearm.experiments.robustness, "
            "spikearm.experiments.montecarlo; print(sorted(m for m in sys.modules if m.startswith('spikearm.plots')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
