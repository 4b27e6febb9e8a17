import numpy as np

from adrswarm.geometry import Grid, in_disc, in_rectangle
from adrswarm.neighbors import CellList


def test_grid_centres_and_index_are_consistent():
    g = Grid((0.0, 0.0), (50.0, 18.0), (50, 18))
    c = g.centers()
    assert c.shape == (900, 2) and g.shape == (18, 50) and g.dims == ("y", "x")
    np.testing.assert_array_equal(g.cell_index(c), np.arange(900))
    assert g.cell_index(np.array([[50.0, 1.0], [-0.1, 1.0]])).tolist() == [-1, -1]
    assert g.cell_volume == 1.0


def test_half_open_membership():
    pts = np.array([[1.0, 7.0], [3.0, 7.0], [2.9, 9.99]])
    assert in_rectangle(pts, (1, 7), (3, 10)).tolist() == [True, False, True]
    assert in_disc(pts, (2, 8), 1.0).tolist() == [False, False, False]
    assert in_disc(np.array([[2.5, 8.0]]), (2, 8), 1.0).tolist() == [True]


def test_cell_list_matches_brute_force_in_1_2_3_d():
    rng = np.random.default_rng(0)
    for d in (1, 2, 3):
        pts = rng.uniform(0, 5, size=(400, d))
        cl = CellList(pts, 0.7)
        for q in rng.uniform(-0.5, 5.5, size=(20, d)):
            ref = np.flatnonzero(((pts - q) ** 2).sum(1) < 0.7**2)
            np.testing.assert_array_equal(cl.neighbours(q, 0.7), ref)


def test_cell_counts_match_the_membership_masks_without_building_centres():
    """count_in_rectangle / count_in_disc give exactly what in_rectangle / in_disc count on the
    cell centres, in 1-3 D, with region edges on cell centres and on cell faces."""
    rng = np.random.default_rng(3)
    for d in (1, 2, 3):
        for _ in range(40):
            cells = tuple(int(c) for c in rng.integers(1, 14, size=d))
            g = Grid((0.0,) * d, tuple(float(c) * 0.5 for c in cells), cells)
            centres = g.centers()
            # snapped to quarter cells so edges fall exactly on centres and faces
            lo = np.round(rng.uniform(-1, 4, size=d) * 4) / 4
            hi = lo + np.round(rng.uniform(0.25, 5, size=d) * 4) / 4
            assert g.count_in_rectangle(lo, hi) == np.count_nonzero(in_rectangle(centres, lo, hi))
            c = np.round(rng.uniform(-1, 7, size=d) * 4) / 4
            r = float(np.round(rng.uniform(0.1, 4) * 4) / 4)
            assert g.count_in_disc(c, r) == np.count_nonzero(in_disc(centres, c, r)), (cells, c, r)


def test_counting_a_huge_grid_allocates_no_field():
    g = Grid((0.0, 0.0), (1.0, 1.0), (100_000, 100_000))  # centres would take 160 GB
    assert g.count_in_rectangle((0.0, 0.0), (0.5, 0.25)) == 50_000 * 25_000
    # a disc of radius 0.5 holds about pi / 4 of the cells
    assert abs(g.count_in_disc((0.5, 0.5), 0.5) / 1e10 - np.pi / 4) < 1e-4


def test_counting_a_disc_on_a_grid_long_along_y_runs_along_y():
    """The bisection runs along the axis with the most cells, so a grid of 40 x 4e6 cells takes
    40 rows, not 4e6 (the front door validates such a grid before refusing its size)."""
    g = Grid((0.0, 0.0), (10.0, 10.0), (40, 4_000_000))
    hx, hy = 0.25, 10.0 / 4_000_000
    xs = 0.125 + hx * np.arange(40)
    half = np.sqrt(np.clip(1.0 - (xs - 5.0) ** 2, 0.0, None))
    expected = np.sum(2 * half / hy)  # each column's run, to within one cell at each end
    assert abs(g.count_in_disc((5.0, 5.0), 1.0) - expected) <= 2 * 40
