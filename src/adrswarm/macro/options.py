"""Numerical options of the macro-continuous model (SPH, and the finite-volume backend)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from adrswarm.macro.fv_options import FiniteVolumeOptions

__all__ = ["MacroOptions"]


class MacroOptions(BaseModel):
    """Options of ``simulate(..., model="macro")``; the SPH defaults are the paper's (model.md 5.5).

    method : "paper" (SPH exactly as the paper: h, h0, kappa as given, Euler, the scenario's dt),
        "sph" (SPH with the settings below), "fv" (finite-volume backend, see ``fv``).
    h : float [length], smoothing length; h0 : lattice spacing dr = h / h0; kappa : support kappa h.
    integrator : time-stepping scheme; dt : float or None [time], None uses the scenario's dt.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["paper", "sph", "fv"] = "paper"
    h: float = Field(1.0, gt=0)
    h0: float = Field(2.0, gt=0)
    kappa: float = Field(2.0, gt=0)
    integrator: Literal["euler", "rk2", "rk4"] = "euler"
    dt: float | None = Field(None, gt=0)
    fv: FiniteVolumeOptions = FiniteVolumeOptions()
