r"""Counter-based random numbers for the micro model: results independent of the thread count.

Every draw is a pure function of ``(seed, step, element, n)``: element ``i`` in step ``t`` reads
the stream that starts at ``stream_start(step_key(seed, t), i)`` and takes its ``n``-th value by a
splitmix64 increment-and-mix (Steele, Lea & Flood, OOPSLA 2014). No generator state is shared
between elements, so any partition of the elements over threads gives the same numbers.

Normals come from a 256-layer ziggurat (Marsaglia & Tsang, J. Stat. Softw. 5(8), 2000; the
acceptance form of Doornik's ZIGNOR, 2005): one 64-bit word gives the layer (bits 0-7) and a
signed 53-bit uniform (bits 11-63); about 99 % of draws return after one multiply and compare.

Kernel contract: every function takes and returns the stream position ``state`` (uint64), so the
caller threads it through its draws in a fixed order.
"""

from __future__ import annotations

import math

import numpy as np

from adrswarm._jit import jit

__all__ = [
    "ZIGGURAT_R",
    "ziggurat_tables",
    "mix64",
    "step_key",
    "stream_start",
    "next_u64",
    "next_uniform",
    "next_normal",
    "seed_key",
]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_ELEMENT = np.uint64(0xD1B54A32D192ED03)
_STEP = np.uint64(0xD6E8FEB86659FD93)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_LAYER = np.uint64(255)
_TWO_M53 = 2.0**-53

#: Start of the ziggurat's tail (256 layers) and the area of each layer.
ZIGGURAT_R = 3.6541528853610088
_ZIGGURAT_V = 4.92867323399e-3


def ziggurat_tables() -> tuple[np.ndarray, np.ndarray]:
    """Layer edges ``x`` float64 [257] (``x[1] = R``, ``x[256] = 0``) and ratios
    ``x[i+1] / x[i]`` float64 [256] of the 256-layer normal ziggurat."""
    n, r, v = 256, ZIGGURAT_R, _ZIGGURAT_V
    x = np.zeros(n + 1)
    f = math.exp(-0.5 * r * r)
    x[0] = v / f
    x[1] = r
    for i in range(2, n):
        x[i] = math.sqrt(-2.0 * math.log(v / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    x[n] = 0.0
    return x, x[1:] / x[:-1]


#: The tables the samplers read. Module globals, not arguments: numba compiles them in as
#: constants, and array arguments to the (rarely called) rejection path would cost reference
#: counting on every draw in kernels outside numba's parallel pipeline (measured: 25 ns a draw).
_ZX, _ZR = ziggurat_tables()


def seed_key(seed: int) -> np.uint64:
    """The 64-bit key of a non-negative integer seed."""
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed must be an integer in [0, 2**64), got {seed}")
    return np.uint64(int(seed))


@jit(inline=True)
def mix64(z):
    """splitmix64's finaliser: a bijective 64-bit mix (uint64 -> uint64)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit(inline=True)
def step_key(key, step):
    """Key of one step (or of a phase, with a distinct ``step`` code) from the seed's key."""
    return mix64(key ^ mix64(np.uint64(step) * _STEP + _GOLDEN))


@jit(inline=True)
def stream_start(key, element):
    """Initial stream position of one element under a step key."""
    return mix64(key + np.uint64(element) * _ELEMENT)


@jit(inline=True)
def next_u64(state):
    """``(64 random bits, new state)``."""
    state = state + _GOLDEN
    return mix64(state), state


@jit(inline=True)
def next_uniform(state):
    """``(u ~ U[0, 1) with 53 random bits, new state)``."""
    bits, state = next_u64(state)
    return float(bits >> _S11) * _TWO_M53, state


@jit(inline=True)
def next_normal(state):
    """``(z ~ N(0, 1), new state)`` by the ziggurat of :func:`ziggurat_tables`.

    Only the common case (a point inside its layer's rectangle) is inlined into callers; the
    rest is a call, which keeps kernels with several draws quick to compile.
    """
    i, u, state = _layer_draw(state)
    if abs(u) < _ZR[i]:
        return u * _ZX[i], state
    return _normal_rejected(i, u, state)


@jit(inline=True)
def _layer_draw(state):
    """``(layer i, u ~ U(-1, 1) with 53 bits, new state)`` from one 64-bit word."""
    bits, state = next_u64(state)
    return int(bits & _LAYER), 2.0 * (float(bits >> _S11) * _TWO_M53) - 1.0, state


@jit
def _normal_rejected(i, u, state):
    """The ziggurat from a draw ``(i, u)`` outside its rectangle: the tail or the wedge test,
    and new draws until one is accepted."""
    while True:
        if i == 0:
            # Base layer beyond R: Marsaglia's exponential-rejection tail.
            while True:
                a, state = next_uniform(state)
                b, state = next_uniform(state)
                xt = -math.log(1.0 - a) / ZIGGURAT_R
                yt = -math.log(1.0 - b)
                if 2.0 * yt > xt * xt:
                    break
            return (ZIGGURAT_R + xt) if u > 0.0 else -(ZIGGURAT_R + xt), state
        x = u * _ZX[i]
        f0 = math.exp(-0.5 * (_ZX[i] * _ZX[i] - x * x))
        f1 = math.exp(-0.5 * (_ZX[i + 1] * _ZX[i + 1] - x * x))
        c, state = next_uniform(state)
        if f1 + c * (f0 - f1) < 1.0:
            return x, state
        i, u, state = _layer_draw(state)
        if abs(u) < _ZR[i]:
            return u * _ZX[i], state
