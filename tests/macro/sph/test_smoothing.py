"""The cubic spline kernel (22): normalisation, first moment, compact support, derivative."""

import numpy as np
import pytest
from scipy.integrate import quad

from adrswarm.macro.sph import compiled as K
from adrswarm.macro.sph.smoothing import CubicSpline

SURFACE = {1: lambda r: 2.0, 2: lambda r: 2 * np.pi * r, 3: lambda r: 4 * np.pi * r**2}


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("h, kappa", [(1.0, 2.0), (0.37, 2.0), (1.0, 3.0)])
def test_kernel_integrates_to_one(dim, h, kappa):
    k = CubicSpline(h, dim, kappa)
    # Radial quadrature, split at the spline's breakpoint so quad meets smooth pieces only.
    total = sum(
        quad(lambda r: float(k.w(r)) * SURFACE[dim](r), a, b, epsabs=1e-13, epsrel=1e-13)[0]
        for a, b in ((0.0, k.hk), (k.hk, k.radius))
    )
    assert total == pytest.approx(1.0, abs=1e-10)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_first_moment_vanishes_and_grid_sum_is_one(dim):
    # Midpoint rule on a fine grid around an off-lattice centre: the sum of w is 1 and the first
    # moment is 0 to the rule's O(spacing^2) error (spacing h/40, 2-D; h/16, 3-D).
    k = CubicSpline(1.0, dim)
    n = {1: 400, 2: 160, 3: 64}[dim]
    edge = np.linspace(-2.0, 2.0, n + 1)
    mid = 0.5 * (edge[1:] + edge[:-1])
    grids = np.meshgrid(*([mid] * dim), indexing="ij")
    q = np.stack([g.ravel() for g in grids], axis=1)
    centre = np.full(dim, 0.013)
    w = k.w(np.linalg.norm(q - centre, axis=1))
    dv = (4.0 / n) ** dim
    assert w.sum() * dv == pytest.approx(1.0, abs=5e-3)
    moment = ((q - centre) * w[:, None]).sum(axis=0) * dv
    assert np.all(np.abs(moment) < 1e-3)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_compact_support_and_numba_agree(dim):
    k = CubicSpline(0.8, dim)
    r = np.linspace(0.0, 3.0 * k.h, 601)
    w = k.w(r)
    assert np.all(w[r >= k.radius] == 0.0)
    assert np.all(w[r < k.radius - 1e-9] > 0.0)
    numba_w = np.array([K.spline_w(x, k.hk, k.alpha) for x in r])
    numba_dw = np.array([K.spline_dw(x, k.hk, k.alpha) for x in r])
    np.testing.assert_allclose(numba_w, w, rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(numba_dw, k.dw(r), rtol=1e-14, atol=1e-300)
    inner = r[1:] > 0
    f = np.array([K.spline_f(x, k.hk, k.alpha) for x in r[1:]])
    np.testing.assert_allclose(f[inner], -k.dw(r[1:])[inner] / r[1:][inner], rtol=1e-12, atol=1e-300)
    assert np.all(f >= 0.0)


def test_derivative_matches_finite_difference():
    k = CubicSpline(1.0, 2)
    r = np.linspace(0.05, 1.95, 77)
    eps = 1e-6
    fd = (k.w(r + eps) - k.w(r - eps)) / (2 * eps)
    # Central difference error ~ eps^2 w''' (bounded by alpha * 3 / h^3).
    np.testing.assert_allclose(k.dw(r), fd, atol=1e-8)


def test_bad_kernel_arguments():
    with pytest.raises(ValueError, match="dim must be 1, 2 or 3"):
        CubicSpline(1.0, 4)
    with pytest.raises(ValueError, match="h and kappa must be > 0"):
        CubicSpline(-1.0, 2)
