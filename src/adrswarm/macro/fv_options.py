"""Options of the finite-volume macro backend (``MacroOptions.method = "fv"``)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

__all__ = ["FiniteVolumeOptions"]


class FiniteVolumeOptions(BaseModel):
    """Settings of the Eulerian finite-volume solver."""

    model_config = ConfigDict(extra="forbid", frozen=True)
