"""Numerical options of the micro-continuous (agent-based) model."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from adrswarm.options.types import Real, Whole

__all__ = ["MicroOptions", "MAX_TRACK", "MIN_R_SIM"]

#: Most robots a run may track (``track``): the tracks take 8 d + 1 bytes per robot and output.
MAX_TRACK = 10_000
#: The smallest shortcut truncation radius [units of sigma] (one standard deviation).
MIN_R_SIM = 1.0


class MicroOptions(BaseModel):
    """Options of ``simulate(..., model="micro")`` (docs/model.md section 2.4).

    encounter : "policy" (sensing radius r_e, decision probability c_d dt; what a robot runs) or
        "shortcut" (the paper's simulation shortcut with truncation radius r_sim).
    r_sim : float [units of sigma], truncation radius of the shortcut's Gaussian. The default 3
        keeps 98.9 % of the Gaussian in 2-D; the paper's 2 keeps only 1 - exp(-2) = 86.5 %, so
        the shortcut then under-reacts by that factor against the macro model. At least
        :data:`MIN_R_SIM`: a smaller radius cannot resolve the Gaussian (at 1 it keeps 39 %).
    r_e : float or None [length], sensing radius of the policy; None means each robot species'
        own sigma = sqrt(2 D dt).
    threads : int or None, numba threads; None uses all cores. Results do not depend on it.
    chunk : int, robots per parallel work item (a tuning knob; results do not depend on it).
    track : int or None, robots whose positions and species are recorded at every output time
        (``positions(time, robot, axis)``, ``robot_species(time, robot)``), chosen by the seed;
        None or 0 records none. At most :data:`MAX_TRACK` and the scenario's number of robots.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    encounter: Literal["policy", "shortcut"] = "shortcut"
    r_sim: Real = Field(3.0, ge=MIN_R_SIM)
    r_e: Real | None = Field(None, gt=0)
    threads: Whole | None = Field(None, ge=1)
    chunk: Whole = Field(4096, ge=1)
    track: Whole | None = Field(None, ge=0, le=MAX_TRACK)
