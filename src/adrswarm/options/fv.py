"""Options of the finite-volume macro backend (``MacroOptions.method = "fv"``)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from adrswarm.options.types import Real, Whole

__all__ = ["FiniteVolumeOptions"]


class FiniteVolumeOptions(BaseModel):
    r"""Settings of the Eulerian finite-volume solver (:mod:`adrswarm.macro.fv`).

    refine : int, finite-volume cells per output cell along each axis; the cell size is the output
        grid's spacing divided by ``refine`` [length], so output cells are unions of FV cells.
    advection : "auto" (co-moving when every mobile species shares one uniform, constant velocity
        and no reflecting wall lies across it, else flux), "comoving" (robot grid moves with the
        flow: advection is an exact shift, possibly by a fraction of a cell), "flux" (fixed grid,
        conservative MUSCL upwind fluxes of ``v x``, which carry the ``x div v`` term).
    courant : float or None, |v| dt / h; None: 2.0 for comoving (a two-cell shift per step: whole
        cells, so reactions pair cells one to one), 0.4 for flux (which requires courant <= 1).
    dt : float or None [time], the step, overriding ``courant`` (for flux: an upper bound on it).
        Co-moving outputs that fall between steps take one partial step on a copy of the state;
        the flux scheme shortens its steps to land on every output time.
    splitting : "strang" (reaction half steps around the transport step, 2nd order) or "lie".
    reaction_integrator : "rk2" (Heun) or "rk4" (classical), for the reaction sub-steps of the
        co-moving scheme and for the whole semi-discrete system of the flux scheme.
    limiter : slope limiter of the flux scheme: "vanleer", "minmod" or "upwind" (first order).
    diffusion : how the flux scheme treats diffusion: "coupled" (central differences inside the
        explicit step, which then obeys the diffusive step limit), "split" (exactly, by the
        lattice heat kernel, in Strang half steps around the advection-reaction step), or "auto"
        (split when diffusion, not advection, would limit the step).
    margin : float [standard deviations of the total spread sqrt(2 D t_end)], how far the
        co-moving robot grid reaches beyond the initial robots on open axes.
    threshold : float, robot cells whose every mobile concentration is below ``threshold`` times
        the largest initial mobile concentration are neither reacted nor diffused (their mass is
        kept); among obstacles the flux scheme works on the box of cells above it (widened by its
        stencil's reach over a step); 0 processes every cell.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    refine: Whole = Field(8, ge=1, le=256)
    advection: Literal["auto", "comoving", "flux"] = "auto"
    courant: Real | None = Field(None, gt=0, le=64)
    dt: Real | None = Field(None, gt=0)
    splitting: Literal["strang", "lie"] = "strang"
    reaction_integrator: Literal["rk2", "rk4"] = "rk4"
    limiter: Literal["vanleer", "minmod", "upwind"] = "vanleer"
    diffusion: Literal["auto", "coupled", "split"] = "auto"
    margin: Real = Field(8.0, ge=1, le=50)
    threshold: Real = Field(1e-9, ge=0, lt=1e-3)
