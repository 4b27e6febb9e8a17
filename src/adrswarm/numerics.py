r"""Numerics shared by every model: boundary codes, Runge-Kutta tableaux, step counting,
stable-step loss rates and ball volumes (fields are sampled by :mod:`adrswarm.probe`).

Kept in one place so that micro, SPH, finite volume and policy code cannot drift apart: one set
of boundary codes, one stability constant per integrator, one rule for how many steps cover an
interval.

Runge-Kutta schemes are Butcher tableaux plus ``beta``, the length of the stability interval on
the negative real axis: for ``dy/dt = lambda y`` with real ``lambda < 0`` a step is stable when
``dt |lambda| <= beta``. The SPH solver bounds the spectrum of the diffusion and reaction
Jacobians by Gershgorin discs, ``|lambda| <= 2 L`` with ``L`` the largest loss rate, so its
stable step is ``dt <= beta / (2 L)``; for Euler this is ``dt L <= 1``, which also keeps
concentrations non-negative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

__all__ = [
    "Boundary",
    "OPEN",
    "REFLECTING",
    "PERIODIC",
    "boundary_codes",
    "Tableau",
    "TABLEAUX",
    "steps_to_cover",
    "whole_steps",
    "loss_rates",
    "ball_volume",
    "min_sensing_radius",
]


class Boundary(IntEnum):
    """What happens to an element at one side of the domain; the codes every kernel uses."""

    OPEN = 0  # elements leave (free space beyond)
    REFLECTING = 1  # elements are mirrored back; no flux through the wall
    PERIODIC = 2  # the opposite side is the same place

    @classmethod
    def of(cls, kind: str) -> Boundary:
        """The member for a scenario's boundary name ("open", "reflecting", "periodic")."""
        return cls[kind.upper()]


# Plain ints for numba kernels (frozen into the compiled code as constants).
OPEN, REFLECTING, PERIODIC = int(Boundary.OPEN), int(Boundary.REFLECTING), int(Boundary.PERIODIC)


def boundary_codes(kinds, pad_to: int | None = None) -> np.ndarray:
    """int64 [n] codes of boundary names, padded with OPEN up to ``pad_to`` entries."""
    codes = [int(Boundary.of(k)) for k in kinds]
    if pad_to is not None:
        codes += [OPEN] * (pad_to - len(codes))
    return np.array(codes, dtype=np.int64)


@dataclass(frozen=True)
class Tableau:
    """An explicit RK scheme: ``c`` [s], strictly lower ``a`` (rows of length i), ``b`` [s], and
    ``beta``, its real stability interval ``[-beta, 0]``."""

    name: str
    order: int
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    beta: float

    @property
    def stages(self) -> int:
        return len(self.b)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(c, b)`` as float64 arrays, for kernels that loop over the stages."""
        return np.array(self.c, dtype=np.float64), np.array(self.b, dtype=np.float64)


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


def steps_to_cover(span: float, dt: float) -> int:
    """Number of equal steps, each at most ``dt`` (to 1e-6 relative), that land exactly on the
    end of an interval of length ``span`` [time]; 0 for an empty interval."""
    if span <= 1e-12 * max(1.0, abs(span)):
        return 0
    n = span / dt
    return int(round(n)) if abs(n - round(n)) < 1e-6 else int(math.ceil(n))


def whole_steps(span: float, dt: float) -> int:
    """Number of whole steps of ``dt`` that fit in ``span`` [time] (a step ending within 1e-9 dt
    of the end counts)."""
    return int(math.floor(span / dt + 1e-9))


def loss_rates(network, x_max: np.ndarray) -> np.ndarray:
    r"""Per species, the largest rate at which its reactions consume it [1/time], float64 [n_s].

    ``L_s = sum_r nu_rs k_r x_partner``: for each reaction r that consumes ``nu_rs > 0`` of species
    s, the rate constant times the largest concentration of the other reactant (1 for a
    unimolecular one). It is the diagonal of the reaction Jacobian at its worst, so an explicit
    step is stable and positive while ``L dt`` stays inside the integrator's interval. A reaction
    ``A + A -> B`` consumes two A at the rate ``k x_A^2``: ``d(dx_A/dt)/dx_A = -4 k x_A``, and the
    two reactant slots each add ``2 k x_A``.

    network : CompiledNetwork; x_max : float [n_s], largest concentration of each species.
    """
    loss = np.zeros(network.n_species)
    for r in range(network.n_reactions):
        a, b = network.reactants[r]
        for me, other in ((a, b), (b, a)):
            if me < 0:
                continue
            consumed = -network.stoich[r, me]
            if consumed <= 0:
                continue
            partner = 1.0 if other < 0 else x_max[other]
            loss[me] += consumed * network.k[r] * partner
    return loss


def ball_volume(r: float, d: int) -> float:
    """Volume of the d-ball of radius r [length^d]: 2 r, pi r^2, 4/3 pi r^3."""
    return math.pi ** (d / 2) / math.gamma(d / 2 + 1) * r**d


def min_sensing_radius(k: float, m: float, dt: float, d: int) -> float:
    """The smallest sensing radius r_e [length] with ``c_d dt = k m dt / V_e(r_e) <= 1``
    (docs/model.md 2.4, eq. (6)): where a robot's decision probability stays a probability."""
    return (k * m * dt / ball_volume(1.0, d)) ** (1 / d)
