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
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from adrswarm.expression import ExpressionError
from adrswarm.geometry import AXES, Grid, in_disc, in_rectangle
from adrswarm.motion import VelocityField
from adrswarm.network import CompiledNetwork, NetworkError, Reaction, compile_network
from adrswarm.options import ModelOptions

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

    lower: tuple[float, ...] = Field(min_length=1, max_length=3)
    upper: tuple[float, ...] = Field(min_length=1, max_length=3)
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
    lower: tuple[float, ...] = Field(min_length=1, max_length=3)
    upper: tuple[float, ...] = Field(min_length=1, max_length=3)

    def contains(self, points: np.ndarray) -> np.ndarray:
        return in_rectangle(points, self.lower, self.upper)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.lower), np.asarray(self.upper)


class Disc(_Model):
    """An open ball ``|q - center| < radius`` (an interval in 1-D, a sphere in 3-D)."""

    shape: Literal["disc"] = "disc"
    center: tuple[float, ...] = Field(min_length=1, max_length=3)
    radius: float = Field(gt=0)

    def contains(self, points: np.ndarray) -> np.ndarray:
        return in_disc(points, self.center, self.radius)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.center)
        return c - self.radius, c + self.radius


Region = Annotated[Rectangle | Disc, Field(discriminator="shape")]


# --------------------------------------------------------------------------- swarm specs
class Motion(_Model):
    """A motion shared by one or more species: drift ``v(q, t)`` and ``D = D_inh + D_act``.

    velocity : per axis, a number [length/time] or an expression of x, y, z, t.
    D_inh : inherent noise of the robots [length^2/time]; D_act : noise the controller adds.
    """

    velocity: tuple[float | str, ...] = Field(min_length=1, max_length=3)
    D_inh: float = Field(0.0, ge=0)
    D_act: float = Field(0.0, ge=0)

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
    """A task switch written as a reaction, ``"B2 + U1 -> B3 + P1"``, with rate constant k."""

    equation: str
    k: float = Field(ge=0)

    @cached_property
    def reaction(self) -> Reaction:
        return Reaction.parse(self.equation, self.k)


class InitialCondition(_Model):
    """Initial elements of one species in one region (or a union of regions).

    Give exactly one of ``concentration`` [mass/length^d], set at every output cell (and SPH
    particle) whose centre lies in the region, or ``count`` [elements], spread evenly over the
    region's output cells as ``m count / (V_c G)`` (docs/model.md 5.4).
    """

    species: str
    region: Region | list[Region]
    concentration: float | None = Field(None, ge=0)
    count: int | None = Field(None, ge=0)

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

    n_robots: int | None = Field(None, ge=1)
    mass: float | None = Field(None, gt=0)


class TimeSpec(_Model):
    """Time step, end time and output times [time]."""

    dt: float = Field(gt=0)
    t_end: float = Field(gt=0)
    output_times: tuple[float, ...] | None = None
    output_every: float | None = Field(None, gt=0)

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

    cells: tuple[int, ...] = Field(min_length=1, max_length=3)

    @field_validator("cells")
    @classmethod
    def _positive(cls, cells):
        for c in cells:
            if c < 1:
                raise ValueError(f"every entry must be >= 1, got {c}")
        return cells


class Units(_Model):
    length: str = "m"
    time: str = "s"


# --------------------------------------------------------------------------- the scenario
class Scenario(_Model):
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
    options: ModelOptions = ModelOptions()
    metadata: dict[str, Any] = {}

    # ---- construction
    def __init__(self, **data):
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ScenarioError(_format_validation_error(exc)) from None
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
            path = Path(path)
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_text(text)
            os.replace(tmp, path)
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
        return compile_network(
            self.species_names, [s.mobile for s in self.species], [r.reaction for r in self.reactions]
        )

    @cached_property
    def grid(self) -> Grid:
        return Grid(self.domain.lower, self.domain.upper, self.output.cells)

    def motion_of(self, species: str) -> Motion | None:
        spec = self.species[self.species_names.index(species)]
        return self.motions[spec.motion] if spec.motion is not None else None

    def diffusion(self) -> np.ndarray:
        """D of every species [n_s] [length^2/time]; 0 for stationary species."""
        return np.array([(self.motion_of(s).D if self.motion_of(s) else 0.0) for s in self.species_names])

    def output_times(self) -> np.ndarray:
        return self.time.outputs()

    def _cells_in(self, ic: InitialCondition) -> int:
        return int(np.count_nonzero(ic.contains(self.grid.centers())))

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
        lines = [
            f"scenario {self.name!r}: {self.dim}-D box {list(self.domain.lower)} .. "
            f"{list(self.domain.upper)} [{self.units.length}]",
            f"  species: {', '.join(self.species_names)} (mobile: {', '.join(self.mobile_species)})",
            f"  reactions: {len(self.reactions)}; element mass m = {self.mass:.6g}",
            f"  dt = {self.time.dt:g} {self.units.time}, t_end = {self.time.t_end:g}, "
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
    "too_short": "{loc} must have between 1 and 3 entries (one per axis), got {got}",
    "too_long": "{loc} must have between 1 and 3 entries (one per axis), got {got}",
    "string_pattern_mismatch": "{loc} must be a name of letters, digits and _ (not starting with a digit), got {got}",
    "literal_error": "{loc} must be one of {expected}, got {got}",
    "union_tag_invalid": "{loc}.shape must be 'rectangle' or 'disc', got {tag!r}",
    "union_tag_not_found": "{loc} needs a shape ('rectangle' or 'disc')",
}


def _num(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) else repr(value)


def _format_validation_error(exc: ValidationError) -> list[str]:
    problems: list[str] = []
    seen: set[str] = set()
    errors = exc.errors(include_url=False)
    # A field that may be "one item or a list" reports a failure for both forms: keep the
    # item's, which says what is wrong, and drop "should be a valid list".
    item_locs = {_loc(e["loc"]) for e in errors if e["type"] != "list_type"}
    for err in errors:
        loc = _loc(err["loc"])
        if err["type"] == "list_type" and any(other.startswith(loc) for other in item_locs):
            continue
        got = err.get("input")
        fields = {k: _num(v) if isinstance(v, (int, float)) else v for k, v in err.get("ctx", {}).items()}
        template = _MESSAGES.get(err["type"])
        if template is not None:
            msg = template.format(loc=loc, got=repr(got), **fields)
        else:
            msg = f"{loc}: {err['msg'].lower()}" + (f", got {got!r}" if not isinstance(got, dict) else "")
        if msg not in seen:
            seen.add(msg)
            problems.append(msg)
    return problems


def _merged(base: dict, changes: dict) -> dict:
    """``base`` with ``changes`` applied, nested dicts merged key by key."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def _dimension_problem(where: str, vector, dim: int) -> str | None:
    if len(vector) != dim:
        return f"{where} must have {dim} component(s) (the domain is {dim}-D), got {len(vector)}"
    return None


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
            p.append(f"domain.lower[{a}] must be < domain.upper[{a}], got {lower[a]} >= {upper[a]}")
    if not isinstance(s.domain.boundary, str) and len(s.domain.boundary) != d:
        p.append(_dimension_problem("domain.boundary", s.domain.boundary, d))
    else:
        for a, (lo, hi) in enumerate(s.domain.boundaries()):
            if (lo == "periodic") != (hi == "periodic"):
                p.append(f"domain.boundary[{a}]: periodic must apply to both sides of axis {AXES[a]}")
    if (q := _dimension_problem("output.cells", s.output.cells, d)) is not None:
        p.append(q)

    for name, motion in s.motions.items():
        where = f"motions.{name}.velocity"
        if (q := _dimension_problem(where, motion.velocity, d)) is not None:
            p.append(q)
            continue
        for a, comp in enumerate(motion.velocity):
            try:
                expr = VelocityField.from_spec([comp]).components[0]
            except ExpressionError as exc:
                p.append(f"{where}[{a}]: {exc}")
                continue
            bad = expr.variables() - set(AXES[:d]) - {"t"}
            if bad:
                p.append(f"{where}[{a}] uses {', '.join(sorted(bad))}, not a coordinate of a {d}-D domain")
            elif not expr.is_constant:
                probe = np.linspace(lower, upper, 7)
                if not np.all(np.isfinite(expr(probe))):
                    p.append(f"{where}[{a}] is not finite everywhere in the domain ({comp!r})")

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

    for i, rs in enumerate(s.reactions):
        try:
            reaction = rs.reaction
        except NetworkError as exc:
            p.append(f"reactions[{i}].equation: {exc}")
            continue
        for sp in sorted(set(reaction.reactants + reaction.products)):
            if sp not in names:
                p.append(f"reactions[{i}].equation names unknown species {sp!r}")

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
                        f"{rw}.lower must be < upper on every axis, got {list(region.lower)} and {list(region.upper)}"
                    )
            lo, hi = region.bounds()
            tol = 1e-9 * (upper - lower)
            if np.any(lo < lower - tol) or np.any(hi > upper + tol):
                p.append(f"{rw} reaches outside the domain {list(lower)} .. {list(upper)}")
        if not p and ic.count is not None and s._cells_in(ic) == 0:
            p.append(f"{where}.region contains no output cell centre, so its {ic.count} elements have nowhere to go")

    t = s.time
    if t.dt > t.t_end:
        p.append(f"time.dt must be <= time.t_end ({t.t_end}), got {t.dt}")
    elif abs(t.t_end / t.dt - round(t.t_end / t.dt)) > 1e-6:
        p.append(f"time.t_end ({t.t_end}) must be a whole number of steps of time.dt ({t.dt})")
    if t.output_times is not None:
        if t.output_every is not None:
            p.append("time: give output_times or output_every, not both")
        for j, value in enumerate(t.output_times):
            if not 0 <= value <= t.t_end * (1 + 1e-12):
                p.append(f"time.output_times[{j}] must lie in [0, t_end = {t.t_end}], got {value}")
        if list(t.output_times) != sorted(t.output_times):
            p.append("time.output_times must be in increasing order")
        if len(set(t.output_times)) != len(t.output_times):
            p.append("time.output_times must not repeat a time")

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
    return [q for q in p if q]
