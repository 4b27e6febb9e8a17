r"""The SPH smoothing kernel: the cubic spline of eq. (22) in 1, 2 and 3 D (docs/model.md section 4).

With ``R = r / h_k`` and ``h_k = kappa h / 2`` (so ``h_k = h`` for the paper's ``kappa = 2``)::

    w(r) = alpha_d * { 2/3 - R^2 + R^3/2      0 <= R < 1
                       (2 - R)^3 / 6          1 <= R < 2
                       0                      R >= 2 }
    alpha_1 = 1/h_k,  alpha_2 = 15/(7 pi h_k^2),  alpha_3 = 3/(2 pi h_k^3)

so the support is ``kappa h``. ``kappa != 2`` stretches the same spline (its breakpoints are
``kappa/2`` and ``kappa`` in units of ``h``, as eq. (22) of the paper writes them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adrswarm.macro.sph.compiled import SPLINE_NORM, spline_on_array

__all__ = ["CubicSpline"]


@dataclass(frozen=True)
class CubicSpline:
    """The kernel of smoothing length ``h`` [length] and support ``kappa h`` in ``dim`` D."""

    h: float
    dim: int
    kappa: float = 2.0

    def __post_init__(self):
        if self.dim not in (1, 2, 3):
            raise ValueError(f"dim must be 1, 2 or 3, got {self.dim}")
        if not self.h > 0 or not self.kappa > 0:
            raise ValueError(f"h and kappa must be > 0, got h={self.h}, kappa={self.kappa}")

    @property
    def hk(self) -> float:
        """Effective smoothing length ``kappa h / 2`` [length]."""
        return self.kappa * self.h / 2.0

    @property
    def radius(self) -> float:
        """Support radius ``kappa h`` [length]."""
        return self.kappa * self.h

    @property
    def alpha(self) -> float:
        """Prefactor ``alpha_d`` [1/length^d]."""
        return SPLINE_NORM[self.dim - 1] / self.hk**self.dim

    def w(self, r) -> np.ndarray:
        """w(r) for distances r >= 0 (any shape) [1/length^d]."""
        return self._on(r, False)

    def dw(self, r) -> np.ndarray:
        """dw/dr (any shape) [1/length^(d+1)]."""
        return self._on(r, True)

    def _on(self, r, derivative: bool) -> np.ndarray:
        # One implementation: the compiled scalar spline the solver sums with.
        r = np.asarray(r, dtype=np.float64)
        flat = np.ascontiguousarray(r.ravel())
        out = np.empty_like(flat)
        spline_on_array(flat, self.hk, self.alpha, derivative, out)
        return out.reshape(r.shape)
