"""Numerical options of the well-mixed model (``simulate(..., model="wellmixed")``)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from adrswarm.options.types import Real

__all__ = ["WellMixedOptions"]


class WellMixedOptions(BaseModel):
    """scipy ``solve_ivp`` settings for the spatially uniform model."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["LSODA", "RK45", "DOP853", "Radau", "BDF"] = "LSODA"
    rtol: Real = Field(1e-8, gt=0, lt=1)
    atol: Real = Field(1e-12, gt=0)
