r"""What a run will cost, estimated before any work, and refused when the machine cannot pay it.

:func:`estimate` reads a validated scenario and a model's options and returns the memory the run
needs, item by item, and its number of steps, without building any field or particle:

- the Result: ``output times x species x output cells`` float64 values, counted twice (the
  model's own copy and the Dataset);
- micro: every element (robots and counted objects) at :data:`BYTES_PER_ELEMENT`, and with
  reactions between two robots their cell list and pair scratch, :data:`BYTES_PER_PAIR_ROBOT`
  per robot (micro/interactions.py);
- macro SPH: every particle of every set (the lattices of :func:`adrswarm.macro.sph.run.particle_regions`)
  with its neighbour list (``ball volume (kappa h)^d / dr^d`` neighbours, index and weight each);
- macro FV: the fine cells (output cells times ``refine^d``; the co-moving robot grid reaches
  ``margin`` spreads ``sqrt(2 D t_end)`` beyond the robots on open axes) per species, times the
  scheme's working copies (:data:`FV_COPIES`);
- well-mixed: the Result only (``solve_ivp`` chooses its own steps);
- gradients of the macro model (:func:`gradient_estimate`, adrswarm.adjoint): the reverse
  pass's tape, every step's stage values or, checkpointed, one state per chunk and one chunk's
  stages (:func:`adrswarm.adjoint.flux.memory_estimate`).

:func:`problems` compares it with the machine: memory above :data:`MEMORY_FRACTION` of the total
RAM, or more than :data:`MAX_STEPS` steps, is refused with the estimate in the message unless
``allow_large`` (``simulate(..., allow_large=True)``, CLI ``--allow-large``). The figures are
estimates (within a small factor): they exist to stop a run that cannot finish, not to budget one.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from adrswarm.scenario import Scenario, ScenarioError

__all__ = [
    "Estimate",
    "ResourceError",
    "estimate",
    "problems",
    "machine_memory",
    "MEMORY_FRACTION",
    "MAX_STEPS",
    "BYTES_PER_ELEMENT",
    "BYTES_PER_PAIR_ROBOT",
    "FV_COPIES",
    "gradient_estimate",
]

#: Share of the machine's total RAM one run may plan to use without ``allow_large``.
MEMORY_FRACTION = 0.75

#: Steps one run may take without ``allow_large`` (the micro model's 21 ns per robot-step makes
#: 1e8 steps of 1e4 robots about six hours on one core; a macro step costs more).
MAX_STEPS = 10**8

#: Micro state (27 bytes, docs/architecture.md) plus cell-list, binning and random scratch.
BYTES_PER_ELEMENT = 64

#: Robot cell list of robot-robot reactions, rebuilt every step: ``order``, ``pair_choice``,
#: ``partner`` (int32), ``busy`` (uint8) and an int64 cell start per robot (at most n / 2 cells).
BYTES_PER_PAIR_ROBOT = 4 + 4 + 4 + 1 + 8

#: Float64 fields per species and fine cell the FV schemes hold: state, initial field and the
#: RK stages and sums of the flux scheme (the co-moving scheme needs fewer).
FV_COPIES = {"flux": 6, "comoving": 4}

_ALLOW = "pass allow_large=True (CLI --allow-large) to run anyway"


class ResourceError(ScenarioError):
    """A run refused before work because its estimated memory or steps exceed the machine's."""


@dataclass(frozen=True)
class Estimate:
    """Memory [bytes] by item, with a line saying where each figure comes from, and steps."""

    model: str
    memory: dict[str, float] = field(default_factory=dict)
    why: dict[str, str] = field(default_factory=dict)
    steps: float = 0.0
    steps_why: str = ""

    @property
    def total(self) -> float:
        return float(sum(self.memory.values()))

    def largest(self) -> str:
        return max(self.memory, key=self.memory.get)


def machine_memory() -> int | None:
    """Total physical memory of this machine [bytes] (psutil if installed, else sysconf)."""
    try:
        import psutil

        return int(psutil.virtual_memory().total)
    except Exception:  # psutil is optional; any failure falls back to sysconf
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def size(n_bytes: float) -> str:
    """Bytes as ``75 GiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if n_bytes < 1024 or unit == "EiB":
            return f"{n_bytes:.3g} {unit}"
        n_bytes /= 1024
    raise AssertionError("unreachable")


def _result_bytes(scenario: Scenario) -> tuple[float, str]:
    n_t = scenario.time.n_outputs
    n_s = len(scenario.species)
    cells = math.prod(scenario.output.cells)
    return 2.0 * 8.0 * n_t * n_s * cells, (
        f"output.cells = {list(scenario.output.cells)} with {n_t:.0f} output times and {n_s} species"
    )


def _elements(scenario: Scenario, robots_only: bool = False) -> float:
    """Elements the micro model places (robots only: of mobile species): counted ones plus
    concentration times volume over m."""
    total = 0.0
    for ic in scenario.initial:
        if robots_only and scenario.motion_of(ic.species) is None:
            continue
        if ic.count is not None:
            total += ic.count
        else:
            total += ic.concentration * scenario._cells_in(ic) * scenario.grid.cell_volume / scenario.mass
    return total


def _fv_cells(scenario: Scenario, fv) -> tuple[float, str]:
    """Fine cells per species of the FV grid (the larger of the fixed grid and, on open axes,
    the co-moving robot grid's reach) and the scheme it assumes."""
    from adrswarm.macro.fv.plan import uniform_velocity

    spacing = scenario.grid.spacing / fv.refine
    fixed = [c * fv.refine for c in scenario.output.cells]
    D = float(np.max(scenario.diffusion(), initial=0.0))
    spread = math.sqrt(2.0 * D * scenario.time.t_end)
    cells = 1.0
    robots = 1.0
    lo, hi = _mobile_box(scenario)
    for a, (kind, _) in enumerate(scenario.domain.boundaries()):
        cells *= fixed[a]
        if kind != "open":
            robots *= fixed[a]
            continue
        # margin spreads (or the discrete heat kernel's 1e-16 tail, about 8.6 spreads) each side
        reach = max(fv.margin, 8.6) * spread
        robots *= (hi[a] - lo[a] + 2.0 * reach) / spacing[a] + 4.0
    scheme = "comoving" if uniform_velocity(scenario) is not None else "flux"
    return max(cells, robots), scheme


def _mobile_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.asarray(scenario.domain.upper, dtype=float), np.asarray(scenario.domain.lower, dtype=float)
    for ic in scenario.initial:
        if scenario.motion_of(ic.species) is not None:
            for region in ic.regions:
                rlo, rhi = region.bounds()
                lo, hi = np.minimum(lo, rlo), np.maximum(hi, rhi)
    if np.any(lo > hi):
        return np.zeros(scenario.dim), np.zeros(scenario.dim)
    return lo, hi


def _sph(scenario: Scenario, options) -> tuple[float, float, str]:
    """Particles over every set, neighbours per particle, and a description."""
    from adrswarm.macro.sph.run import particle_regions
    from adrswarm.numerics import ball_volume

    d = scenario.dim
    dr = options.h / options.h0
    n = 0.0
    for lo, hi in particle_regions(scenario, options).values():
        with np.errstate(all="ignore"):
            n += float(np.prod(np.floor((np.asarray(hi) - np.asarray(lo)) / dr + 1e-9) + 1.0))
    neighbours = ball_volume(options.kappa * options.h, d) / dr**d + 1.0
    return (
        n,
        neighbours,
        f"{n:.3g} SPH particles (h = {options.h!r}, dr = {dr:.3g}) with ~{neighbours:.3g} neighbours each",
    )


def estimate(scenario: Scenario, model: str, options, *, steps: bool = True) -> Estimate:
    """The memory and steps of running ``model`` on ``scenario`` with ``options`` (the model's
    options object); builds no field. ``steps=False`` skips the step count, which for the FV
    method asks the method's plan (it reads the initial fields: call it once memory is known to fit)."""
    memory, why = {}, {}
    memory["Result"], why["Result"] = _result_bytes(scenario)
    n_steps, steps_why = 0.0, ""
    dt = scenario.time.dt
    if model == "micro":
        n = _elements(scenario)
        memory["elements"] = n * BYTES_PER_ELEMENT
        why["elements"] = f"{n:.3g} elements (population.n_robots = {scenario.population.n_robots} and counted objects)"
        net = scenario.network
        if any(b >= 0 and net.mobile[a] and net.mobile[b] for a, b in net.reactants):
            n_robots = _elements(scenario, robots_only=True)
            memory["robot cell list"] = n_robots * BYTES_PER_PAIR_ROBOT
            why["robot cell list"] = f"{n_robots:.3g} robots in the cell list of robot-robot reactions"
        n_steps, steps_why = scenario.time.t_end / dt, f"time.t_end / time.dt = {scenario.time.t_end!r} / {dt!r}"
    elif model == "macro" and options.method == "fv":
        cells, scheme = _fv_cells(scenario, options.fv)
        memory["FV cells"] = cells * len(scenario.species) * 8.0 * FV_COPIES[scheme]
        why["FV cells"] = (
            f"{cells:.3g} finite-volume cells per species (options.macro.fv.refine = {options.fv.refine}, "
            f"max D = {float(np.max(scenario.diffusion(), initial=0.0))!r}, {scheme} scheme)"
        )
        if steps:
            from adrswarm.macro.fv.plan import plan

            try:
                dt = plan(scenario, options).dt_max
            except ScenarioError:
                dt = None  # the method's own check reports why
            if dt is not None:
                n_steps = scenario.time.t_end / dt
                steps_why = f"time.t_end / the finite-volume step = {scenario.time.t_end!r} / {dt:.3g}"
    elif model == "macro":
        try:
            n, neighbours, text = _sph(scenario, options)
        except ScenarioError:
            n, neighbours, text = 0.0, 0.0, ""
        m = len(scenario.species)
        memory["SPH particles"] = n * (8.0 * (scenario.dim + 4 * m) + 12.0 * neighbours)
        why["SPH particles"] = text
        dt = scenario.time.dt if options.dt is None else options.dt
        n_steps, steps_why = scenario.time.t_end / dt, f"time.t_end / dt = {scenario.time.t_end!r} / {dt!r}"
    return Estimate(model, memory, why, float(n_steps), steps_why)


def gradient_estimate(
    scenario: Scenario, tape_bytes: float, n_cells: int, n_steps: int, checkpoint: bool, chunk: int
) -> Estimate:
    """Memory and steps of one value-and-gradient evaluation of the differentiable macro model:
    its tape ``tape_bytes`` (checkpointed in chunks of ``chunk`` steps or whole), the state's
    working copies and the Result."""
    memory, why = {}, {}
    memory["Result"], why["Result"] = _result_bytes(scenario)
    memory["FV cells"] = n_cells * len(scenario.species) * 8.0 * FV_COPIES["flux"]
    why["FV cells"] = f"{n_cells:.3g} finite-volume cells per species (flux scheme)"
    memory["gradient tape"] = float(tape_bytes)
    why["gradient tape"] = f"the reverse pass over {n_steps} steps " + (
        f"(checkpointed in chunks of {chunk})" if checkpoint else "(kept whole)"
    )
    return Estimate("macro gradient", memory, why, float(n_steps), f"{n_steps} finite-volume steps")


def problems(est: Estimate, *, memory: int | None = None) -> list[str]:
    """Why the estimated run does not fit ``memory`` bytes (default: this machine's RAM), or
    takes more than :data:`MAX_STEPS` steps; one line each, empty when it fits."""
    out = []
    total = machine_memory() if memory is None else memory
    if total is not None and est.total > MEMORY_FRACTION * total:
        item = est.largest()
        out.append(
            f"{est.why[item]} needs about {size(est.memory[item])} for the {item}"
            + (f" ({size(est.total)} in all)" if len(est.memory) > 1 else "")
            + f"; this machine has {size(total)} (runs may plan on {MEMORY_FRACTION:.0%}); {_ALLOW}"
        )
    if est.steps > MAX_STEPS:
        out.append(f"{est.steps_why} is {est.steps:.3g} steps, more than {MAX_STEPS:.0e}; {_ALLOW}")
    return out
