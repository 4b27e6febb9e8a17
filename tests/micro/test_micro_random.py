"""The counter-based generator and the ziggurat normal sampler."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from adrswarm._jit import jit
from adrswarm.micro.random import (
    ZIGGURAT_R,
    next_normal,
    next_uniform,
    step_key,
    stream_start,
    ziggurat_tables,
)


@jit(cache=False)
def _draws(n, key, step):
    """Per element: one uniform then two normals, as the robot kernel draws them."""
    u = np.empty(n)
    z = np.empty((n, 2))
    k = step_key(key, step)
    for i in range(n):
        st = stream_start(k, i)
        u[i], st = next_uniform(st)
        z[i, 0], st = next_normal(st)
        z[i, 1], st = next_normal(st)
    return u, z


def test_ziggurat_tables_close_at_zero():
    zx, zr = ziggurat_tables()
    assert zx[1] == ZIGGURAT_R and zx[256] == 0.0
    assert np.all(np.diff(zx[1:]) < 0)
    # every layer has the same area v: x_i (f(x_{i+1}) - f(x_i)) = v; the top layer ends near 0
    f = np.exp(-0.5 * zx**2)
    area = zx[1:255] * (f[2:256] - f[1:255])
    np.testing.assert_allclose(area, 4.92867323399e-3, rtol=1e-6)


def test_normals_are_standard_normal_and_uniforms_uniform():
    n = 400_000
    u, z = _draws(n, np.uint64(12345), 3)
    flat = z.ravel()
    m = len(flat)
    # moments: 5 standard errors (mean 1/sqrt(m), variance sqrt(2/m), 4th moment sqrt(96/m))
    assert abs(flat.mean()) < 5 / math.sqrt(m)
    assert abs(flat.var() - 1) < 5 * math.sqrt(2 / m)
    assert abs(np.mean(flat**4) - 3) < 5 * math.sqrt(96 / m)
    # tail beyond R (handled by the exponential-rejection branch): binomial 5 sigma
    p_tail = 2 * stats.norm.sf(ZIGGURAT_R)
    assert abs(np.mean(np.abs(flat) > ZIGGURAT_R) - p_tail) < 5 * math.sqrt(p_tail / m)
    # distribution tests at the 1e-4 level (seeded, so deterministic)
    assert stats.kstest(flat[:200_000], "norm").pvalue > 1e-4
    assert stats.kstest(u, "uniform").pvalue > 1e-4
    # the two normals of an element, and neighbouring elements, are uncorrelated (5 / sqrt(n))
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 5 / math.sqrt(n)
    assert abs(np.corrcoef(z[:-1, 0], z[1:, 0])[0, 1]) < 5 / math.sqrt(n)


def test_streams_depend_on_seed_step_and_element_only():
    u1, z1 = _draws(1000, np.uint64(7), 5)
    u2, z2 = _draws(10, np.uint64(7), 5)
    np.testing.assert_array_equal(u1[:10], u2)  # element i's numbers do not depend on n
    np.testing.assert_array_equal(z1[:10], z2)
    u3, _ = _draws(1000, np.uint64(7), 6)
    u4, _ = _draws(1000, np.uint64(8), 5)
    assert not np.any(u1 == u3) and not np.any(u1 == u4)
