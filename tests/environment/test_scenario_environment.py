"""Obstacles, outline and map in a Scenario: TOML round trip, refusals, initial mass on free cells."""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w

from adrswarm import ScenarioError
from adrswarm.environment.occupancy import write_pgm
from adrswarm.scenario import load_scenario
from box_scenarios import box_scenario

BARN = {"shape": "rectangle", "lower": [0.4, 0.4], "upper": [0.6, 0.6]}
POND = {"shape": "disc", "center": [0.2, 0.8], "radius": 0.1, "kind": "absorbing"}
ROCK = {"shape": "polygon", "vertices": [[0.7, 0.1], [0.9, 0.1], [0.8, 0.3]]}


def test_every_2d_obstacle_kind_round_trips_through_toml(tmp_path):
    s = box_scenario(obstacles=[BARN, POND, ROCK], outline={"vertices": [[0, 0], [1, 0], [1, 1], [0.05, 1]]})
    path = tmp_path / "s.toml"
    s.to_toml(path)
    again = load_scenario(path)
    assert again == s and again.hash == s.hash
    assert [o.shape for o in again.obstacles] == ["rectangle", "disc", "polygon"]
    assert again.obstacles[1].kind == "absorbing" and again.obstacles[0].kind == "reflecting"


def test_initial_mass_only_on_free_cells_and_counts_exact():
    s = box_scenario(obstacles=[BARN], population={"n_robots": 1000})
    x0 = s.initial_concentration()[0]
    # the barn covers cells 4, 5 in x and y of the 10 x 10 grid: 4 of 100 cells
    assert np.count_nonzero(x0 == 0) == 4 and x0[4:6, 4:6].max() == 0.0
    assert s.initial_counts().sum() == 1000 and s.initial_counts()[0, 4:6, 4:6].sum() == 0


def test_3d_box_and_prism():
    s = box_scenario(
        dim=3,
        obstacles=[
            {"shape": "rectangle", "lower": [0.0, 0.0, 0.0], "upper": [0.2, 0.2, 0.2]},
            {"shape": "prism", "vertices": [[0.5, 0.5], [0.9, 0.5], [0.7, 0.9]], "z": [0.0, 0.5]},
        ],
    )
    blocked = s.environment.blocked(np.array([[0.1, 0.1, 0.1], [0.7, 0.6, 0.25], [0.7, 0.6, 0.75]]))
    assert blocked.tolist() == [True, True, False]


@pytest.mark.parametrize(
    "extra, message",
    [
        (
            {"obstacles": [{"shape": "polygon", "vertices": [[0, 0], [1, 1], [1, 0], [0, 1]]}]},
            "obstacles[0].vertices is self-intersecting",
        ),
        ({"obstacles": [{"shape": "polygon", "vertices": [[0, 0], [0.5, 0], [1, 0]]}]}, "degenerate"),
        (
            {"obstacles": [{"shape": "rectangle", "lower": [0.5, 0.5], "upper": [0.4, 0.9]}]},
            "obstacles[0].lower must be < upper",
        ),
        ({"obstacles": [{"shape": "prism", "vertices": [[0, 0], [1, 0], [0, 1]], "z": [0, 1]}]}, "a prism is 3-D"),
        (
            {"obstacles": [{"shape": "rectangle", "lower": [-1, -1], "upper": [2, 2]}]},
            "the field has no free output cell",
        ),
        (
            {
                "obstacles": [BARN],
                "initial": [
                    {
                        "species": "A",
                        "count": 10,
                        "region": {"shape": "rectangle", "lower": [0.42, 0.42], "upper": [0.58, 0.58]},
                    }
                ],
            },
            "initial[0].region lies entirely inside obstacles",
        ),
        ({"outline": {"vertices": [[0, 0], [2, 0], [0, 1]]}}, "outline reaches outside the domain"),
        (
            {"obstacles": [BARN], "domain": {"lower": [0, 0], "upper": [1, 1], "boundary": "periodic"}},
            "periodic sides cannot be combined",
        ),
        (
            {"obstacles": [{"shape": "disc", "center": [0.5, 0.5], "radius": 0.1, "kind": "sticky"}]},
            "obstacles[0].kind must be one of 'reflecting' or 'absorbing'",
        ),
        ({"map": {"file": "/nonexistent/arena.yaml"}}, "no map YAML"),
    ],
)
def test_refused_before_work_in_one_line(extra, message):
    with pytest.raises(ScenarioError) as info:
        box_scenario(**extra)
    assert any(message in line for line in info.value.problems), info.value.problems


def test_map_as_the_domain(tmp_path):
    # a 10 x 10 pixel arena of 0.1 per pixel: a wall row at y in [0.5, 0.6) with a gap at x < 0.2
    pix = np.full((10, 10), 254, dtype=np.uint8)
    pix[4, 2:] = 0  # image row 4 from the top is map row 5: y in [0.5, 0.6)
    write_pgm(tmp_path / "arena.pgm", pix)
    (tmp_path / "arena.yaml").write_text(
        "image: arena.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    data = box_scenario().to_dict() | {"map": {"file": "arena.yaml"}}
    (tmp_path / "s.toml").write_text(tomli_w.dumps(data))
    loaded = load_scenario(tmp_path / "s.toml")  # the map file is found next to the scenario
    free = loaded.free_cells.reshape(10, 10)
    assert not free[5, 2:].any() and free[5, :2].all() and free[:5].all()
