"""Paper figures: every plot is written and is a non-trivial image; design plots from arrays."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from mjquad.viz import plots


@pytest.fixture(scope="module")
def result(thesis_f_3s):
    return thesis_f_3s


def assert_figure(path, min_width_px=700):
    """A PNG that is more than a blank canvas: real size, many colours, spread-out ink."""
    from PIL import Image

    assert path.is_file() and path.suffix == ".png"
    assert path.stat().st_size > 15_000
    img = np.asarray(Image.open(path).convert("RGB")).astype(float)
    assert img.shape[1] >= min_width_px  # 3.5 in at 300 dpi is 1050 px before the tight crop trims margins
    assert img.std() > 20
    ink = img.mean(axis=2) < 200
    rows, cols = np.nonzero(ink)
    assert ink.mean() > 0.01 and np.ptp(rows) > img.shape[0] / 2 and np.ptp(cols) > img.shape[1] / 2


def test_plot_all_writes_every_result_figure(tmp_path, result):
    r = dataclasses.replace(result, extra={k: v for k, v in result.extra.items() if k != "delays"})
    paths = plots.plot_all(r, tmp_path)
    assert [p.stem for p in paths] == ["position_profile", "translational_response", "angular_response",
                                       "consensus_error"]  # no delays recorded: that figure is skipped
    for p in paths:
        assert_figure(p)


def test_delay_signals_when_recorded(tmp_path, result):
    e = len(result.channels["receivers"])
    delays = 0.5 + 0.05 * np.sin(np.outer(result.times, np.arange(1, e + 1)))
    r = dataclasses.replace(result, extra={**result.extra, "delays": delays})
    paths = plots.plot_all(r, tmp_path)
    assert paths[-1].stem == "delay_signals"
    assert_figure(paths[-1])


def test_consensus_plot_marks_t_c_and_handles_never_settling(tmp_path, result):
    # 3 s of thesis-f never reaches 0.1 m: the figure says so instead of failing.
    assert plots.consensus_error(result, tmp_path / "e.png").is_file()
    settled = dataclasses.replace(result, cutoff=20.0)
    assert_figure(plots.consensus_error(settled, tmp_path / "e2.png"))


def test_design_figures_from_arrays(tmp_path):
    tops = list("abcdefghijk")
    ours = [plots.THESIS_TAU_MAX_MS[t] / 1e3 + 0.001 for t in tops]
    assert_figure(plots.tau_max_bars(tops + ["ring:6"], ours + [0.5], tmp_path / "bars.png"))
    v = np.linspace(0.5, 1.5, 11)
    pairs = np.array([(0, 1), (0, 3), (0, 4), (1, 3), (1, 4), (3, 4)])
    grid = 0.6 + 0.05 * np.add.outer(v, v)[None] * np.arange(1, 7)[:, None, None]
    assert_figure(plots.theta_surfaces(v, pairs, grid, tmp_path / "theta.png", "e"))
    g, s = np.logspace(-2, 2, 12), np.linspace(0, 4, 9)
    fz = np.add.outer(np.log10(g), -s / 2) < 0.5
    fxy = np.add.outer(np.log10(g), -s / 3) < 0.0
    assert_figure(plots.feasibility_region(g, s, fz, tmp_path / "feas.png", 0.5, "f", feasible_xy=fxy))
    assert_figure(plots.feasibility_region(g, s, fz & fxy, tmp_path / "feas1.png"))


def test_design_figures_from_scan_files(tmp_path):
    v = np.linspace(0.5, 1.5, 5)
    np.savez(tmp_path / "theta_scan.npz", topology="e", pairs=np.array([(0, 1), (3, 4)]), values=v,
             tau_max=0.6 + 0.1 * np.add.outer(v, v)[None].repeat(2, axis=0))
    assert_figure(plots.theta_surfaces_from_npz(tmp_path / "theta_scan.npz", tmp_path / "t.png"), 700)
    g, s = np.logspace(-1, 1, 6), np.linspace(0, 2, 5)
    f = np.add.outer(np.log10(g), -s) < 0
    np.savez(tmp_path / "gs.npz", topology="f", tau=0.5, gammas=g, ss=s, feasible_z=f, feasible_xy=f, feasible=f)
    assert_figure(plots.feasibility_from_npz(tmp_path / "gs.npz", tmp_path / "g.png"))


def test_tau_max_bars_rejects_mismatched_lengths(tmp_path):
    with pytest.raises(ValueError, match="2 topologies but 1"):
        plots.tau_max_bars(["a", "b"], [0.6], tmp_path / "x.png")


def test_cli_plot(tmp_path, thesis_f_3s_dir):
    import shutil

    r = tmp_path / "r"
    shutil.copytree(thesis_f_3s_dir, r)  # the shared result stays as it was
    p = subprocess.run([sys.executable, "-m", "mjquad", "plot", str(r)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    written = [line for line in p.stdout.splitlines() if line.endswith(".png")]
    assert len(written) >= 4 and all((r / "plots").joinpath(w.rsplit("/", 1)[-1]).is_file() for w in written)


def test_plots_leave_pyplot_alone(tmp_path, result):
    """The figures need no pyplot backend: pyplot is not imported and holds no figure afterwards."""
    code = ("import sys, dataclasses; from mjquad.viz import plots; from mjquad.core.result import Result; "
            f"plots.plot_all(Result.load({str(tmp_path / 'r')!r}), {str(tmp_path / 'p')!r}); "
            "print('matplotlib.pyplot' in sys.modules)")
    result.save(tmp_path / "r")
    env = {k: v for k, v in __import__("os").environ.items() if k != "MPLBACKEND"}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "False" and len(list((tmp_path / "p").glob("*.png"))) >= 4
