r"""Frames of the co-moving grids: where each motion's robot grid is at time t (docs/model.md 8).

A robot grid moves rigidly by ``X(t)`` [length, (x, y, z)]; in its frame the species of the motion
are carried only by the residual velocity ``u(xi, t) = v(xi + X(t), t) - X'(t)``:

* a field uniform in space (constant or varying in time): ``X(t) = int_0^t v``, exactly (a
  constant by ``v t``, a time-varying one by 4-point Gauss-Legendre quadrature between knots),
  and the residual is zero: advection is exact whatever the gusts;
* a field varying in space: ``X`` follows the path of the motion's initial centre of mass (RK4
  over each step, linear in between), so the residual is only the field's variation across the
  swarm;
* a motion with no initial mass, and every axis with a reflecting side: the frame stays put on
  that axis and the residual is the whole velocity.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Frame"]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


class Frame:
    """The rigid displacement of one robot grid.

    field : VelocityField of the motion; dim : spatial dimension; moving : bool [d], axes along
    which the frame may move; start : float64 [d] or None, the initial centre of mass [length]
    (None: no initial mass); dt : the solver's step [time]; t_end [time].
    """

    def __init__(self, field, dim: int, moving, start, dt: float, t_end: float):
        self.field, self.dim = field, dim
        self.moving = np.zeros(3, dtype=bool)
        self.moving[:dim] = moving
        self.uniform = field.is_uniform and not field.is_time_dependent
        self.uniform_in_space = field.is_uniform_in_space
        if not self.uniform_in_space and start is None:
            self.moving[:] = False
        self.kind = "fixed" if not self.moving.any() else ("uniform" if self.uniform_in_space else "path")
        self.dt, self.t_end = dt, t_end
        self._cache: dict[float, np.ndarray] = {}
        self._direct: bool | None = None  # evaluate the components directly (no tables read)
        self._knots: list[np.ndarray] = []
        if self.kind == "uniform" and self.uniform:
            self._v = np.zeros(3)
            self._v[:dim] = field.vector
        if self.kind == "path":
            self._build_path(np.asarray(start, dtype=np.float64))

    @property
    def exact(self) -> bool:
        """True when the residual velocity is zero on every axis (advection is the shift alone)."""
        return self.uniform_in_space and (self.moving[: self.dim].all() or self._still())

    def _still(self) -> bool:
        """A uniform field whose components along the fixed axes are identically zero."""
        fixed = [a for a in range(self.dim) if not self.moving[a]]
        return all(self.field.components[a].is_constant and self.field.components[a].constant == 0.0 for a in fixed)

    def _velocity(self, q: np.ndarray, t: float) -> np.ndarray:
        """v(q, t) [d] at one point q [1, d]: the components evaluated directly (what
        ``field(q, t)[0]`` gives, without its per-call search for tables), a field that reads
        tables through the field."""
        if self._direct is None:
            self._direct = not self.field.tables()
        if self._direct:
            return np.array([float(c(q, t)[0]) for c in self.field.components])
        return self.field(q, t)[0]

    def _uniform_v(self, t: float) -> np.ndarray:
        v = np.zeros(3)
        v[: self.dim] = self._velocity(np.zeros((1, self.dim)), t)
        return v

    def _build_path(self, start: np.ndarray) -> None:
        """Knots X(k dt): RK4 of the centre's path, 4 sub-steps per solver step."""
        n = max(1, math.ceil(self.t_end / self.dt - 1e-9)) + 1
        p = start.copy()
        knots = [np.zeros(3)]
        sub = 4
        h = self.dt / sub

        def v(q, t):
            return self._velocity(q[None, :], t)

        t = 0.0
        for _ in range(n):
            for _ in range(sub):
                k1 = v(p, t)
                k2 = v(p + 0.5 * h * k1, t + 0.5 * h)
                k3 = v(p + 0.5 * h * k2, t + 0.5 * h)
                k4 = v(p + h * k3, t + h)
                p = p + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
                t += h
            x = np.zeros(3)
            x[: self.dim] = p - start
            knots.append(x * self.moving)
        self._knots = knots

    def offset(self, t: float) -> np.ndarray:
        """X(t) [length, (x, y, z)], zero on the axes that do not move."""
        if self.kind == "fixed":
            return np.zeros(3)
        if self.kind == "uniform" and self.uniform:
            return self._v * t * self.moving
        cached = self._cache.get(t)
        if cached is not None:
            return cached
        if self.kind == "path":
            k = min(int(t / self.dt + 1e-9), len(self._knots) - 2)
            w = t / self.dt - k
            out = (1.0 - w) * self._knots[k] + w * self._knots[k + 1]
        else:  # uniform in space, varying in time: quadrature from the last knot
            k = int(t / self.dt + 1e-9)
            while len(self._knots) <= k:
                j = len(self._knots)
                prev = self._knots[-1] if self._knots else None
                if prev is None:
                    self._knots.append(np.zeros(3))
                    continue
                self._knots.append(prev + self._integral((j - 1) * self.dt, j * self.dt))
            out = self._knots[k] + self._integral(k * self.dt, t)
            out = out * self.moving
        self._cache[t] = out
        return out

    def _integral(self, a: float, b: float) -> np.ndarray:
        if b <= a:
            return np.zeros(3)
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        return half * sum(w * self._uniform_v(mid + half * x) for x, w in zip(_GL_X, _GL_W))

    def frame_velocity(self, t: float) -> np.ndarray:
        """X'(t) [length/time, (x, y, z)]: on a path, the slope of the segment holding t."""
        if self.kind == "fixed":
            return np.zeros(3)
        if self.kind == "path":
            k = min(int(t / self.dt + 1e-9), len(self._knots) - 2)
            return (self._knots[k + 1] - self._knots[k]) / self.dt
        return self._uniform_v(t) * self.moving

    def residual(self, xi: np.ndarray, t: float, axis: int) -> np.ndarray:
        """u_axis at frame points ``xi`` [n, d] at time t [length/time], shape [n]."""
        lab = xi + self.offset(t)[: self.dim]
        return self.field.components[axis](lab, t) - self.frame_velocity(t)[axis]

    def reach(self, times) -> tuple[np.ndarray, np.ndarray]:
        """min and max of X over ``times`` [length, (x, y, z)]."""
        xs = np.array([self.offset(float(t)) for t in times])
        return xs.min(axis=0), xs.max(axis=0)
