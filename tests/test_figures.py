"""The run directory's summary figure (zmpwalk.figures) and `zmpwalk plot`."""

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from synthetic_run import DURATION, PERIOD, PUSH, STOP, USAGE, write_synthetic_run
from zmpwalk.errors import UsageError
from zmpwalk.figures import load_run, push_intervals, summary_figure, write_summary_figure


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    return out, write_synthetic_run(out)


def _axis(fig, ylabel: str):
    (ax,) = [a for a in fig.axes if a.get_ylabel() == ylabel]
    return ax


def test_summary_png_is_a_sensible_picture(run_dir):
    out, _ = run_dir
    path = write_summary_figure(out)
    assert path == out / "summary.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as image:
        assert image.size == (1500, 1150)  # 15 × 11.5 in at 100 dpi
        pixels = np.asarray(image.convert("L"), dtype=float)
    # a blank page is one colour (std 0); axes, text and curves on white give tens
    assert pixels.std() > 20.0
    assert not list(out.glob(".*.part"))  # written under a temporary name, renamed


def test_figure_plots_the_run_s_own_data(run_dir):
    out, ts = run_dir
    fig = summary_figure(load_run(out))
    zmp_x = _axis(fig, "ZMP x [m]")
    (reference,) = [line for line in zmp_x.get_lines() if line.get_label() == "reference"]
    np.testing.assert_array_equal(reference.get_ydata(), ts["zmp_ref"][:, 0])
    assert zmp_x.get_xlim() == pytest.approx((0.0, DURATION - PERIOD))
    # torques as a fraction of model.mjb's ctrlrange: actuator 3 peaks at USAGE of its limit
    torque = _axis(fig, "torque / limit [%]")
    peaks = [np.nanmax(np.abs(line.get_ydata())) for line in torque.get_lines()
             if str(line.get_label()).endswith("N·m)")]  # fmt: skip
    assert max(peaks) == pytest.approx(100 * USAGE, rel=1e-3)
    assert any("knee" in str(line.get_label()) for line in torque.get_lines())  # model's name
    # the solve time is on a log scale in ms
    assert _axis(fig, "solve time [ms]").get_yscale() == "log"
    title = fig.get_suptitle()
    assert "synthetic_walk" in title and "FAILED" in title
    assert f"fell at t = {STOP:.2f} s" in title
    # the push shaded and the stop marked in the time panels, named once in the figure legend
    labels = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert labels == ["push on torso", "run stopped"]


def test_push_intervals_are_the_ticks_with_a_force():
    t = np.arange(500) * PERIOD
    xfrc = np.zeros((500, 3, 6))
    on = (t >= PUSH[0] - 1e-9) & (t < PUSH[1] - 1e-9)
    xfrc[on, 2, :3] = PUSH[2]
    xfrc[on, 2, 3:] = 5.0  # a torque alone is not a push here; with the force it is one
    ((start, end, body, peak),) = push_intervals(t, xfrc)
    assert (start, end, body) == (pytest.approx(PUSH[0]), pytest.approx(PUSH[1]), 2)
    np.testing.assert_array_equal(peak, PUSH[2])
    assert push_intervals(t, np.zeros((500, 3, 6))) == []


def test_incomplete_run_directory_is_one_clear_error(tmp_path):
    with pytest.raises(UsageError, match=r"summary\.json: missing"):
        load_run(tmp_path)
    (tmp_path / "summary.json").write_text("{}")
    np.savez(tmp_path / "timeseries.npz", t=np.zeros(3))
    with pytest.raises(UsageError, match="lacks ctrl"):
        load_run(tmp_path)


def test_plot_cli_redraws_and_rejects_bad_directories(run_dir, tmp_path):
    out, _ = run_dir
    figure = tmp_path / "redrawn.png"
    done = subprocess.run([sys.executable, "-m", "zmpwalk", "plot", str(out), "--out",
                           str(figure)], capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert figure.stat().st_size > 50_000  # a full page of panels, not an empty canvas
    missing = tmp_path / "nothing"
    done = subprocess.run([sys.executable, "-m", "zmpwalk", "plot", str(missing)],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and str(missing) in done.stderr
    assert "Traceback" not in done.stderr


def test_reproduction_figures_cut_a_diverged_trace_to_the_steady_range():
    from zmpwalk.reproductions import clip_diverged

    blow_up = np.array([0.0, 0.5, 1.2, 1.6, 40.0, np.inf, -3.0])
    cut = clip_diverged(blow_up, 0.0, 1.0)  # steady runs span [0, 1]: keep [-0.5, 1.5]
    np.testing.assert_array_equal(cut[:3], blow_up[:3])
    assert np.isnan(cut[3:]).all()
