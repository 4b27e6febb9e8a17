"""The walls as the compiled code reads them: plain arrays in a named tuple (no numba here, so
that the scenario, which builds them, never imports it)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["REFLECT", "ABSORB", "Walls"]

REFLECT, ABSORB = 1, 2  # wall kinds (0: free)


class Walls(NamedTuple):
    """The walls and their cell list (see :mod:`adrswarm.environment.compiled`). A scenario
    without walls passes None instead, so that its compiled step has no wall code at all."""

    wall_seg: np.ndarray
    wall_inv2: np.ndarray
    wall_disc: np.ndarray
    wall_kind: np.ndarray
    wall_lower: np.ndarray
    wall_inv: float
    wall_shape: np.ndarray
    wall_starts: np.ndarray
    wall_items: np.ndarray
    wall_near: np.ndarray
    wall_eps: float
