"""Numerical options of the macro-continuous (SPH) model."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["MacroOptions"]


class MacroOptions(BaseModel):
    """Options of ``simulate(..., model="macro")``; defaults are the paper's (model.md 5.5).

    h : float [length], smoothing length; h0 : lattice spacing dr = h / h0; kappa : support kappa h.
    integrator : time-stepping scheme; dt : float or None [time], None uses the scenario's dt.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    h: float = Field(1.0, gt=0)
    h0: float = Field(2.0, gt=0)
    kappa: float = Field(2.0, gt=0)
    integrator: Literal["euler", "rk2", "rk4"] = "euler"
    dt: float | None = Field(None, gt=0)
