r"""Objectives: numbers computed from a Result that a design maximises or minimises.

Built in (docs/model.md 5.7, Fig. 6; computed by :mod:`adrswarm.metrics`), all from the
``mass(time, species)`` variable at an output time ``t`` (default: the last output time):

* ``eta_poll``  = (M_P1 + M_P2) / M_0, the pollinated fraction of the flowers;
* ``eta_waste`` = M_W / M_0, unproductive visits per flower;
* ``ratio``     = eta_poll / eta_waste (Fig. 6's metric);
* ``pollinated`` = eta_poll at a deadline (the fraction of flowers pollinated by then);
* ``robots_lost`` = 1 - (robot mass on the output grid at t) / (the same at 0), the fraction of
  the swarm that has left the domain;
* ``mass[A+B]`` = M_A + M_B, the summed mass of any species of any scenario (maximised; prefix
  ``min:`` to minimise), for example ``mass[D]@20`` for the items delivered by t = 20;

with ``M_0 = M_U1 + M_U2 + M_P1 + M_P2``. Any callable ``f(result) -> float`` is an objective too
(:meth:`Objective.from_callable`), and on the command line ``module:function``.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import xarray as xr

from adrswarm import metrics

__all__ = [
    "Objective",
    "eta_poll",
    "eta_waste",
    "ratio",
    "pollinated",
    "robots_lost",
    "mass_of",
    "parse_objective",
    "BUILTIN_OBJECTIVES",
]

_TIME_RTOL = 1e-6


def _at(metric, result, t):
    return metric(result, time=result["time"].values[-1] if t is None else t)


def _robots_lost(result, t, robots) -> float:
    # Mass on the output grid, not the ``mass`` variable: models differ in whether ``mass`` counts
    # robots that left an open domain (the macro model keeps them, the micro model does not).
    if robots is None:
        from adrswarm.result import scenario_of

        robots = list(scenario_of(result).mobile_species)
    conc = result["concentration"].sel(species=list(robots)).sum("species")
    on_grid = conc.sum([d for d in conc.dims if d != "time"]).values * float(result.attrs["cell_volume"])
    i = len(on_grid) - 1 if t is None else metrics.time_index(result, t)
    return 1.0 - on_grid[i] / on_grid[0] if on_grid[0] > 0 else math.nan


@dataclass(frozen=True)
class Objective:
    """A named number of a Result. ``sense`` is ``"max"`` or ``"min"``; ``time`` [time] is the
    output time it reads (checked against each scenario before any run), or None.

    ``reads`` declares every output time the function reads (each read as the output nearest to
    it; None: the last output), so that a study can run the model with only those outputs (and only up to the
    latest of them); ``None`` (the default, and for any user callable that does not declare it):
    unknown, every output of the scenario is kept.
    """

    name: str
    func: Callable[[xr.Dataset], float]
    sense: str = "max"
    time: float | None = None
    species: tuple[str, ...] = ()  # species it reads, checked against each scenario
    reads: tuple[float | None, ...] | None = None

    def __post_init__(self):
        if self.sense not in ("max", "min"):
            raise ValueError(f"objective {self.name}: sense must be 'max' or 'min', got {self.sense!r}")

    @classmethod
    def from_callable(cls, func, name: str | None = None, sense: str = "max", reads=None) -> Objective:
        """A user objective ``func(result) -> float``; ``reads``: the output times it reads, if known."""
        return cls(name or getattr(func, "__name__", "objective"), func, sense, reads=_times(reads))

    def times_read(self, scenario) -> np.ndarray | None:
        """The output times [time] of ``scenario`` this objective reads, or None when it did not
        declare them (then all of them)."""
        if self.reads is None:
            return None
        outputs = scenario.output_times()  # each declared time read as the output nearest to it
        index = {len(outputs) - 1 if t is None else int(np.argmin(np.abs(outputs - t))) for t in self.reads}
        return outputs[sorted(index)]

    def __call__(self, result: xr.Dataset) -> float:
        return float(self.func(result))

    def check(self, scenario) -> list[str]:
        """Problems with reading this objective from a run of ``scenario`` (its species, its time)."""
        problems = [
            f"objective {self.name} reads species {s!r}, which the scenario does not have "
            f"(it has {', '.join(scenario.species_names)})"
            for s in self.species
            if s not in scenario.species_names
        ]
        if self.time is None:
            return problems
        times = scenario.output_times()
        if np.min(np.abs(times - self.time)) > _TIME_RTOL * max(1.0, abs(self.time)):
            problems.append(
                f"objective {self.name} reads t = {self.time:g}, which is not an output time of the scenario "
                f"(t_end = {scenario.time.t_end:g}); set output times (e.g. the built-in's t_end or output_times)"
            )
        return problems

    def signed(self, value: float) -> float:
        """The value to minimise: ``-value`` for a maximised objective."""
        return -value if self.sense == "max" else value


def _times(reads) -> tuple[float | None, ...] | None:
    return None if reads is None else tuple(None if t is None else float(t) for t in reads)


def _named(name, t) -> str:
    return name if t is None else f"{name}@{t:g}"


def _builtin(name, metric, sense, t) -> Objective:
    return Objective(_named(name, t), functools.partial(_at, metric, t=t), sense, t, reads=(t,))


def eta_poll(t: float | None = None) -> Objective:
    """(M_P1 + M_P2) / M_0 at time t (maximised); :func:`adrswarm.metrics.eta_poll`."""
    return _builtin("eta_poll", metrics.eta_poll, "max", t)


def eta_waste(t: float | None = None) -> Objective:
    """M_W / M_0 at time t (minimised); :func:`adrswarm.metrics.eta_waste`."""
    return _builtin("eta_waste", metrics.eta_waste, "min", t)


def ratio(t: float | None = None) -> Objective:
    """eta_poll / eta_waste at time t (maximised; Fig. 6); :func:`adrswarm.metrics.pollination_ratio`."""
    return _builtin("ratio", metrics.pollination_ratio, "max", t)


def pollinated(deadline: float | None = None) -> Objective:
    """Fraction of the flowers pollinated by ``deadline`` [time] (maximised)."""
    return _builtin("pollinated", metrics.pollinated_fraction, "max", deadline)


def robots_lost(t: float | None = None, robots=None) -> Objective:
    """Fraction of the robot mass no longer on the output grid at time t (minimised); ``robots``:
    species names (default: the scenario's mobile species)."""
    # reads the first output (the robots at the start) and t
    return Objective(
        _named("robots_lost", t), functools.partial(_robots_lost, t=t, robots=robots), "min", t, reads=(0.0, t)
    )


def mass_of(species, t: float | None = None, sense: str = "max") -> Objective:
    """Summed mass of ``species`` (a name or names) at time t, of any scenario."""
    names = (species,) if isinstance(species, str) else tuple(species)
    if not names:
        raise ValueError("mass_of needs at least one species")
    metric = functools.partial(metrics.species_mass, species=list(names))
    return Objective(
        _named(f"mass[{'+'.join(names)}]", t), functools.partial(_at, metric, t=t), sense, t, names, reads=(t,)
    )


_MASS = re.compile(r"^mass\[([^\]]*)\]$")

BUILTIN_OBJECTIVES = {
    "eta_poll": eta_poll,
    "eta_waste": eta_waste,
    "ratio": ratio,
    "pollinated": pollinated,
    "robots_lost": robots_lost,
}


def parse_objective(spec: str) -> Objective:
    """An objective from text: ``NAME[@T]`` for a built-in (``ratio@6.2``, ``pollinated@4``) or
    ``module:function[@T]`` for a user callable ``function(result)`` (``function(result, t)`` when
    ``@T`` is given). A leading ``max:`` or ``min:`` sets the sense of a user objective."""
    text = spec.strip()
    sense = None
    for prefix in ("max:", "min:"):
        if text.startswith(prefix):
            sense, text = prefix[:3], text[len(prefix) :]
    name, _, t_text = text.partition("@")
    t = None
    if t_text:
        try:
            t = float(t_text)
        except ValueError:
            raise ValueError(f"objective {spec!r}: the time after @ must be a number, got {t_text!r}") from None
    if name in BUILTIN_OBJECTIVES:
        obj = BUILTIN_OBJECTIVES[name](t)
        return obj if sense is None else dataclasses.replace(obj, sense=sense)
    if (match := _MASS.match(name)) is not None:
        names = [n.strip() for n in match.group(1).split("+")]
        if not all(names):
            raise ValueError(f"objective {spec!r}: give species names inside mass[...], joined by +, e.g. mass[C+D]")
        return mass_of(names, t, sense or "max")
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            func = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"objective {spec!r}: cannot import {module}:{attr} ({exc})") from None
        if t is not None:
            func = functools.partial(func, t=t)
        return Objective(_named(attr, t), func, sense or "max", t)
    raise ValueError(
        f"unknown objective {spec!r}; built-ins: {', '.join(BUILTIN_OBJECTIVES)}, mass[SPECIES+...] "
        "(optionally NAME@TIME), or module:function for your own"
    )
