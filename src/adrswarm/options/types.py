"""Number types shared by every schema: finite floats and whole numbers that refuse booleans.

pydantic's ``float`` accepts ``inf`` and ``nan`` (and ``Field(ge=0)`` lets ``inf`` through), and
both ``float`` and ``int`` accept ``True`` as 1 and the text ``"10000"`` as 10000; a swarm
parameter is never any of these. Every number a user states goes through :data:`Real` or
:data:`Whole`, so ``t_end = inf``, ``v = nan``, ``n_robots = true`` or ``n_robots = "10000"``
are refused where they are declared, with the field's location. (A field that takes a number
or an expression, such as a velocity or a rate, reads text as an expression.)
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BeforeValidator, Field

__all__ = ["Real", "Whole", "MAX_COUNT"]

#: Largest element count (robots, objects) a scenario may state: float64 totals of counts stay
#: exact below 2**53, and no machine holds 1e15 robots (the resource estimate refuses far fewer).
MAX_COUNT = 10**15


def _reads_as_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _plain(kind: str):
    def check(value):
        if isinstance(value, (bool, np.bool_)):
            raise ValueError(f"must be a number, not a boolean ({value!r})")
        if isinstance(value, str) and _reads_as_number(value):
            raise ValueError(f"must be {kind}, not text ({value!r}; write it without quotes)")
        return value  # other text fails the type itself: "must be a number, got 'abc'"

    return check


#: A finite float (inf and nan refused), not a boolean or text.
Real = Annotated[float, BeforeValidator(_plain("a number")), Field(allow_inf_nan=False)]

#: An integer (a float with a fractional part is refused, not truncated), not a boolean or text.
Whole = Annotated[int, BeforeValidator(_plain("a whole number"))]
