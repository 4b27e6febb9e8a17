r"""The micro model's counter-based generator in plain Python integers (docs/robots.md).

The same numbers as :mod:`adrswarm.micro.random` (splitmix64 streams keyed by seed, step and
element; a 256-layer ziggurat for normals), written without numba so that a robot's Python
runtime, or a test, can draw what its simulated twin drew. The C export carries the same code.
"""

from __future__ import annotations

import math

from adrswarm.micro.random import ZIGGURAT_R, ziggurat_tables

__all__ = ["MASK", "mix64", "step_key", "stream", "next_uniform", "next_normal"]

MASK = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
M1 = 0xBF58476D1CE4E5B9
M2 = 0x94D049BB133111EB
ELEMENT = 0xD1B54A32D192ED03
STEP = 0xD6E8FEB86659FD93
TWO_M53 = 2.0**-53
ZX, ZR = (tuple(float(v) for v in a) for a in ziggurat_tables())


def mix64(z: int) -> int:
    """splitmix64's finaliser (uint64 -> uint64)."""
    z = ((z ^ (z >> 30)) * M1) & MASK
    z = ((z ^ (z >> 27)) * M2) & MASK
    return z ^ (z >> 31)


def step_key(seed: int, step: int) -> int:
    """The key of one step from a seed (a non-negative integer below 2**64)."""
    return mix64(seed ^ mix64((step * STEP + GOLDEN) & MASK))


def stream(seed: int, step: int, robot: int) -> int:
    """Stream position of robot ``robot`` in step ``step`` under ``seed``: its first draw of the
    step is ``next_uniform(stream(...))``."""
    return mix64((step_key(seed, step) + robot * ELEMENT) & MASK)


def _next_u64(state: int) -> tuple[int, int]:
    state = (state + GOLDEN) & MASK
    return mix64(state), state


def next_uniform(state: int) -> tuple[float, int]:
    """``(u in [0, 1) with 53 random bits, new state)``."""
    bits, state = _next_u64(state)
    return float(bits >> 11) * TWO_M53, state


def _layer(state: int) -> tuple[int, float, int]:
    bits, state = _next_u64(state)
    return bits & 255, 2.0 * (float(bits >> 11) * TWO_M53) - 1.0, state


def next_normal(state: int) -> tuple[float, int]:
    """``(z ~ N(0, 1), new state)``: the ziggurat of :func:`adrswarm.micro.random.next_normal`."""
    i, u, state = _layer(state)
    while True:
        if abs(u) < ZR[i]:
            return u * ZX[i], state
        if i == 0:  # the tail beyond R: Marsaglia's exponential rejection
            while True:
                a, state = next_uniform(state)
                b, state = next_uniform(state)
                xt = -math.log(1.0 - a) / ZIGGURAT_R
                yt = -math.log(1.0 - b)
                if 2.0 * yt > xt * xt:
                    break
            return (ZIGGURAT_R + xt) if u > 0.0 else -(ZIGGURAT_R + xt), state
        x = u * ZX[i]
        f0 = math.exp(-0.5 * (ZX[i] * ZX[i] - x * x))
        f1 = math.exp(-0.5 * (ZX[i + 1] * ZX[i + 1] - x * x))
        c, state = next_uniform(state)
        if f1 + c * (f0 - f1) < 1.0:
            return x, state
        i, u, state = _layer(state)
