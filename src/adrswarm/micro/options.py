"""Numerical options of the micro-continuous (agent-based) model."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["MicroOptions"]


class MicroOptions(BaseModel):
    """Options of ``simulate(..., model="micro")``.

    encounter : "policy" (sensing radius r_e, decision probability c_d dt; what a robot runs) or
        "shortcut" (the paper's simulation shortcut with truncation radius r_sim).
    r_sim : float [units of sigma], truncation radius of the shortcut's Gaussian.
    r_e : float or None [length], sensing radius of the policy; None means sigma.
    threads : int or None, numba threads; None uses all cores.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    encounter: Literal["policy", "shortcut"] = "shortcut"
    r_sim: float = Field(3.0, gt=0)
    r_e: float | None = Field(None, gt=0)
    threads: int | None = Field(None, ge=1)
