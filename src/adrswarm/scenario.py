r"""The Scenario: everything a user states about a swarm, as inert, validated, serialisable data.

A scenario is read from TOML (:func:`load_scenario`), built in Python (``Scenario(...)`` or
:meth:`Scenario.from_dict`) or taken from :mod:`adrswarm.scenarios`; it is checked completely
before any model runs, and every problem is reported at once with its location, e.g.
``reactions[3].k must be >= 0, got -1.0``. Running a model never changes a scenario.

Units are the scenario's own (``units.length``, ``units.time``): concentrations are mass per
``length^d``, with the element mass ``m`` of docs/model.md 5.4.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import tomllib
from dataclasses import replace as _replace_dataclass
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from adrswarm.atomic import write_text
from adrswarm.environment import Environment, MapSpec, Obstacle, Outline
from adrswarm.environment.checks import build_environment, environment_problems, has_environment
from adrswarm.expression import Expression, ExpressionError
from adrswarm.geometry import AXES, Grid, in_disc, in_rectangle
from adrswarm.info import Summarised
from adrswarm.motion import VelocityField
from adrswarm.network import CompiledNetwork, NetworkError, Reaction, compile_network
from adrswarm.options import ModelOptions
from adrswarm.options.types import MAX_COUNT, Real, Whole

__all__ = [
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "Domain",
    "Rectangle",
    "Disc",
    "Motion",
    "SpeciesSpec",
    "ReactionSpec",
    "InitialCondition",
    "Population",
    "TimeSpec",
    "OutputSpec",
]

BoundaryKind = Literal["open", "reflecting", "periodic"]
_NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
_MAX_EQUATION = 1000  # characters of a reaction equation

#: Bounds that keep validation itself cheap (no allocation grows with them); the resource
#: estimate (:mod:`adrswarm.resources`) refuses far smaller runs unless told to go ahead.
MAX_OUTPUT_TIMES = 10**6
MAX_OUTPUT_CELLS = 10**12
MAX_STEPS = 10**15  # t_end / dt: step numbers stay exact integers in float64
# k x^order t_end at the largest initial concentration: beyond it no float64 integrator resolves
# the reaction (its time scale is 1e-15 of the run) and rates near the float64 limit overflow.
_MAX_REACTION_EVENTS = 1e15


class ScenarioError(ValueError):
    """A scenario that breaks one or more rules; ``problems`` lists each as one line."""

    def __init__(self, problems: list[str], source: str | None = None):
        self.problems = list(problems)
        self.source = source
        head = f"{source}: " if source else ""
        n = len(self.problems)
        super().__init__(f"{head}{n} problem{'s' if n != 1 else ''} in scenario:\n  " + "\n  ".join(self.problems))


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --------------------------------------------------------------------------- geometry specs
class Domain(_Model):
    """The box ``[lower, upper]`` in 1, 2 or 3 D and its boundary kind per axis side.

    boundary : one kind for every side, or one per axis (both sides), or ``[lo, hi]`` per axis;
        kinds are ``open`` (elements leave and stop interacting), ``reflecting``, ``periodic``.
    """

    lower: tuple[Real, ...] = Field(min_length=1, max_length=3)
    upper: tuple[Real, ...] = Field(min_length=1, max_length=3)
    boundary: BoundaryKind | list[BoundaryKind | tuple[BoundaryKind, BoundaryKind]] = "open"

    @property
    def dim(self) -> int:
        return len(self.lower)

    @property
    def volume(self) -> float:
        return float(np.prod(np.subtract(self.upper, self.lower)))

    def boundaries(self) -> tuple[tuple[str, str], ...]:
        """Boundary kind per axis as ``(low side, high side)``."""
        b = self.boundary
        if isinstance(b, str):
            return tuple((b, b) for _ in range(self.dim))
        return tuple((s, s) if isinstance(s, str) else tuple(s) for s in b)


class Rectangle(_Model):
    """A half-open box ``[lower, upper)`` (an interval in 1-D)."""

    shape: Literal["rectangle"] = "rectangle"
    lower: tuple[Real, ...] = Field(min_length=1, max_length=3)
    upper: tuple[Real, ...] = Field(min_length=1, max_length=3)

    def contains(self, points: np.ndarray) -> np.ndarray:
        return in_rectangle(points, self.lower, self.upper)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.lower), np.asarray(self.upper)

    def count_cells(self, grid: Grid) -> int:
        """Output cells whose centre lies inside, counted without building the centres."""
        return grid.count_in_rectangle(self.lower, self.upper)


class Disc(_Model):
    """An open ball ``|q - center| < radius`` (an interval in 1-D, a sphere in 3-D)."""

    shape: Literal["disc"] = "disc"
    center: tuple[Real, ...] = Field(min_length=1, max_length=3)
    radius: Real = Field(gt=0)

    def contains(self, points: np.ndarray) -> np.ndarray:
        return in_disc(points, self.center, self.radius)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.center)
        return c - self.radius, c + self.radius

    def count_cells(self, grid: Grid) -> int:
        """Output cells whose centre lies inside, counted without building the centres."""
        return grid.count_in_disc(self.center, self.radius)


Region = Annotated[Rectangle | Disc, Field(discriminator="shape")]


# --------------------------------------------------------------------------- swarm specs
class Motion(_Model):
    """A motion shared by one or more species: drift ``v(q, t)`` and ``D = D_inh + D_act``.

    velocity : per axis, a number [length/time] or an expression of x, y, z, t.
    D_inh : inherent noise of the robots [length^2/time]; D_act : noise the controller adds.
    """

    velocity: tuple[Real | str, ...] = Field(min_length=1, max_length=3)
    D_inh: Real = Field(0.0, ge=0)
    D_act: Real = Field(0.0, ge=0)

    @property
    def D(self) -> float:
        return self.D_inh + self.D_act

    @cached_property
    def field(self) -> VelocityField:
        return VelocityField.from_spec(self.velocity)


class SpeciesSpec(_Model):
    """A species: a robot task (``motion`` names an entry of ``motions``) or, with no motion, a
    stationary object type (flower) or marker (``W``)."""

    name: str = Field(pattern=_NAME_PATTERN)
    motion: str | None = None
    description: str = ""

    @property
    def mobile(self) -> bool:
        return self.motion is not None


class ReactionSpec(_Model):
    """A task switch written as a reaction, ``"B2 + U1 -> B3 + P1"``, with rate constant k.

    k : a number >= 0, or an expression of x, y, z, t (a string, e.g. ``"2.0 * (y < 20)"``)
        that must be finite and >= 0 over the domain and the run.
    """

    equation: str = Field(max_length=_MAX_EQUATION)
    k: Annotated[Real, Field(ge=0)] | str

    @cached_property
    def reaction(self) -> Reaction:
        """The parsed reaction; a rate expression's bound ``k`` is NaN here (see Scenario.network)."""
        return Reaction.parse(self.equation, self.k)


class InitialCondition(_Model):
    """Initial elements of one species in one region (or a union of regions).

    Give exactly one of ``concentration`` [mass/length^d], set at every output cell (and SPH
    particle) whose centre lies in the region, or ``count`` [elements], spread evenly over the
    region's output cells as ``m count / (V_c G)`` (docs/model.md 5.4).
    """

    species: str
    region: Region | list[Region]
    concentration: Real | None = Field(None, ge=0)
    count: Whole | None = Field(None, ge=0, le=MAX_COUNT)

    @property
    def regions(self) -> list[Rectangle | Disc]:
        return self.region if isinstance(self.region, list) else [self.region]

    def contains(self, points: np.ndarray) -> np.ndarray:
        mask = np.zeros(len(np.atleast_2d(points)), dtype=bool)
        for region in self.regions:
            mask |= region.contains(points)
        return mask


class Population(_Model):
    """Fixes the element mass ``m``: either the number of robots placed by concentration
    (``m = initial robot mass / n_robots``, docs/model.md 5.4) or ``mass`` directly."""

    n_robots: Whole | None = Field(None, ge=1, le=MAX_COUNT)
    mass: Real | None = Field(None, gt=0)


class TimeSpec(_Model):
    """Time step, end time and output times [time]."""

    dt: Real = Field(gt=0)
    t_end: Real = Field(gt=0)
    output_times: tuple[Real, ...] | None = Field(None, min_length=1, max_length=MAX_OUTPUT_TIMES)
    output_every: Real | None = Field(None, gt=0)

    @property
    def n_outputs(self) -> float:
        """How many output times :meth:`outputs` gives, computed without building them
        (``inf`` when ``t_end / output_every`` overflows)."""
        if self.output_times is not None:
            return len(self.output_times)
        if self.output_every is not None:
            ratio = self.t_end / self.output_every
            if not math.isfinite(ratio):
                return math.inf
            n = math.floor(ratio + 1e-9)
            return n + 1 if math.isclose(self.output_every * n, self.t_end) else n + 2
        return 2

    def outputs(self) -> np.ndarray:
        """The output times [n_out], sorted; default: ``0`` and ``t_end``."""
        if self.output_times is not None:
            return np.asarray(self.output_times, dtype=np.float64)
        if self.output_every is not None:
            n = int(math.floor(self.t_end / self.output_every + 1e-9))
            times = self.output_every * np.arange(n + 1)
            if math.isclose(times[-1], self.t_end):
                times[-1] = self.t_end  # 3 * 0.2 is 0.6000000000000001: end exactly at t_end
            else:
                times = np.append(times, self.t_end)
            return times
        return np.array([0.0, self.t_end])

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))


class OutputSpec(_Model):
    """The output grid: ``cells`` per axis over the domain (x, y, z order)."""

    cells: tuple[Annotated[Whole, Field(ge=1)], ...] = Field(min_length=1, max_length=3)


class Units(_Model):
    length: str = "m"
    time: str = "s"


# --------------------------------------------------------------------------- the scenario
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
    metadata: dict[str, Any] = {}

    # ---- construction
    def __init__(self, **data):
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ScenarioError(format_validation_error(exc)) from None
        problems = _semantic_problems(self)
        if problems:
            raise ScenarioError(problems)

    @classmethod
    def from_dict(cls, data: dict, source: str | None = None) -> Scenario:
        try:
            return cls(**data)
        except ScenarioError as exc:
            raise ScenarioError(exc.problems, source) from None

    def to_dict(self) -> dict:
        """A plain, TOML-ready dictionary; ``Scenario.from_dict(s.to_dict()) == s``."""
        return _drop_none(self.model_dump(mode="json"))

    def to_toml(self, path: str | os.PathLike | None = None) -> str:
        """Write the scenario as TOML (atomically) and return the text."""
        text = _compact_arrays(tomli_w.dumps(self.to_dict()))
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
        """sha256 of the canonical JSON form: equal scenarios have equal hashes."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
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
        """D of every species [n_s] [length^2/time]; 0 for stationary species."""
        return np.array([(self.motion_of(s).D if self.motion_of(s) else 0.0) for s in self.species_names])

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
        grid's cell centres, then shape [n_s, *grid.shape])."""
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
        """Elements per output cell (docs/model.md 2.5): int64 [n_s, *grid.shape].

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
    """Read and validate a scenario TOML file; raises :class:`ScenarioError` listing all problems."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError([f"file not found: {path}"], str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"not valid TOML: {exc}"], str(path)) from None
    if isinstance(data.get("map"), dict) and isinstance(data["map"].get("file"), str):
        # a map file is named relative to the scenario file
        data["map"]["file"] = str(path.parent / data["map"]["file"])
    return Scenario.from_dict(data, source=str(path))


# --------------------------------------------------------------------------- validation helpers
_SCALAR_ARRAY = re.compile(r"\[\n((?:[ ]+[^\[\]{}\n]+,\n)+)[ ]*\]")


def _compact_arrays(text: str) -> str:
    """Put arrays of scalars on one line (tomli_w writes one item per line)."""
    return _SCALAR_ARRAY.sub(
        lambda m: "[" + ", ".join(i.strip().rstrip(",") for i in m.group(1).splitlines()) + "]", text
    )


def _drop_none(value):
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


def _loc(parts) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        elif p in ("rectangle", "disc", "str", "float", "int", "list[...]", "tuple[...]"):
            continue  # pydantic's union branch labels: noise for the reader
        elif str(p).startswith(("list[", "tuple[", "literal[", "function-", "tagged-union[")):
            continue
        else:
            out += f".{p}" if out else str(p)
    return out


# pydantic error types -> our one message format: "<location> <rule>, got <value>".
_MESSAGES = {
    "greater_than_equal": "{loc} must be >= {ge}, got {got}",
    "greater_than": "{loc} must be > {gt}, got {got}",
    "less_than_equal": "{loc} must be <= {le}, got {got}",
    "less_than": "{loc} must be < {lt}, got {got}",
    "extra_forbidden": "{loc} is not a known key",
    "missing": "{loc} is required but missing",
    "too_short": "{loc} must have at least {min_length} entries, got {got}",
    "too_long": "{loc} must have at most {max_length} entries, got {actual_length}",
    "string_pattern_mismatch": "{loc} must be a name of letters, digits and _ (not starting with a digit), got {got}",
    "literal_error": "{loc} must be one of {expected}, got {got}",
    "union_tag_invalid": "{loc}.shape must be 'rectangle' or 'disc', got {tag!r}",
    "union_tag_not_found": "{loc} needs a shape ('rectangle' or 'disc')",
    "finite_number": "{loc} must be a finite number, got {got}",
    "int_from_float": "{loc} must be a whole number, got {got}",
    "int_parsing_size": "{loc} must be a whole number of at most 18 digits, got {got}",
    "string_too_long": "{loc} must have at most {max_length} characters, got {length}",
}

_BOUNDS = ("greater_than_equal", "greater_than", "less_than_equal", "less_than")

# "wrong type" errors: what each says the value must be. A field with several allowed types
# (a number or an expression) reports one such error per type; they are merged into one line.
_TYPES = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "a whole number",
    "int_parsing": "a whole number",
    "string_type": "a string",
    "list_type": "a list",
    "tuple_type": "a list",
    "dict_type": "a table",
    "model_type": "a table",
    "model_attributes_type": "a table",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
}


def _got(value) -> str:
    """The offending value in a message: plain numbers, short text (one line)."""
    if isinstance(value, (np.floating, np.integer)) and not isinstance(value, np.bool_):
        value = value.item()
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _num(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) else repr(value)


def format_validation_error(exc: ValidationError) -> list[str]:
    problems: list[str] = []
    seen: set[str] = set()
    errors = exc.errors(include_url=False)
    # A field that may be "one item or a list" reports a failure for both forms: keep the
    # item's, which says what is wrong, and drop "should be a valid list".
    item_locs = {_loc(e["loc"]) for e in errors if e["type"] != "list_type"}
    specific = {_loc(e["loc"]) for e in errors if e["type"] not in _TYPES}
    wanted: dict[str, list[str]] = {}
    for err in errors:
        loc = _loc(err["loc"])
        if err["type"] == "list_type" and any(other.startswith(loc) for other in item_locs):
            continue
        if err["type"] in _TYPES:
            if loc not in specific:  # else another branch of the union says what is wrong
                wanted.setdefault(loc, [])
                if _TYPES[err["type"]] not in wanted[loc]:
                    wanted[loc].append(_TYPES[err["type"]])
                    if len(wanted[loc]) == 1:
                        problems.append((loc, err.get("input")))
            continue
        got = err.get("input")
        fields = {k: _num(v) if isinstance(v, (int, float)) else v for k, v in err.get("ctx", {}).items()}
        template = _MESSAGES.get(err["type"])
        if err["type"] in ("too_short", "too_long") and fields.get("max_length") == "3":
            template = "{loc} must have between 1 and 3 entries (one per axis), got {got}"
        if template is not None:
            msg = template.format(loc=loc, got=_got(got), length=len(got) if isinstance(got, str) else "?", **fields)
            if isinstance(got, float) and not math.isfinite(got) and err["type"] in _BOUNDS:
                msg = msg.replace(" must be ", " must be a finite number ", 1)  # nan fails the bound first
        elif err["type"] == "value_error":
            msg = f"{loc} {err['msg'].removeprefix('Value error, ')}"
        else:
            msg = f"{loc}: {err['msg'].lower()}" + (f", got {_got(got)}" if not isinstance(got, dict) else "")
        if msg not in seen:
            seen.add(msg)
            problems.append(msg)
    out = []
    for item in problems:
        if isinstance(item, tuple):
            loc, got = item
            item = f"{loc} must be {' or '.join(wanted[loc])}, got {_got(got)}"
        out.append(item)
    return out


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


def _fmt(value) -> str:
    """A number as Python prints it (``50.0``, ``0.1``, ``inf``), never ``np.float64(50.0)``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        return repr(value)
    return repr(float(value)) if isinstance(value, (float, np.floating)) else str(int(value))


def _vec(values) -> str:
    return "[" + ", ".join(_fmt(v) for v in values) + "]"


def _dimension_problem(where: str, vector, dim: int) -> str | None:
    if len(vector) != dim:
        return f"{where} must have {dim} component(s) (the domain is {dim}-D), got {len(vector)}"
    return None


def _sample_points(s: Scenario) -> np.ndarray:
    """Where velocity expressions are checked, float64 [n, d] [length]: a lattice over the closed
    domain (its corners included) and the output cell centres (every one on a small grid, an even
    selection along each axis on a large one), so the checks never build a large grid."""
    d = s.dim
    per_axis = {1: 257, 2: 65, 3: 17}[d]
    axes = []
    for a in range(d):
        lattice = np.linspace(s.domain.lower[a], s.domain.upper[a], per_axis)
        n = s.output.cells[a]
        picks = np.unique(np.linspace(0, n - 1, min(n, per_axis)).round().astype(np.int64))
        axes.append(np.union1d(lattice, s.grid.axis_centre(a, picks)))
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def _not_finite_at(expr, points: np.ndarray, times) -> tuple[np.ndarray, float] | None:
    """The first sampled point and time where ``expr`` is not finite, or None.

    A local stand-in for the expression module's own finiteness check: evaluation may raise on
    some folded constants, which counts as not finite."""
    for t in times:
        try:
            values = expr(points, float(t))
        except (ArithmeticError, ValueError, TypeError, RecursionError):
            return points[0], float(t)
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            return points[bad[0]], float(t)
    return None


def _velocity_problems(s: Scenario, name: str, motion: Motion) -> list[str]:
    """A motion's velocity: parseable, of the domain's coordinates, and finite (with its
    divergence, which the macro model uses) over the whole domain and the whole run."""
    d, where = s.dim, f"motions.{name}.velocity"
    out, exprs = [], []
    for a, comp in enumerate(motion.velocity):
        try:
            expr = VelocityField.from_spec([comp]).components[0]
        except (ExpressionError, ArithmeticError, RecursionError, TypeError) as exc:
            out.append(f"{where}[{a}]: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
            continue
        bad = expr.variables() - set(AXES[:d]) - {"t"}
        if bad:
            out.append(f"{where}[{a}] uses {', '.join(sorted(bad))}, not a coordinate of a {d}-D domain")
        elif expr.is_constant and not math.isfinite(expr.constant):
            out.append(f"{where}[{a}] must be finite, got {comp!r} = {_fmt(expr.constant)}")
        else:
            exprs.append((a, comp, expr))
    if out or all(expr.is_constant for _, _, expr in exprs):
        return out
    points = _sample_points(s)
    times = np.linspace(0.0, s.time.t_end, 9)
    for a, comp, expr in exprs:
        at = None if expr.is_constant else _not_finite_at(expr, points, times if "t" in expr.variables() else [0.0])
        if at is not None:
            q, t = at
            out.append(
                f"{where}[{a}] = {comp!r} must be finite everywhere in the domain during the run, but is not "
                f"at ({', '.join(AXES[:d])}) = ({', '.join(_fmt(c) for c in q)}), t = {_fmt(t)}"
            )
    if not out and len(exprs) == d:
        try:
            div = motion.field.divergence_expression()
        except (ExpressionError, ArithmeticError, RecursionError, TypeError):
            div = None
        at = (points[0], 0.0) if div is None else _not_finite_at(div, points, times)
        if at is not None:
            q, t = at
            out.append(
                f"{where}: the divergence of {list(motion.velocity)!r} must be finite everywhere in the domain "
                f"during the run, but is not at ({', '.join(AXES[:d])}) = ({', '.join(_fmt(c) for c in q)}), "
                f"t = {_fmt(t)}"
            )
    return out


def _rate_samples(s: Scenario, expr: Expression) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where and when a rate expression is checked and bounded: the velocity lattice
    (:func:`_sample_points`, [n, d]), times [n_t] (257 over [0, t_end], the output times and, for
    up to 4096 steps, every step's start and middle; only t = 0 if k does not read t), and the
    values there [n_t, n]."""
    points = _sample_points(s)
    if "t" in expr.variables():
        t_end, dt = s.time.t_end, s.time.dt
        extra = [s.output_times()]
        if s.time.n_steps <= 4096:
            extra.append(dt * np.arange(0.0, s.time.n_steps + 0.5, 0.5))
        times = np.unique(np.concatenate([np.linspace(0.0, t_end, 257), *extra]))
    else:
        times = np.zeros(1)
    values = np.empty((len(times), len(points)))
    for j, t in enumerate(times):
        values[j] = expr(points, float(t))
    return points, times, values


def _rate_problems(s: Scenario, i: int, rs: ReactionSpec) -> list[str]:
    """A rate given as an expression: parseable, of the domain's coordinates and t, finite and
    >= 0 over the whole domain and the whole run."""
    where, d = f"reactions[{i}].k", s.dim
    try:
        expr = Expression.parse(rs.k)
    except ExpressionError as exc:
        return [f"{where}: {str(exc).splitlines()[0]}"]
    bad = expr.variables() - set(AXES[:d]) - {"t"}
    if bad:
        return [f"{where} = {rs.k!r} uses {', '.join(sorted(bad))}, not a coordinate of a {d}-D domain (or t)"]
    if expr.is_constant:
        value = expr.constant
        return [] if value >= 0 else [f"{where} = {rs.k!r} must be >= 0, got {_fmt(value)}"]
    points, times, values = _rate_samples(s, expr)
    names = ", ".join(AXES[:d])
    for test, what in ((~np.isfinite(values), "finite"), (values < 0, ">= 0")):
        if np.any(test):
            j, n = np.unravel_index(int(np.argmax(test)), test.shape)
            q = points[n]
            return [
                f"{where} = {rs.k!r} must be {what} everywhere in the domain {_vec(s.domain.lower)} .. "
                f"{_vec(s.domain.upper)} during the run [0, {_fmt(s.time.t_end)}], but is {_fmt(values[j, n])} at "
                f"({names}) = ({', '.join(_fmt(c) for c in q)}), t = {_fmt(times[j])}"
            ]
    return []


def _time_problems(t: TimeSpec) -> list[str]:
    p = []
    ratio = t.t_end / t.dt
    if t.dt > t.t_end:
        p.append(f"time.dt must be <= time.t_end ({_fmt(t.t_end)}), got {_fmt(t.dt)}")
    elif not ratio <= MAX_STEPS:
        p.append(
            f"time.t_end / time.dt must be at most {MAX_STEPS:.0e} steps, got {_fmt(t.t_end)} / {_fmt(t.dt)} "
            f"= {ratio:.3g} steps"
        )
    elif abs(ratio - round(ratio)) > 1e-6:
        p.append(f"time.t_end ({_fmt(t.t_end)}) must be a whole number of steps of time.dt ({_fmt(t.dt)})")
    if t.output_times is not None:
        if t.output_every is not None:
            p.append("time: give output_times or output_every, not both")
        for j, value in enumerate(t.output_times):
            if not 0 <= value <= t.t_end * (1 + 1e-12):
                p.append(f"time.output_times[{j}] must lie in [0, t_end = {_fmt(t.t_end)}], got {_fmt(value)}")
        if list(t.output_times) != sorted(t.output_times):
            p.append("time.output_times must be in increasing order")
        if len(set(t.output_times)) != len(t.output_times):
            p.append("time.output_times must not repeat a time")
    elif t.output_every is not None and not t.n_outputs <= MAX_OUTPUT_TIMES:
        p.append(
            f"time.output_every = {_fmt(t.output_every)} gives {t.n_outputs:.3g} output times over t_end = "
            f"{_fmt(t.t_end)}; at most {MAX_OUTPUT_TIMES:.0e} are allowed (make output_every larger)"
        )
    return p


def _reaction_problems(s: Scenario, names: dict[str, int], sampled: bool) -> list[str]:
    """Each equation parses and names known species; a rate expression is valid (checked on
    the domain and run when ``sampled``, i.e. they are valid themselves); no reaction is stated
    twice (the rates of two copies would add up silently: state one reaction with the summed k
    instead)."""
    p: list[str] = []
    first: dict[tuple, int] = {}
    for i, rs in enumerate(s.reactions):
        if isinstance(rs.k, str):
            if q := _rate_problems(s, i, rs) if sampled else _rate_problems_unsampled(s, i, rs):
                p += q
                continue
        try:
            reaction = rs.reaction
        except NetworkError as exc:
            p.append(f"reactions[{i}].equation: {exc}")
            continue
        for sp in sorted(set(reaction.reactants + reaction.products)):
            if sp not in names:
                p.append(f"reactions[{i}].equation names unknown species {sp!r}")
        key = (tuple(sorted(reaction.reactants)), tuple(sorted(reaction.products)))
        if key in first:
            j = first[key]
            p.append(
                f"reactions[{i}].equation {rs.equation!r} repeats reactions[{j}] ({s.reactions[j].equation!r}); "
                f"state it once with the summed rate constant (k = {_summed(s.reactions[j].k, rs.k)})"
            )
        else:
            first[key] = i
    return p


def _rate_problems_unsampled(s: Scenario, i: int, rs: ReactionSpec) -> list[str]:
    try:
        Expression.parse(rs.k)
    except ExpressionError as exc:
        return [f"reactions[{i}].k: {str(exc).splitlines()[0]}"]
    return []


def _summed(a: float | str, b: float | str) -> str:
    if isinstance(a, str) or isinstance(b, str):
        return repr(f"({a}) + ({b})")
    return _fmt(a + b)


def _semantic_problems(s: Scenario) -> list[str]:
    """Every cross-field rule; returns one message per broken rule."""
    p: list[str] = []
    d = s.domain.dim
    lower, upper = np.asarray(s.domain.lower), np.asarray(s.domain.upper)
    if len(s.domain.upper) != d:
        p.append(_dimension_problem("domain.upper", s.domain.upper, d))
        return p
    for a in range(d):
        if not lower[a] < upper[a]:
            p.append(f"domain.lower[{a}] must be < domain.upper[{a}], got {_fmt(lower[a])} >= {_fmt(upper[a])}")
    if not isinstance(s.domain.boundary, str) and len(s.domain.boundary) != d:
        p.append(_dimension_problem("domain.boundary", s.domain.boundary, d))
    else:
        for a, (lo, hi) in enumerate(s.domain.boundaries()):
            if (lo == "periodic") != (hi == "periodic"):
                p.append(f"domain.boundary[{a}]: periodic must apply to both sides of axis {AXES[a]}")
    if (q := _dimension_problem("output.cells", s.output.cells, d)) is not None:
        p.append(q)
    elif not p:
        n_cells = math.prod(s.output.cells)
        with np.errstate(all="ignore"):
            volume, cell_volume = s.domain.volume, s.grid.cell_volume
        if n_cells > MAX_OUTPUT_CELLS:
            p.append(f"output.cells = {list(s.output.cells)} gives {n_cells:.3g} cells; at most {MAX_OUTPUT_CELLS:.0e}")
        elif not (math.isfinite(volume) and cell_volume > 0 and math.isfinite(cell_volume)):
            p.append(
                f"domain {_vec(lower)} .. {_vec(upper)} with output.cells = {list(s.output.cells)}: the domain "
                f"and cell volumes must be finite and positive in float64, got {volume:.3g} and {cell_volume:.3g}"
            )
    grid_ok = not p
    if grid_ok and (q := _time_problems(s.time)):
        p += q
    time_ok = not p

    for name, motion in s.motions.items():
        if (q := _dimension_problem(f"motions.{name}.velocity", motion.velocity, d)) is not None:
            p.append(q)
        elif grid_ok and time_ok:
            p += _velocity_problems(s, name, motion)

    names: dict[str, int] = {}
    for i, sp in enumerate(s.species):
        if sp.name in names:
            p.append(f"species[{i}].name {sp.name!r} duplicates species[{names[sp.name]}]")
        else:
            names[sp.name] = i
        if sp.motion is not None and sp.motion not in s.motions:
            p.append(f"species[{i}].motion {sp.motion!r} is not defined in motions ({', '.join(s.motions) or 'none'})")
    if not s.species:
        p.append("species must list at least one species")

    p += _reaction_problems(s, names, grid_ok and time_ok)
    if grid_ok:  # before anything reads the free cells
        p += environment_problems(s)

    for i, ic in enumerate(s.initial):
        where = f"initial[{i}]"
        if ic.species not in names:
            p.append(f"{where}.species {ic.species!r} is not a declared species")
        if (ic.concentration is None) == (ic.count is None):
            p.append(f"{where} must give exactly one of concentration or count")
        for j, region in enumerate(ic.regions):
            rw = f"{where}.region" + (f"[{j}]" if isinstance(ic.region, list) else "")
            vec = region.lower if isinstance(region, Rectangle) else region.center
            if (q := _dimension_problem(rw, vec, d)) is not None:
                p.append(q)
                continue
            if isinstance(region, Rectangle):
                if len(region.upper) != d:
                    p.append(_dimension_problem(f"{rw}.upper", region.upper, d))
                    continue
                if np.any(np.asarray(region.lower) >= np.asarray(region.upper)):
                    p.append(
                        f"{rw}.lower must be < upper on every axis, got {_vec(region.lower)} and {_vec(region.upper)}"
                    )
            with np.errstate(all="ignore"):
                lo, hi = region.bounds()
                tol = 1e-9 * (upper - lower)
            finite = np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
            if not finite or np.any(lo < lower - tol) or np.any(hi > upper + tol):
                p.append(f"{rw} reaches outside the domain {_vec(lower)} .. {_vec(upper)}")
        if not p and ic.count is not None and s._cells_in(ic) == 0:
            p.append(f"{where}.region contains no output cell centre, so its {ic.count} elements have nowhere to go")

    pop = s.population
    if (pop.n_robots is None) == (pop.mass is None):
        p.append("population must give exactly one of n_robots or mass")
    elif pop.n_robots is not None and not p:
        counted = sum(ic.count for ic in s.initial if ic.count is not None and s.motion_of(ic.species))
        robot_ics = [ic for ic in s.initial if ic.concentration is not None and s.motion_of(ic.species)]
        if pop.n_robots - counted <= 0:
            p.append(f"population.n_robots ({pop.n_robots}) must exceed the robots placed by count ({counted})")
        elif not robot_ics or s.mass <= 0:
            p.append(
                "population.n_robots needs a mobile species with a positive initial concentration "
                "to fix the element mass"
            )
    if not p:
        p += _magnitude_problems(s)
    return [q for q in p if q]


def _magnitude_problems(s: Scenario) -> list[str]:
    """Values each finite alone whose products are not: the element mass, the concentrations a
    count sets, and the fastest reaction's rate over the run (which must stay a float64)."""
    p = []
    with np.errstate(all="ignore"):
        mass = s.mass
        if not (math.isfinite(mass) and mass > 0):
            if s.population.mass is not None:
                return [f"population.mass must be finite and positive in float64, got {mass:.3g}"]
            feeds = [
                f"initial[{i}]"
                for i, ic in enumerate(s.initial)
                if ic.concentration is not None and s.motion_of(ic.species)
            ]
            return [
                f"the element mass m = robot mass of {', '.join(feeds)} / population.n_robots must be finite and "
                f"positive in float64, got {mass:.3g}"
            ]
        top = 0.0
        for i, ic in enumerate(s.initial):
            value = s.initial_value(ic)
            if not math.isfinite(value):
                p.append(f"initial[{i}] sets a concentration that overflows float64 ({value:.3g})")
            top = max(top, value)
        if p:
            return p
        for i, (rs, k) in enumerate(zip(s.reactions, s.rate_bounds)):
            order = len(rs.reaction.reactants)
            # rate k x^order and its integral over the run, at the largest initial concentration
            rate = k * top**order
            if not math.isfinite(rate * s.time.t_end * max(top, 1.0)) or rate * s.time.t_end > _MAX_REACTION_EVENTS:
                largest = "" if isinstance(rs.k, (int, float)) else f" = {rs.k!r}, up to {_fmt(k)} in the domain,"
                p.append(
                    f"reactions[{i}].k{largest or ' = ' + _fmt(k)} is too large: at the largest initial concentration "
                    f"({_fmt(top)}) it gives {rate * s.time.t_end:.3g} reactions per unit concentration over the run; "
                    f"at most {_MAX_REACTION_EVENTS:.0e}"
                )
    return p
