"""The wall kinds every model and kernel reads, in a module without numba (so that a scenario,
which knows its obstacles' kinds, is read without importing the compiled code)."""

from __future__ import annotations

__all__ = ["REFLECT", "ABSORB"]

#: a wall that mirrors a robot back; one that stops (absorbs) it
REFLECT, ABSORB = 1, 2
