"""Numerical options of each model, as validated data (pydantic schemas, no model code).

One module per model (``micro``, ``macro`` with its finite-volume table ``fv``, ``wellmixed``);
this package gathers them so that a Scenario can carry ``[options.micro]``, ``[options.macro]``
and ``[options.wellmixed]`` tables and reject unknown keys before any work starts. It sits below
``scenario`` and imports nothing from the models.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

from adrswarm.options.fv import FiniteVolumeOptions
from adrswarm.options.macro import STATIONARY, MacroOptions, ParticleRegion
from adrswarm.options.micro import MicroOptions
from adrswarm.options.wellmixed import WellMixedOptions

__all__ = [
    "WellMixedOptions",
    "MicroOptions",
    "MacroOptions",
    "FiniteVolumeOptions",
    "ParticleRegion",
    "STATIONARY",
    "ModelOptions",
    "MODEL_NAMES",
]

MODEL_NAMES = ("micro", "macro", "wellmixed")


class ModelOptions(BaseModel):
    """Per-model numerical options stored with a scenario."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    micro: MicroOptions = MicroOptions()
    macro: MacroOptions = MacroOptions()
    wellmixed: WellMixedOptions = WellMixedOptions()

    def for_model(self, model: str) -> BaseModel:
        return getattr(self, model)
