"""Lattices, number density and the harmonic-mean SPH Laplacian (eqs. (12), (15)-(17))."""

import numpy as np
import pytest

from adrswarm.macro.sph.particles import Geometry, lattice, lattice_shape
from adrswarm.macro.sph.smoothing import CubicSpline


def test_lattice_reproduces_the_paper_counts():
    b = lattice((-11.0, 0.0), (15.0, 17.0), 0.5)
    f = lattice((0.0, 0.0), (50.0, 18.0), 0.5)
    assert len(b) == 53 * 35 and len(f) == 101 * 37
    assert list(lattice_shape((-11.0, 0.0), (15.0, 17.0), 0.5)) == [53, 35]
    assert b[0].tolist() == [-11.0, 0.0] and b[-1].tolist() == [15.0, 17.0]
    assert b[1].tolist() == [-10.5, 0.0]  # x runs fastest


def _setup(dim, h0=2.0, L=None):
    h = 1.0
    L = {1: 6.0, 2: 6.0, 3: 5.0}[dim] if L is None else L
    kernel = CubicSpline(h, dim)
    pts = lattice(np.full(dim, -L), np.full(dim, L), h / h0)
    # Interior: the particle and all its neighbours see a full support (2 radii from the edge).
    interior = np.all(np.abs(pts) < L - 2 * kernel.radius - 1e-9, axis=1)
    return kernel, pts, Geometry.build(pts, kernel), interior


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_laplacian_of_square_is_2d_in_the_interior(dim):
    kernel, pts, geo, interior = _setup(dim)
    lap = geo.laplacian((pts**2).sum(axis=1))[:, 0]
    # Exact value of the discrete operator, computed independently with numpy from eq. (17) at an
    # interior particle of a uniform lattice: (2 / n) sum_j F(r_j) |r_j|^2.
    i = int(np.flatnonzero(interior)[len(np.flatnonzero(interior)) // 2])
    r = np.linalg.norm(pts - pts[i], axis=1)
    n_i = kernel.w(r).sum()
    nz = r > 0
    expected = (2.0 / n_i) * np.sum(-kernel.dw(r[nz]) / r[nz] * r[nz] ** 2)
    assert lap[i] == pytest.approx(expected, rel=1e-12)
    # The lattice sum approximates the integral 2d. In 1-D it is exact (the spline is a cubic
    # B-spline with knots h, sampled at h/2); in 2-3 D the quadrature error is 8.6e-4 and 1.3e-4
    # (measured), so 2e-3 bounds it.
    np.testing.assert_allclose(lap[interior], 2 * dim, rtol=1e-12 if dim == 1 else 2e-3)
    assert np.ptp(lap[interior]) < 1e-9 * 2 * dim  # the same at every interior particle


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_laplacian_of_linear_field_vanishes_and_of_constant_everywhere(dim):
    _, pts, geo, interior = _setup(dim)
    lin = pts @ (np.arange(dim) + 1.5)
    assert np.abs(geo.laplacian(lin)[interior]).max() < 1e-11
    assert np.abs(geo.laplacian(np.full(len(pts), 3.0))).max() == 0.0


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_number_density_and_symmetry(dim):
    _, pts, geo, interior = _setup(dim)
    dr = 0.5
    # 1-D: the spline with knots h sampled at h/2 is an exact partition of unity; in 2-3 D the
    # radial spline is not a tensor product and the lattice sum is off by < 2e-4 (measured 4e-5, 8e-5).
    tol = 1e-12 if dim == 1 else 2e-4
    np.testing.assert_allclose(geo.n[interior] * dr**dim, 1.0, atol=tol)
    # The harmonic-mean coefficients are symmetric (c_ij = c_ji), so sum_i (L x)_i = 0.
    rng = np.random.default_rng(7)
    x = rng.random(len(pts))
    assert abs(geo.laplacian(x).sum()) < 1e-10 * np.abs(geo.laplacian(x)).sum()


def test_laplacian_coefficients_positive_and_bounded():
    _, _, geo, _ = _setup(2)
    assert np.all(geo.coef >= 0.0)
    rows = np.add.reduceat(geo.coef, geo.ptr[:-1])
    assert geo.row_max == pytest.approx(rows.max())
