"""Robot tracks (option ``track``): the tracked robots are the run's own robots, so tracking every
robot rebuilds the binned counts exactly; robots gone through an open side are NaN / "none" from
then on; tracks do not depend on the threads and survive checkpoint and resume."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import adrswarm
from adrswarm.micro.tracks import NONE_CODE
from adrswarm.options.micro import MAX_TRACK
from adrswarm.scenario import ScenarioError
from adrswarm.scenarios import pollination
from cf_conventions import cf_problems

SEED = 3


def short_field(n_robots=300, t_end=3.0):
    """Robots meet two rows of flowers, then leave the 20 ft field through its open right side
    (flowers per plant in proportion to the robots: the reaction probability per step stays < 1)."""
    flowers = max(1, n_robots // 12)
    return pollination(
        "par1",
        n_robots=n_robots,
        flowers_per_plant=flowers,
        t_end=t_end,
        field_size=(20.0, 18.0),
        hive=((4.0, 7.0), (6.0, 10.0)),
        row_x=(7.0, 15.0),
        row_cultivars=(1, 2),
    )


def n_robots(sc) -> int:
    counts = sc.initial_counts().reshape(len(sc.species), -1)
    return int(counts[[s.mobile for s in sc.species]].sum())


@pytest.fixture(scope="module")
def every_robot():
    sc = short_field()
    n = n_robots(sc)
    return sc, adrswarm.simulate(sc, model="micro", seed=SEED, track=n)


def cell_of(points: np.ndarray, grid) -> np.ndarray:
    """Flat output cell (x fastest) of points [k, d], as the micro model bins them."""
    flat = np.zeros(len(points), dtype=np.int64)
    stride = 1
    for a in range(points.shape[1]):
        c = np.floor((points[:, a] - grid.lower[a]) / grid.spacing[a]).astype(np.int64)
        flat += np.clip(c, 0, grid.cells[a] - 1) * stride
        stride *= grid.cells[a]
    return flat


def test_tracking_every_robot_rebuilds_the_binned_counts(every_robot):
    sc, r = every_robot
    grid = sc.grid
    assert r.sizes["robot"] == n_robots(sc) and np.array_equal(r["robot"].values, np.arange(n_robots(sc)))
    pos, code = r["positions"].values, r["robot_species"].values
    per_cell = np.rint(
        r["concentration"].values.reshape(r.sizes["time"], r.sizes["species"], -1) * grid.cell_volume / sc.mass
    ).astype(np.int64)
    mobile = [i for i, s in enumerate(sc.species) if s.mobile]
    for t in range(r.sizes["time"]):
        for s in mobile:
            hist = np.bincount(cell_of(pos[t][code[t] == s], grid), minlength=grid.n_cells)
            np.testing.assert_array_equal(hist, per_cell[t, s], err_msg=f"time {t}, species {sc.species_names[s]}")
    # the run did exchange pollen and did lose robots through the open side
    assert (code > 0).any()
    gone = (code == NONE_CODE).sum(axis=1)
    np.testing.assert_array_equal(gone, r["count_left"].values[:, mobile].sum(axis=1))
    assert gone[0] == 0 and gone[-1] > n_robots(sc) // 2


def test_a_robot_that_left_is_nan_and_none_from_then_on(every_robot):
    sc, r = every_robot
    pos, code = r["positions"].values, r["robot_species"].values
    nan = np.isnan(pos).any(axis=2)
    np.testing.assert_array_equal(nan, np.isnan(pos).all(axis=2))
    np.testing.assert_array_equal(nan, code == NONE_CODE)
    assert np.all(nan[1:] >= nan[:-1]), "a robot came back after leaving"
    # the last position seen before leaving is within one output interval's flight of the right side
    first = np.argmax(nan, axis=0)
    left = np.flatnonzero(nan[-1])
    last_x = pos[first[left] - 1, left, 0]
    dt_out = float(r["time"][1] - r["time"][0])
    reach = 8.2 * dt_out + 6 * np.sqrt(2 * 0.01681 * dt_out)
    assert np.all(last_x > sc.domain.upper[0] - reach)


def test_species_codes_are_cf_flags_naming_the_species(every_robot):
    sc, r = every_robot
    attrs = r["robot_species"].attrs
    meanings = attrs["flag_meanings"].split()
    assert meanings[0] == "none" and list(attrs["flag_values"])[0] == NONE_CODE
    for value, name in zip(attrs["flag_values"][1:], meanings[1:]):
        assert r["species"].values[value] == name
    assert set(np.unique(r["robot_species"].values)) <= set(attrs["flag_values"])
    assert r["positions"].attrs["units"] == "ft"
    assert list(r["axis"].values) == ["x", "y"]
    assert cf_problems(r) == []


def test_tracks_are_saved_and_loaded(every_robot, tmp_path):
    _, r = every_robot
    back = adrswarm.load_result(adrswarm.save_result(r, tmp_path / "t.nc"))
    np.testing.assert_array_equal(back["positions"].values, r["positions"].values)
    np.testing.assert_array_equal(back["robot_species"].values, r["robot_species"].values)
    np.testing.assert_array_equal(back["robot"].values, r["robot"].values)
    assert back["robot_species"].attrs["flag_meanings"] == r["robot_species"].attrs["flag_meanings"]
    assert cf_problems(back) == []


def test_the_seed_chooses_the_robots_and_tracking_changes_nothing_else():
    sc = short_field(t_end=0.4)
    plain = adrswarm.simulate(sc, model="micro", seed=SEED)
    assert "positions" not in plain and "robot" not in plain.coords
    a = adrswarm.simulate(sc, model="micro", seed=SEED, track=20)
    b = adrswarm.simulate(sc, model="micro", seed=SEED + 1, track=20)
    np.testing.assert_array_equal(a["count"].values, plain["count"].values)
    assert a.sizes["robot"] == 20 and len(set(a["robot"].values)) == 20
    assert not np.array_equal(a["robot"].values, b["robot"].values)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_tracks_identical_on_1_and_2_threads():
    # 25 000 robots run the parallel path
    sc = short_field(n_robots=25_000, t_end=0.3)
    one = adrswarm.simulate(sc, model="micro", seed=SEED, threads=1, track=500)
    two = adrswarm.simulate(sc, model="micro", seed=SEED, threads=2, chunk=1000, track=500)
    assert np.any(one["robot_species"].values[-1] > 0)  # some tracked robots picked up pollen
    for var in ("positions", "robot_species", "robot"):
        np.testing.assert_array_equal(one[var].values, two[var].values)


def test_resume_carries_the_tracks(tmp_path):
    sc = short_field(t_end=0.6)
    plain = adrswarm.simulate(sc, model="micro", seed=SEED, track=40)
    path = tmp_path / "run.ckpt.npz"
    # checkpoints every 130 steps: the last one, at step 260 of 300, stays on disk
    adrswarm.simulate(sc, model="micro", seed=SEED, track=40, checkpoint=path, checkpoint_every=130)
    again = adrswarm.simulate(sc, model="micro", seed=SEED, track=40, checkpoint=path, resume=True)
    for var in ("positions", "robot_species", "robot", "count"):
        np.testing.assert_array_equal(again[var].values, plain[var].values)
    with pytest.raises(ValueError, match="cannot be resumed: it was made with another"):
        adrswarm.simulate(sc, model="micro", seed=SEED, track=41, checkpoint=path, resume=True)


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (-1, "track"),
        (MAX_TRACK + 1, "track"),
        (1.5, "track"),
        (True, "track"),
    ],
)
def test_bad_track_values_are_refused_naming_the_option(value, expected):
    with pytest.raises(ScenarioError, match=expected):
        adrswarm.simulate(short_field(), model="micro", seed=1, track=value)


def test_more_tracks_than_robots_are_refused_with_the_range():
    sc = short_field()
    n = n_robots(sc)
    with pytest.raises(ScenarioError, match=rf"option track must be in \[0, {n}\].*got {n + 1}"):
        adrswarm.simulate(sc, model="micro", seed=1, track=n + 1)
    from adrswarm.simulate import check

    assert check(sc, "micro", track=n + 1)


@pytest.mark.parametrize("model", ["macro", "wellmixed"])
def test_other_models_refuse_track(model):
    with pytest.raises(ScenarioError, match="track"):
        adrswarm.simulate(short_field(), model=model, track=5)


def test_run_command_tracks(tmp_path):
    from click.testing import CliRunner

    from adrswarm.cli import main

    out = tmp_path / "t.nc"
    args = [
        "run",
        "pollination",
        "--model",
        "micro",
        "-p",
        "n_robots=300",
        "-p",
        "flowers_per_plant=25",
        "-p",
        "t_end=0.2",
        "--seed",
        "4",
        "--track",
        "7",
        "-o",
        str(out),
    ]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    r = adrswarm.load_result(out)
    assert r["positions"].shape == (r.sizes["time"], 7, 2) and cf_problems(r) == []
    bad = CliRunner().invoke(main, args[:-4] + ["--track", "301", "-o", str(tmp_path / "u.nc")])
    assert bad.exit_code == 1 and "option track must be in [0, 300]" in bad.output
