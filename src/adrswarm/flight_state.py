r"""What one flight leaves for the next: the stationary state carried over (docs/campaigns.md).

A campaign flies the swarm out of the hive again and again over the same field. Between flights
the robots come home (those that failed stay lost); the flowers keep what the flights did to them.
:class:`FlightState` holds that state, read from a Result by :meth:`FlightState.from_result`:

* ``fields`` [n_carried, *grid.shape] [mass/length^d]: the final concentration of every
  *carried* stationary species on the output grid. Carried are all stationary species except
  the *markers*, species no reaction consumes or transforms (made only as extra products: the
  wasted visit ``W``, a failed robot on the ground), which start each flight at zero, so each
  flight's Result counts only its own markers.
* ``elements`` (micro Results run with ``keep_stationary=True``): every stationary element's
  position and species, so that each flower keeps its own state in the next micro flight.
* ``robots``: the robots that can fly again, ``(mobile mass + left) / m`` at the last output
  (robots that left the field come home; robots consumed or turned into a marker do not).

:meth:`FlightState.start` turns a flight plan (any Scenario on the same grid, with the same
species) into the scenario of the next flight: the carried species' initial conditions become
the carried fields (one box per run of equal cells), the element mass ``m`` is kept, and the
robots' initial conditions are scaled to the number of robots that fly. Every model runs that
scenario; the micro model also starts from the elements (``simulate(..., initial=state)``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import xarray as xr

from adrswarm.micro.state import StationaryElements
from adrswarm.scenario import Scenario, ScenarioError

__all__ = ["FlightState", "markers", "carried_species"]


def markers(scenario: Scenario) -> tuple[str, ...]:
    """Stationary species made only as extra products (``W``): a product of some reaction, never a
    reactant and never what a stationary reactant turns into. (A species in no reaction is carried.)"""
    names = scenario.species_names
    mobile = {s.name: s.mobile for s in scenario.species}
    made = {p for spec in scenario.reactions for p in spec.reaction.products}
    transformed = set()  # stationary reactants, and what each turns into (itself if listed, else
    for spec in scenario.reactions:  # the first stationary product, as the micro model decides)
        reaction = spec.reaction
        for r in reaction.reactants:
            if mobile[r]:
                continue
            transformed.add(r)
            stationary_products = [p for p in reaction.products if not mobile[p]]
            if r not in reaction.products and stationary_products:
                transformed.add(stationary_products[0])
    return tuple(n for n in names if not mobile[n] and n in made and n not in transformed)


def carried_species(scenario: Scenario) -> tuple[str, ...]:
    """The stationary species a flight hands on to the next (all but the :func:`markers`)."""
    skip = set(markers(scenario))
    return tuple(s.name for s in scenario.species if not s.mobile and s.name not in skip)


@dataclass(frozen=True)
class FlightState:
    """The state one flight leaves for the next (see the module docstring).

    species : the carried species; fields float64 ``[len(species), *grid shape]`` [mass/length^d];
    cells, lower, upper : the output grid it lives on; mass : element mass m [mass];
    robots : robots that can fly again [1]; elements : the stationary elements (micro) or None,
    with species codes indexing ``all_species``; time : the flight time it was read at [time].
    """

    species: tuple[str, ...]
    fields: np.ndarray
    cells: tuple[int, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    mass: float
    robots: float
    all_species: tuple[str, ...]
    elements: StationaryElements | None = None
    time: float = 0.0

    @classmethod
    def from_result(cls, result: xr.Dataset) -> FlightState:
        """The state at the last output time of ``result`` (any model)."""
        from adrswarm.result import scenario_of

        scenario = scenario_of(result)
        names = tuple(str(s) for s in result["species"].values)
        carried = carried_species(scenario)
        m = float(result.attrs["element_mass"])
        last = result.isel(time=-1)
        mobile = list(scenario.mobile_species)
        robots_mass = float(last["mass"].sel(species=mobile).sum()) if mobile else 0.0
        if "left" in result and mobile:
            robots_mass += float(last["left"].sel(species=mobile).sum())
        if "count" in result and mobile:  # micro: whole elements, exactly
            robots = float(last["count"].sel(species=mobile).sum())
            if "count_left" in result:
                robots += float(last["count_left"].sel(species=mobile).sum())
        else:
            robots = robots_mass / m
        elements = None
        fields = np.stack([last["concentration"].sel(species=s).values for s in carried]) if carried else None
        if "stationary_position" in result:
            position = np.asarray(result["stationary_position"].values, dtype=np.float64)
            codes = np.asarray(result["stationary_species"].values, dtype=np.int8)
            keep = np.isin(codes, [names.index(s) for s in carried])
            elements = StationaryElements(position=position[keep], species=codes[keep])
            fields = _binned(scenario, elements, names, carried, m)
        grid = scenario.grid
        if fields is None:
            fields = np.zeros((0,) + grid.shape)
        return cls(
            species=carried,
            fields=fields,
            cells=tuple(int(c) for c in grid.cells),
            lower=tuple(float(x) for x in grid.lower),
            upper=tuple(float(x) for x in grid.upper),
            mass=m,
            robots=robots,
            all_species=names,
            elements=elements,
            time=float(last["time"]),
        )

    def problems(self, scenario: Scenario) -> list[str]:
        """Every reason this state cannot start a flight of ``scenario`` (empty: it can)."""
        grid = scenario.grid
        p = []
        if tuple(int(c) for c in grid.cells) != self.cells or not (
            np.allclose(grid.lower, self.lower) and np.allclose(grid.upper, self.upper)
        ):
            p.append(
                f"the flight state lives on a {'x'.join(map(str, self.cells))} grid over {list(self.lower)} .. "
                f"{list(self.upper)}, the scenario's is {'x'.join(map(str, grid.cells))} over "
                f"{list(grid.lower)} .. {list(grid.upper)}"
            )
        if tuple(scenario.species_names) != self.all_species:
            p.append(
                f"the flight state has species {', '.join(self.all_species)}, the scenario "
                f"{', '.join(scenario.species_names)} (they must be the same, in the same order)"
            )
        elif carried_species(scenario) != self.species:
            p.append(
                f"the flight state carries {', '.join(self.species)}, the scenario's carried stationary species "
                f"are {', '.join(carried_species(scenario))}"
            )
        return p

    def with_robots(self, robots: float) -> FlightState:
        """The same state with ``robots`` robots available (e.g. after losing some between flights)."""
        if not (np.isfinite(robots) and robots >= 0):
            raise ValueError(f"robots must be a finite number >= 0, got {robots!r}")
        return replace(self, robots=float(robots))

    def start(self, plan: Scenario, n_robots: int | None = None) -> Scenario:
        """The scenario of the next flight: ``plan`` with the carried fields as the initial
        conditions of the carried species, this state's element mass and ``n_robots`` robots
        (default: :attr:`robots` rounded) placed like the plan's robots.

        Raises :class:`ScenarioError` naming every mismatch (grid, species) before any work.
        """
        problems = self.problems(plan)
        n = int(round(self.robots)) if n_robots is None else n_robots
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            problems.append(f"n_robots must be a whole number >= 0, got {n_robots!r}")
        if problems:
            raise ScenarioError(problems)
        data = plan.to_dict()
        carried = set(self.species)
        robots, counted, kept = [], 0, []
        for ic in data["initial"]:
            if plan.motion_of(ic["species"]) is not None:
                robots.append(ic)
                counted += ic.get("count", 0) or 0
            elif ic["species"] not in carried:
                kept.append(ic)
        by_concentration = sum(
            plan.initial_value(plan.initial[i]) * plan._cells_in(plan.initial[i])
            for i, ic in enumerate(plan.initial)
            if plan.motion_of(ic.species) is not None and ic.concentration is not None
        )
        by_concentration *= plan.grid.cell_volume
        if n < counted or (n > counted and by_concentration <= 0):
            raise ScenarioError(
                [
                    f"n_robots ({n}) cannot be placed like the plan's robots ({counted} by count, "
                    f"{'some' if by_concentration > 0 else 'none'} by concentration)"
                ]
            )
        factor = (n - counted) * self.mass / by_concentration if by_concentration > 0 else 0.0
        for ic in robots:
            if ic.get("concentration") is not None:
                ic["concentration"] = float(ic["concentration"]) * factor
        data["initial"] = robots + kept + self._initial_conditions(plan)
        data["population"] = {"mass": self.mass}
        return Scenario.from_dict(data)

    def _initial_conditions(self, plan: Scenario) -> list[dict]:
        """One box per run of equal, non-zero cells along x, for every carried species."""
        grid = plan.grid
        h, lower = np.asarray(grid.spacing), np.asarray(grid.lower)
        out = []
        for s, name in enumerate(self.species):
            field = self.fields[s]
            for index in np.ndindex(field.shape[:-1]):  # every line along x (slower axes fixed)
                line = field[index]
                i = 0
                while i < len(line):
                    value = float(line[i])
                    j = i + 1
                    while j < len(line) and line[j] == line[i]:
                        j += 1
                    if value > 0:
                        cell = (i,) + tuple(reversed(index))  # axis order x, y, z
                        stop = (j,) + tuple(c + 1 for c in reversed(index))
                        out.append(
                            {
                                "species": name,
                                "concentration": value,
                                "region": {
                                    "shape": "rectangle",
                                    "lower": [float(x) for x in lower + h * np.array(cell)],
                                    "upper": [float(x) for x in lower + h * np.array(stop)],
                                },
                            }
                        )
                    i = j
        return out


def _binned(scenario: Scenario, elements: StationaryElements, names, carried, m: float) -> np.ndarray:
    """Concentrations [len(carried), *grid.shape] of the given elements, binned as the micro model bins."""
    from adrswarm.micro.compiled import bin_elements
    from adrswarm.micro.state import grid_arrays

    grid = scenario.grid
    counts = np.zeros((len(names), grid.n_cells), dtype=np.int64)
    d = scenario.dim
    bin_elements(
        np.zeros((0, d)),
        np.zeros(0, np.int8),
        np.zeros(0, np.uint8),
        elements.species,
        elements.position,
        grid_arrays(grid),
        counts,
        np.zeros(len(names), np.int64),
    )
    rows = [counts[names.index(s)] for s in carried]
    return (np.array(rows, dtype=np.float64) * (m / grid.cell_volume)).reshape((len(carried),) + grid.shape)
