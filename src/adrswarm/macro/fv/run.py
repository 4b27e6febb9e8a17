"""Driver of the finite-volume method: ``check`` then ``run`` (see :mod:`adrswarm.macro.fv`)."""

from __future__ import annotations

import logging
import time as _time

import numpy as np
import xarray as xr

from adrswarm.macro.fv.comoving import ComovingSolver
from adrswarm.macro.fv.flux import FluxSolver
from adrswarm.macro.fv.plan import check, plan
from adrswarm.numerics import whole_steps
from adrswarm.progress import progress_bar
from adrswarm.result import left_variable, make_result

__all__ = ["check", "run"]

log = logging.getLogger(__name__)


def run(scenario, *, seed=None, progress=False, options) -> xr.Dataset:
    """Solve eq. (7) for ``scenario`` by finite volumes; ``options`` is the MacroOptions object.

    Returns a Result (``model="macro"``) whose attrs record the method, the scheme chosen and why,
    the cell size, the steps and the mass that spread off the computational grids; ``left(time,
    species)`` is the mass that left through open sides (docs/model.md 10).
    """
    p = plan(scenario, options)
    times = scenario.output_times()
    n_steps = whole_steps(scenario.time.t_end, p.dt_max)
    log.info(
        "macro fv: %s scheme (%s), cells of %s, step %.4g (%d steps), refine %d",
        p.scheme,
        p.reason,
        ", ".join(f"{h:.4g}" for h in p.cell_size),
        p.dt_max,
        n_steps,
        options.fv.refine,
    )
    start = _time.perf_counter()
    solver = (ComovingSolver if p.scheme == "comoving" else FluxSolver)(scenario, options.fv, p)
    conc, mass, left = [], [], []
    with progress_bar(progress, n_steps, "macro fv") as bar:
        for t in times:
            solver.step_to(float(t), lambda: bar.update(1))
            c, m, gone = solver.output(float(t))
            conc.append(c)
            mass.append(m)
            left.append(gone)
    wall = _time.perf_counter() - start
    attrs = {
        "macro_method": "fv",
        "fv_scheme": p.scheme,
        "fv_scheme_reason": p.reason,
        "fv_cell_size": list(p.cell_size),
        "fv_dt_max": p.dt_max,
        "fv_steps": int(n_steps),
        "fv_mass_lost_off_grid": float(solver.mass_lost),
    }
    return make_result(
        scenario,
        "macro",
        times,
        np.asarray(conc),
        np.asarray(mass),
        options=options.model_dump(),
        seed=None,
        wall_time=wall,
        attrs=attrs,
        extra_vars={"left": left_variable(np.asarray(left))},
    )
