"""Animations: valid GIFs with one frame per output time, artists updated to each output's
fields and tracked robots, one colour scale per species over the whole flight, A - B column,
1-D and 3-D Results, clear errors for formats that cannot be written, files written atomically."""

from __future__ import annotations

import gc
import os

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib import animation
from PIL import Image

from adrswarm.cli import main
from adrswarm.plot import AnimationError, animate
from adrswarm.result import make_result, save_result
from adrswarm.scenarios import pollination
from adrswarm.simulate import simulate
from box_scenarios import box_scenario


@pytest.fixture(scope="module")
def flight():
    """A tracked micro flight over a row of flowers and the same fields halved (a known A - B)."""
    sc = pollination(
        "par1", n_robots=300, flowers_per_plant=200, t_end=0.5, output_every=0.1, hive=((4.0, 7.0), (6.0, 10.0))
    )
    a = simulate(sc, model="micro", seed=2, track=30)
    b = make_result(sc, "half", a["time"].values, 0.5 * a["concentration"].values, 0.5 * a["mass"].values)
    return a, b


def frames_of(path) -> list[np.ndarray]:
    with Image.open(path) as im:
        assert im.format == "GIF"
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB")))
        return out


def test_gif_has_one_frame_per_output_time_and_frames_change(flight, tmp_path):
    a, b = flight
    path = animate([a, b], tmp_path / "flight.gif", species=["B1"], fps=5, dpi=40)
    frames = frames_of(path)
    assert len(frames) == a.sizes["time"] == 6
    assert not np.array_equal(frames[0], frames[-1])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.gif"]  # no temporary left behind


# the frames are set and read one by one here, never played, which matplotlib warns about
@pytest.mark.filterwarnings("ignore:Animation was deleted without rendering anything")
def test_each_frame_shows_that_output_with_one_scale_for_the_flight(flight):
    a, b = flight
    anim = animate([a, b], species=["B0", "B1"])
    fig = anim._fig
    ims = [im for ax in fig.axes for im in ax.get_images()]
    assert len(ims) == 6  # 2 species x (A, B, A - B)
    conc = a["concentration"]
    for t in (0, 3, 5):
        anim._func(t)
        for row, s in enumerate(["B0", "B1"]):
            field = conc.sel(species=s).values
            a_im, b_im, d_im = ims[3 * row : 3 * row + 3]
            np.testing.assert_array_equal(a_im.get_array(), field[t])
            np.testing.assert_array_equal(d_im.get_array(), field[t] - 0.5 * field[t])
            assert a_im.get_clim() == b_im.get_clim() == (0.0, pytest.approx(float(field.max())))
            lo, hi = d_im.get_clim()
            assert lo == -hi and hi == pytest.approx(float(np.abs(0.5 * field).max()))
        # the tracked robots still flying, at their positions
        flying = a["robot_species"].values[t] >= 0
        dots = fig.axes[0].collections[0].get_offsets()
        np.testing.assert_array_equal(np.asarray(dots), a["positions"].values[t][flying])
        assert f"t = {a['time'].values[t]:.3g} s" in fig._suptitle.get_text()
    del anim, fig, ims, dots
    gc.collect()  # deleted here, under this test's filter, not in a later test


def test_one_d_and_three_d_results_animate(tmp_path):
    for dim in (1, 3):
        sc = box_scenario(dim, output={"cells": [6] * dim}, time={"dt": 0.01, "t_end": 0.2, "output_every": 0.1})
        r = simulate(sc, model="micro", seed=1, track=10)
        path = animate(r, tmp_path / f"d{dim}.gif", dpi=30)
        assert len(frames_of(path)) == r.sizes["time"] == 3
    anim = animate(r, z=0.9)  # the 3-D Result: the top cell is drawn
    np.testing.assert_array_equal(anim._fig.axes[0].get_images()[0].get_array(), r["concentration"].values[0, 0, -1])
    # shown as a notebook shows it (matplotlib warns when an animation is deleted undrawn)
    assert anim.to_jshtml().count("data:image/png;base64") == r.sizes["time"]


def test_formats_that_cannot_be_written_are_refused_first(flight, tmp_path, monkeypatch):
    a, _ = flight
    with pytest.raises(AnimationError, match=r"\.gif or \.mp4"):
        animate(a, tmp_path / "flight.avi")
    monkeypatch.setattr(animation.writers, "is_available", lambda name: name != "ffmpeg")
    with pytest.raises(AnimationError, match="ffmpeg"):
        animate(a, tmp_path / "flight.mp4")
    assert list(tmp_path.iterdir()) == []


def test_mp4_where_ffmpeg_exists(flight, tmp_path):
    # skipped without ffmpeg, except where ADRSWARM_REQUIRE_FFMPEG=1 (CI installs it): there it fails
    if not animation.writers.is_available("ffmpeg"):
        if os.environ.get("ADRSWARM_REQUIRE_FFMPEG") == "1":
            pytest.fail("ADRSWARM_REQUIRE_FFMPEG=1 but ffmpeg is not installed (apt-get install ffmpeg)")
        pytest.skip("ffmpeg is not installed")
    a, _ = flight
    path = animate(a, tmp_path / "flight.mp4", species=["B0"])
    assert path.stat().st_size > 1000 and path.read_bytes()[4:8] == b"ftyp"


def test_animate_command(flight, tmp_path):
    a, b = flight
    pa, pb = save_result(a, tmp_path / "a.nc"), save_result(b, tmp_path / "b.nc")
    out = tmp_path / "f.gif"
    res = CliRunner().invoke(
        main, ["animate", str(pa), str(pb), "-o", str(out), "-s", "B0", "--fps", "4", "--dpi", "30", "--no-difference"]
    )
    assert res.exit_code == 0, res.output
    assert len(frames_of(out)) == 6
    bad = CliRunner().invoke(main, ["animate", str(pa), "-o", str(tmp_path / "f.avi")])
    assert bad.exit_code == 2 and ".gif or .mp4" in bad.output
    bad = CliRunner().invoke(main, ["animate", str(pa), "-o", str(out), "-s", "Q"])
    assert bad.exit_code == 1 and "species 'Q'" in bad.output
