"""Obstacles, outline and map are drawn over the fields of plots and animations."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from adrswarm.plot.fields import plot_fields
from adrswarm.plot.walls import draw_environment
from adrswarm.result import make_result
from box_scenarios import box_scenario


def _result(s):
    times = s.output_times()
    conc = np.ones((len(times), 1) + s.grid.shape)
    return make_result(s, "macro", times, conc, np.ones((len(times), 1)), options={}, seed=None, wall_time=0.0)


def test_every_kind_is_drawn():
    s = box_scenario(
        obstacles=[
            {"shape": "rectangle", "lower": [0.1, 0.1], "upper": [0.2, 0.2]},
            {"shape": "disc", "center": [0.7, 0.7], "radius": 0.1, "kind": "absorbing"},
            {"shape": "polygon", "vertices": [[0.4, 0.1], [0.6, 0.1], [0.5, 0.3]]},
        ],
        outline={"vertices": [[0, 0], [1, 0], [1, 1], [0.1, 1]]},
    )
    r = _result(s)
    ax = Figure().subplots()
    assert draw_environment(ax, r) == 4
    assert len(ax.patches) == 4
    fig = plot_fields(r, [("A", 0.0)])
    assert len(fig.axes[0].patches) == 4
    assert draw_environment(Figure().subplots(), _result(box_scenario())) == 0


def test_3d_footprints_follow_the_slice():
    s = box_scenario(
        dim=3, obstacles=[{"shape": "prism", "vertices": [[0.2, 0.2], [0.4, 0.2], [0.3, 0.4]], "z": [0.0, 0.3]}]
    )
    r = _result(s)
    assert draw_environment(Figure().subplots(), r, z=0.1) == 1
    assert draw_environment(Figure().subplots(), r, z=0.8) == 0
    assert isinstance(r, xr.Dataset)
