"""Numerical options of the macro-continuous model (SPH, and the finite-volume backend)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from adrswarm.options.fv import FiniteVolumeOptions
from adrswarm.options.types import Real

__all__ = ["MacroOptions", "ParticleRegion", "STATIONARY"]

#: Key of ``MacroOptions.particle_sets`` for the fixed set shared by every stationary species.
STATIONARY = "stationary"


class ParticleRegion(BaseModel):
    """The box a particle set's lattice initially covers, both ends included [length].

    The lattice is ``lower + dr * i`` for ``i = 0 .. floor((upper - lower) / dr)`` on each axis,
    ``dr = h / h0``; so ``[-11, 15] x [0, 17]`` with ``dr = 0.5`` gives the paper's 53 x 35.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    lower: tuple[Real, ...] = Field(min_length=1, max_length=3)
    upper: tuple[Real, ...] = Field(min_length=1, max_length=3)


class MacroOptions(BaseModel):
    """Options of ``simulate(..., model="macro")``; the SPH settings default to the paper's (docs/model.md 5.5).

    method : "fv" (default: the finite-volume backend, see ``fv``; within 1 % of the converged
        PDE on pollination, docs/accuracy.md), "paper" (SPH exactly as the paper: h, h0, kappa as
        given, Euler, the scenario's dt; ``integrator`` and ``dt`` must keep their defaults),
        "sph" (SPH with the settings below).
    h : float [length], smoothing length; h0 : lattice spacing dr = h / h0; kappa : the kernel's
        support is kappa h (2 is eq. (22); other values stretch the same cubic spline).
    integrator : time-stepping scheme; dt : float or None [time], None uses the scenario's dt.
    particle_sets : initial lattice region per motion name (the set of the species that follow
        it) and for ``"stationary"`` (the fixed set of every stationary species). A set not
        listed covers, for ``"stationary"``, the domain; for a motion, the bounding box of its
        species' initial regions grown by ``2 kappa h + 4 sqrt(2 D t_end)`` (and the domain too if
        one of its species can be created by a reaction with no reactant in the set). On a
        periodic axis every set spans ``[lower, upper - dr]`` (it tiles the period).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["paper", "sph", "fv"] = "fv"
    h: Real = Field(1.0, gt=0)
    h0: Real = Field(2.0, gt=0)
    kappa: Real = Field(2.0, gt=0)
    integrator: Literal["euler", "rk2", "rk4"] = "euler"
    dt: Real | None = Field(None, gt=0)
    particle_sets: dict[str, ParticleRegion] = {}
    fv: FiniteVolumeOptions = FiniteVolumeOptions()
