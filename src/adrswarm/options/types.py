"""Number types shared by every schema: finite floats and whole numbers that refuse booleans.

pydantic's ``float`` accepts ``inf`` and ``nan`` (and ``Field(ge=0)`` lets ``inf`` through), and
both ``float`` and ``int`` accept ``True`` as 1; a swarm parameter is never either. Every number
a user states goes through :data:`Real` or :data:`Whole`, so ``t_end = inf``, ``v = nan`` or
``n_robots = true`` are refused where they are declared, with the field's location.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BeforeValidator, Field

__all__ = ["Real", "Whole", "MAX_COUNT"]

#: Largest element count (robots, objects) a scenario may state: float64 totals of counts stay
#: exact below 2**53, and no machine holds 1e15 robots (the resource estimate refuses far fewer).
MAX_COUNT = 10**15


def _no_bool(value):
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"must be a number, not a boolean ({value!r})")
    return value


#: A finite float (inf and nan refused), not a boolean.
Real = Annotated[float, BeforeValidator(_no_bool), Field(allow_inf_nan=False)]

#: An integer (a float with a fractional part is refused, not truncated), not a boolean.
Whole = Annotated[int, BeforeValidator(_no_bool)]
