"""The :class:`Scenario` itself: its fields, construction (parts checked by pydantic, then every
cross-field rule of :mod:`adrswarm.scenario.rules`), copies, hash and derived views."""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import replace as _replace_dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from adrswarm.atomic import write_text
from adrswarm.environment import Environment, MapSpec, Obstacle, Outline
from adrswarm.environment.checks import build_environment, has_environment
from adrswarm.geometry import Grid
from adrswarm.info import Summarised
from adrswarm.network import CompiledNetwork, compile_network
from adrswarm.options import ModelOptions
from adrswarm.scenario import toml
from adrswarm.scenario.messages import ScenarioError, format_validation_error
from adrswarm.scenario.parts import (
    Disc,
    Domain,
    InitialCondition,
    Motion,
    OutputSpec,
    Population,
    ReactionSpec,
    SpeciesSpec,
    TimeSpec,
    Units,
    _Model,
    with_tables,
)
from adrswarm.scenario.rules import _rate_samples, _semantic_problems
from adrswarm.tables import Table, TableSpec, build_tables


class Scenario(Summarised, _Model):
    """A complete, validated swarm description; see the module docstring."""

    name: str = "scenario"
    description: str = ""
    units: Units = Units()
    domain: Domain
    motions: dict[str, Motion] = {}
    species: list[SpeciesSpec]
    reactions: list[ReactionSpec] = []
    initial: list[InitialCondition] = []
    population: Population
    time: TimeSpec
    output: OutputSpec
    obstacles: list[Obstacle] = []
    outline: Outline | None = None
    map: MapSpec | None = None
    options: ModelOptions = ModelOptions()
    tables: dict[str, TableSpec] = {}
    metadata: dict[str, Any] = {}

    # ---- construction
    def __init__(self, **data):
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ScenarioError(format_validation_error(exc)) from None
        problems = self._bind_tables()
        broken = [f"unknown name {name!r}" for name in self.tables if name not in self.table_data]
        # a field naming a table that is itself refused is reported once, with the table
        problems += [p for p in _semantic_problems(self) if not any(b in p for b in broken)]
        if problems:
            raise ScenarioError(problems)

    def _bind_tables(self) -> list[str]:
        """Build the declared tables (:func:`adrswarm.tables.build_tables`) and give them to the
        motions and reactions, whose expressions read them by name; returns the tables' problems."""
        if not self.tables:
            return []
        lower, upper = self.domain.lower, self.domain.upper
        if len(upper) != len(lower):
            return []  # the domain's own problem is reported; tables are checked once it is right
        tables, problems = build_tables(self.tables, self.units.length, self.units.time, lower, upper, self.time.t_end)
        self.__dict__["table_data"] = tables
        for name, motion in self.motions.items():
            self.motions[name] = with_tables(motion, tables)
        for i, rs in enumerate(self.reactions):
            self.reactions[i] = with_tables(rs, tables)
        return problems

    @cached_property
    def table_data(self) -> dict[str, Table]:
        """The declared tables in the scenario's units, by name (``tables`` holds their specs)."""
        return {}

    def with_tables(self, **tables: Table) -> Scenario:
        """A validated copy with the named tables replaced (or added) by these Tables in the
        scenario's units, e.g. ``s.with_tables(krow=s.table_data["krow"].with_values(v))``."""
        specs = {name: spec.model_dump() for name, spec in self.tables.items()}
        specs.update({name: table.to_spec() for name, table in tables.items()})
        return self.replace(tables=specs)

    @classmethod
    def from_dict(cls, data: dict, source: str | None = None) -> Scenario:
        try:
            return cls(**data)
        except ScenarioError as exc:
            raise ScenarioError(exc.problems, source) from None

    def to_dict(self) -> dict:
        """A plain, TOML-ready dictionary; ``Scenario.from_dict(s.to_dict()) == s``."""
        return toml.drop_none(self.model_dump(mode="json"))

    def to_toml(self, path: str | os.PathLike | None = None) -> str:
        """Write the scenario as TOML (atomically) and return the text. The default macro
        method ("fv") is left unstated, so a file that states it chose it (see
        :func:`load_scenario` on particle_sets); reading the file back gives an equal scenario."""
        text = toml.dumps(toml.without_default_method(self.to_dict()))
        if path is not None:
            write_text(path, text)
        return text

    def replace(self, **changes) -> Scenario:
        """A validated copy with top-level fields replaced (nested tables as dicts or objects)."""
        data = self.model_dump()
        for key, value in changes.items():
            if key not in type(self).model_fields:
                raise ScenarioError([f"{key} is not a scenario field"])
            data[key] = value.model_dump() if isinstance(value, BaseModel) else value
        return Scenario(**data)

    def with_options(self, model: str, **options) -> Scenario:
        """A copy whose ``options.<model>`` has the given entries changed; a dict value changes
        only the keys it names (``fv={"refine": 4}`` keeps the other ``fv`` settings)."""
        current = self.options.model_dump()
        current[model] = _merged(current[model], options)
        return self.replace(options=current)

    @property
    def hash(self) -> str:
        """sha256 of the canonical JSON form: equal scenarios have equal hashes (a table read
        from a file counts by its data, so a changed file changes the hash)."""
        data = self.to_dict()
        files = {name: self.table_data[name].digest for name, spec in self.tables.items() if spec.file is not None}
        if files:
            data["tables_from_files"] = files
        blob = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    # ---- derived views (computed once; a Scenario is frozen)
    @property
    def dim(self) -> int:
        return self.domain.dim

    @property
    def species_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.species)

    @property
    def mobile_species(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.species if s.mobile)

    @cached_property
    def network(self) -> CompiledNetwork:
        reactions = [
            _replace_dataclass(r.reaction, k=bound) if r.reaction.k_expr is not None else r.reaction
            for r, bound in zip(self.reactions, self.rate_bounds)
        ]
        return compile_network(self.species_names, [s.mobile for s in self.species], reactions)

    @cached_property
    def rate_bounds(self) -> tuple[float, ...]:
        """Per reaction, the largest k over the domain and the run [1/time or volume/(mass time)]:
        k itself for a number, the largest sampled value for an expression (see
        :func:`_rate_samples`); NaN where the expression cannot be evaluated."""
        out = []
        for rs in self.reactions:
            expr = rs.reaction.k_expr
            if expr is None:
                out.append(float(rs.reaction.k))
                continue
            _, _, values = _rate_samples(self, expr)
            out.append(float(values.max()) if np.all(np.isfinite(values)) else math.nan)
        return tuple(out)

    @cached_property
    def grid(self) -> Grid:
        return Grid(self.domain.lower, self.domain.upper, self.output.cells)

    @cached_property
    def environment(self) -> Environment:
        """Obstacles, outline and map (:mod:`adrswarm.environment`); empty when none is given."""
        return build_environment(self)

    @property
    def free_cells(self) -> np.ndarray | None:
        """bool [n_cells] (x fastest): output cells whose centre no obstacle blocks; None without
        obstacles, outline or map (every cell is free)."""
        if not has_environment(self):
            return None
        return self.environment.free_centres(self.grid)

    def motion_of(self, species: str) -> Motion | None:
        spec = self.species[self.species_names.index(species)]
        return self.motions[spec.motion] if spec.motion is not None else None

    def diffusion(self) -> np.ndarray:
        """D of every species [n_s] [length^2/time]; 0 for stationary species; for a D that
        varies (docs/model.md 1.2), its largest value over the domain and the run: a bound, what
        the step limits read (a model that solves with it refuses such a D first)."""
        spec = {s.name: s.motion for s in self.species}
        return np.array([self.diffusion_bounds[spec[s]] if spec[s] else 0.0 for s in self.species_names])

    @property
    def varying_diffusion(self) -> list[str]:
        """Names of the motions whose D varies in space or time."""
        return [name for name, motion in self.motions.items() if motion.D_varies]

    @cached_property
    def diffusion_bounds(self) -> dict[str, float]:
        """Per motion, D itself or, for a D that varies, the largest sampled value
        (:func:`_rate_samples`) [length^2/time]."""
        out = {}
        for name, motion in self.motions.items():
            if motion.D_varies:
                out[name] = float(_rate_samples(self, motion.D_expression, every_step=False)[2].max())
            else:
                out[name] = motion.D
        return out

    def output_times(self) -> np.ndarray:
        return self.time.outputs()

    def _cells_in(self, ic: InitialCondition) -> int:
        """Output cells whose centre lies in the initial condition's region, counted in memory
        that does not grow with the grid (validation of a 1e5 x 1e5 grid must not build it)."""
        grid, regions = self.grid, ic.regions
        if self.free_cells is not None:  # only free cells hold elements
            return int(np.count_nonzero(ic.contains(grid.centers()) & self.free_cells))
        boxes = [_cell_box(grid, r) for r in regions]
        if all(_boxes_apart(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1 :]):
            return sum(r.count_cells(grid) for r in regions)
        union = [(min(b[a][0] for b in boxes), max(b[a][1] for b in boxes)) for a in range(grid.dim)]
        if any(stop <= start for start, stop in union):
            return 0
        return sum(int(np.count_nonzero(ic.contains(pts))) for pts in grid.centres_in_box(union))

    @cached_property
    def mass(self) -> float:
        """Element mass m [mass]; docs/model.md 5.4."""
        if self.population.mass is not None:
            return float(self.population.mass)
        robot_mass, counted = 0.0, 0
        for ic in self.initial:
            if self.motion_of(ic.species) is None:
                continue
            if ic.concentration is not None:
                robot_mass += ic.concentration * self._cells_in(ic) * self.grid.cell_volume
            else:
                counted += ic.count
        return robot_mass / (self.population.n_robots - counted)

    def initial_value(self, ic: InitialCondition) -> float:
        """The concentration an initial condition sets inside its region [mass/length^d]."""
        if ic.concentration is not None:
            return float(ic.concentration)
        return self.mass * ic.count / (self.grid.cell_volume * self._cells_in(ic))

    def initial_concentration(self, points: np.ndarray | None = None) -> np.ndarray:
        """Initial concentrations [n_s, n_points] at points [n_points, d] (default: the output
        grid's cell centres, then shape ``[n_s, *grid.shape]``)."""
        on_grid = points is None
        pts = self.grid.centers() if on_grid else np.atleast_2d(points)
        out = np.zeros((len(self.species), len(pts)))
        names = self.species_names
        for ic in self.initial:
            out[names.index(ic.species)] += np.where(ic.contains(pts), self.initial_value(ic), 0.0)
        if has_environment(self):  # nothing starts in an obstacle
            out *= (self.free_cells if on_grid else ~self.environment.blocked(pts))[None, :]
        return out.reshape((len(names),) + self.grid.shape) if on_grid else out

    def initial_counts(self) -> np.ndarray:
        """Elements per output cell (docs/model.md 2.5): int64 ``[n_s, *grid.shape]``.

        Each cell gets ``x V_c / m`` rounded, except that rounding is done by largest remainder
        so each species' total is its exact total rounded (1e4 robots give 10 000 robots, not the
        10 002 that cell-by-cell rounding of 1666.67 per hive cell would give).
        """
        exact = self.initial_concentration() * self.grid.cell_volume / self.mass
        flat = exact.reshape(len(exact), -1)
        counts = np.floor(flat + 1e-9).astype(np.int64)
        for s in range(len(flat)):
            missing = int(np.rint(flat[s].sum())) - int(counts[s].sum())
            if missing > 0:
                order = np.argsort(-(flat[s] - counts[s]), kind="stable")
                counts[s, order[:missing]] += 1
        return counts.reshape(exact.shape)

    def summary(self) -> str:
        """A few lines for people (``adrswarm validate``, the repr): domain, species, robots, time."""
        robots = f"{self.population.n_robots} robots" if self.population.n_robots is not None else "robots by mass"
        lines = [
            f"scenario {self.name!r}: {self.dim}-D box {list(self.domain.lower)} .. "
            f"{list(self.domain.upper)} [{self.units.length}]",
            f"  species: {', '.join(self.species_names)} (mobile: {', '.join(self.mobile_species)})",
            f"  {robots}, element mass m = {self.mass:.6g}; reactions: {len(self.reactions)}",
            f"  t = 0 .. {self.time.t_end:g} {self.units.time}, dt = {self.time.dt:g}, "
            f"{len(self.output_times())} output times; grid {'x'.join(map(str, self.output.cells))}",
        ]
        return "\n".join(lines)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario TOML file; raises :class:`ScenarioError` listing all problems.
    A table's relative ``file`` is read from the TOML file's folder (and kept absolute)."""
    data = toml.read(path)
    toml.warn_ignored_particle_sets(data, path)
    tables = data.get("tables")
    if isinstance(tables, dict):
        folder = Path(path).resolve().parent
        for spec in tables.values():
            if isinstance(spec, dict) and isinstance(spec.get("file"), str) and not Path(spec["file"]).is_absolute():
                spec["file"] = str(folder / spec["file"])
    return Scenario.from_dict(data, source=str(path))


def _merged(base: dict, changes: dict) -> dict:
    """``base`` with ``changes`` applied, nested dicts merged key by key."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def _cell_box(grid: Grid, region) -> list[tuple[int, int]]:
    """Index ranges ``[(start, stop)]`` per axis of the cells a region may hold (one spare cell
    on each side of a ball's box, where rounding could put a centre)."""
    lo, hi = region.bounds()
    spare = 1 if isinstance(region, Disc) else 0
    box = []
    for a in range(grid.dim):
        start, stop = grid.axis_range(a, float(lo[a]), float(hi[a]))
        box.append((max(start - spare, 0), min(stop + spare, grid.cells[a])))
    return box


def _boxes_apart(a, b) -> bool:
    return any(sa[1] <= sb[0] or sb[1] <= sa[0] for sa, sb in zip(a, b))
