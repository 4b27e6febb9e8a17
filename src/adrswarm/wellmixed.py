r"""The well-mixed model: the spatially uniform limit of eq. (7), integrated with scipy.

Every species is spread evenly over the domain, so its concentration is its initial total mass
divided by the domain volume, and the ADR system reduces to the ODEs ``dx/dt = R(K, x)``.
Reflecting obstacles, an outline or a map only shrink the volume to the free part; absorbing
ones are refused. Rate constants may depend on time (``K(t)``); a rate that depends on position has no
well-mixed meaning (there is no position) and is refused by :func:`check`.
"""

from __future__ import annotations

import logging
import time as _time
import warnings

import numpy as np
import xarray as xr
from scipy.integrate import solve_ivp

from adrswarm.options.wellmixed import WellMixedOptions
from adrswarm.result import left_variable, make_result
from adrswarm.scenario import ScenarioError
from adrswarm.scenario.rules import varying_diffusion_problems

log = logging.getLogger(__name__)

__all__ = ["check", "run", "initial_state"]


def initial_state(scenario) -> np.ndarray:
    """Uniform initial concentration [n_s]: total initial mass over the domain volume (with
    reflecting obstacles, an outline or a map: over the free volume, the output cells whose
    centre is free, as every model counts it)."""
    x0 = scenario.initial_concentration()
    mass = x0.reshape(len(x0), -1).sum(axis=1) * scenario.grid.cell_volume
    return mass / free_volume(scenario)


def free_volume(scenario) -> float:
    """The volume elements can be in [length^d]: the domain's, less the blocked output cells."""
    free = scenario.free_cells
    if free is None:
        return scenario.domain.volume
    return float(np.count_nonzero(free)) * scenario.grid.cell_volume


def check(scenario, options: WellMixedOptions) -> list[str]:
    """Every reason the well-mixed model cannot run ``scenario``: rate constants that depend on
    position (time is fine)."""
    problems = []
    absorbing = [f"obstacles[{i}]" for i, ob in enumerate(scenario.obstacles) if ob.kind == "absorbing"]
    absorbing += [
        name
        for name in ("outline", "map")
        if getattr(scenario, name) is not None and getattr(scenario, name).kind == "absorbing"
    ]
    if absorbing:
        problems.append(
            f"{', '.join(absorbing)}: absorbing walls remove robots at a rate set by where they are, which the "
            "well-mixed model cannot know; use the micro or macro model (reflecting walls only shrink its volume)"
        )
    for i, expr in enumerate(scenario.network.k_expr):
        if expr is not None and (names := sorted(expr.variables() - {"t"})):
            problems.append(
                f"reactions[{i}].k = {expr.text!r} depends on position ({', '.join(names)}); the well-mixed model "
                "has no positions, so its rates may depend on t only: use the micro or macro model"
            )
    problems += varying_diffusion_problems(
        scenario,
        "the well-mixed model assumes a uniform swarm, which a D that varies in space contradicts (its "
        "stationary density goes as 1 / D); a D of t alone does not enter it",
        time=True,
    )
    return problems


def run(scenario, *, seed=None, progress=False, options: WellMixedOptions) -> xr.Dataset:
    """Integrate the well-mixed ODEs and return a Result on the scenario's output grid."""
    network = scenario.network
    times = scenario.output_times()
    x0 = initial_state(scenario)
    start = _time.perf_counter()
    if network.n_reactions == 0:
        x = np.repeat(x0[None, :], len(times), axis=0)
    else:
        if network.variable.any():

            def rhs(t, y):
                return network.rates(y, network.rate_constants(t))
        else:

            def rhs(_t, y):
                return network.rates(y)

        x = _integrate(rhs, x0, scenario.time.t_end, times, options)
    wall = _time.perf_counter() - start
    shape = (len(times), network.n_species) + (1,) * scenario.dim
    concentration = np.broadcast_to(x.reshape(shape), (len(times), network.n_species) + scenario.grid.shape)
    if scenario.free_cells is not None:  # nothing in blocked cells
        concentration = concentration * scenario.free_cells.reshape(scenario.grid.shape)
    return make_result(
        scenario,
        "wellmixed",
        times,
        concentration,
        x * free_volume(scenario),
        options=options.model_dump(),
        seed=None,
        wall_time=wall,
        extra_vars={"left": left_variable(np.zeros_like(x))},  # no space, nothing leaves
    )


def _integrate(rhs, x0: np.ndarray, t_end: float, times: np.ndarray, options: WellMixedOptions) -> np.ndarray:
    """The ODE solution at ``times``, [n_t, n_s]. A network too stiff for the chosen method
    (LSODA gives up on rate constants many orders of magnitude apart) is integrated again by
    Radau, an L-stable implicit method; if that fails too the error says so on one line."""
    methods = [options.method] + ([] if options.method in ("Radau", "BDF") else ["Radau"])
    messages = []
    for i, method in enumerate(methods):
        with warnings.catch_warnings():
            if i + 1 < len(methods):  # the fallback speaks for this attempt
                warnings.simplefilter("ignore")
            sol = solve_ivp(rhs, (0.0, t_end), x0, method=method, t_eval=times, rtol=options.rtol, atol=options.atol)
        if sol.success:
            if i:
                log.warning("well-mixed: %s failed (%s); integrated by %s instead", methods[0], messages[0], method)
            return sol.y.T
        messages.append(sol.message)
    raise ScenarioError(
        [
            f"the well-mixed ODEs could not be integrated: {'; '.join(f'{m}: {t}' for m, t in zip(methods, messages))}"
            " (the rate constants may be too far apart for options.wellmixed.rtol / atol)"
        ]
    )
