"""Numerical options of each model, as validated data.

Each model owns its option schema; this module only gathers them so that a Scenario can carry
``[options.micro]``, ``[options.macro]`` and ``[options.wellmixed]`` tables and reject unknown keys
before any work starts.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from adrswarm.macro.options import MacroOptions
from adrswarm.micro.options import MicroOptions

__all__ = ["WellMixedOptions", "MicroOptions", "MacroOptions", "ModelOptions", "MODEL_NAMES"]

MODEL_NAMES = ("micro", "macro", "wellmixed")


class WellMixedOptions(BaseModel):
    """scipy ``solve_ivp`` settings for the spatially uniform model."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["LSODA", "RK45", "DOP853", "Radau", "BDF"] = "LSODA"
    rtol: float = Field(1e-8, gt=0, lt=1)
    atol: float = Field(1e-12, gt=0)


class ModelOptions(BaseModel):
    """Per-model numerical options stored with a scenario."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    micro: MicroOptions = MicroOptions()
    macro: MacroOptions = MacroOptions()
    wellmixed: WellMixedOptions = WellMixedOptions()

    def for_model(self, model: str) -> BaseModel:
        return getattr(self, model)
