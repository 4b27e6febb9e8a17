r"""Explicit Runge-Kutta schemes for the semi-discrete SPH system (model.md section 4).

Each scheme is a Butcher tableau plus ``beta``, the length of its stability interval on the
negative real axis: for ``dy/dt = lambda y`` with real ``lambda < 0`` a step is stable when
``dt |lambda| <= beta``. The solver bounds the spectrum of the diffusion and reaction Jacobians
by Gershgorin discs, ``|lambda| <= 2 L``, ``L`` the largest per-particle loss rate, so the
stable step it enforces is ``dt <= beta / (2 L)``; for Euler this is ``dt L <= 1``, which also
keeps concentrations non-negative.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Tableau", "TABLEAUX"]


@dataclass(frozen=True)
class Tableau:
    """An explicit RK scheme: ``c`` [s], strictly lower ``a`` (rows of length i), ``b`` [s]."""

    name: str
    order: int
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    beta: float

    @property
    def stages(self) -> int:
        return len(self.b)


TABLEAUX = {
    "euler": Tableau("euler", 1, (0.0,), ((),), (1.0,), 2.0),
    # Heun's method: stability polynomial 1 + z + z^2/2, real interval [-2, 0].
    "rk2": Tableau("rk2", 2, (0.0, 1.0), ((), (1.0,)), (0.5, 0.5), 2.0),
    # Classical RK4: real stability interval [-2.7853, 0].
    "rk4": Tableau(
        "rk4",
        4,
        (0.0, 0.5, 0.5, 1.0),
        ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
        (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0),
        2.785,
    ),
}
