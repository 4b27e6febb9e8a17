"""The walls as the compiled code reads them: plain arrays in a named tuple (no numba here, so
that the scenario, which builds them, never imports it)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["REFLECT", "ABSORB", "Walls", "no_walls"]

REFLECT, ABSORB = 1, 2  # wall kinds (0: free)


class Walls(NamedTuple):
    """The walls and their cell list (see the module docstring; every field is prefixed
    ``wall_`` so that a model's own tuple may carry them alongside its fields, as the micro
    model's Box does); ``wall_active`` False: no walls."""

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
    wall_active: bool


def no_walls() -> Walls:
    """The empty wall set (``active`` False): the step loop then skips the wall code."""
    return Walls(
        np.zeros((0, 4)),
        np.zeros(0),
        np.zeros((0, 3)),
        np.zeros(0, dtype=np.int8),
        np.zeros(2),
        1.0,
        np.ones(2, dtype=np.int64),
        np.zeros(2, dtype=np.int64),
        np.zeros(0, dtype=np.int32),
        np.zeros(1, np.uint8),
        0.0,
        False,
    )
