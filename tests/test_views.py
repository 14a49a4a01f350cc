"""What people look at: `ftismc run --animate` pages and `ftismc plot` figures."""

import base64
import re

import matplotlib.image
import pytest

from ftismc_drake import cli

PUSH = "human: {amplitudes: [1.0, -1.0], t_on: 0.05, t_off: 0.35, ramp: 0.1}"


@pytest.fixture(scope="module")
def animated_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    page = out / "animation.html"
    code = cli.main(["run", "--controller", "ftismc_bsp", "--duration", "0.4", "--set", PUSH,
                     "--out", str(out), "--animate", str(page)])
    assert code == 0
    return out, page


def test_animation_page_is_standalone_and_holds_arm_paths_and_force(animated_run):
    _, page = animated_run
    html = page.read_text()
    # Nothing is loaded from elsewhere: meshcat's JavaScript and the scene are in the page.
    assert not re.search(r"<script[^>]*\ssrc=", html)
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    scene = b"".join(base64.b64decode(blob) for blob in blobs)
    for path in (b"visualizer/two_link", b"paths/desired", b"paths/reference", b"human_force/shaft",
                 b"markers/reference"):
        assert path in scene, path
    assert b"set_animation" in scene


def test_plot_redraws_every_standard_figure_from_the_log(animated_run, tmp_path, capsys):
    run_dir, _ = animated_run
    code = cli.main(["plot", str(run_dir), "--out", str(tmp_path)])
    assert code == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["human_force.png", "inputs.png", "sliding.png", "tracking.png"]
    for name in names:
        image = matplotlib.image.imread(tmp_path / name)
        assert image.shape[0] > 300 and image.shape[1] > 500
        # The figure has content, not a blank canvas.
        assert image[..., :3].std() > 0.05
    assert str(tmp_path / "inputs.png") in capsys.readouterr().out


def test_plot_of_a_folder_without_a_log_is_a_one_line_error(tmp_path, capsys):
    assert cli.main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no log.npz" in err and "Traceback" not in err


def test_every_standard_figure_labels_its_axes_with_units(animated_run):
    from ftismc_drake.runs.log import RunLog
    from ftismc_drake.studies import plotting

    run_dir, _ = animated_run
    logs = RunLog.load(run_dir)
    for draw in (plotting.tracking_figure, plotting.inputs_figure, plotting.human_figure,
                 plotting.sliding_figure):
        fig = draw(logs, "t")
        for ax in fig.axes:
            assert re.search(r"\[.+\]", ax.get_ylabel()), (draw.__name__, ax.get_ylabel())
        assert any(ax.get_xlabel() == "time [s]" for ax in fig.axes), draw.__name__
        plotting.plt.close(fig)


def test_long_lines_are_drawn_as_their_min_max_envelope():
    import numpy as np

    from ftismc_drake.studies.plotting import envelope

    rng = np.random.default_rng(3)
    t = np.arange(30_001) * 1e-3
    y = np.sin(t) + rng.normal(0.0, 0.1, t.size)
    y[12_345] = 5.0  # a one-sample spike must survive
    te, ye = envelope(t, y, points=4000)
    assert ye.size <= 4000 and np.all(np.diff(te) >= 0)  # in time order
    assert ye.max() == 5.0 and ye.min() == y.min()
    # Every kept point is a sample of the line, and each block keeps its own extremes.
    assert set(ye.tolist()) <= set(y.tolist())
    size = -(-t.size // 2000)
    for k in (0, 617, t.size // size):
        block = y[k * size:(k + 1) * size]
        assert {block.min(), block.max()} <= set(ye[2 * k:2 * k + 2].tolist())
    short_t, short_y = envelope(t[:100], y[:100])
    assert np.array_equal(short_t, t[:100]) and np.array_equal(short_y, y[:100])  # short lines as they are
