"""The parts of a scenario, as inert validated data: the domain, regions, motions, species,
reactions, initial conditions, population, time and output grid, and the bounds that keep
validation itself cheap."""

from __future__ import annotations

import math
from functools import cached_property
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from adrswarm.expression import Expression
from adrswarm.geometry import Grid, in_disc, in_rectangle
from adrswarm.motion import VelocityField
from adrswarm.network import Reaction
from adrswarm.options.types import MAX_COUNT, Real, Whole
from adrswarm.tables import Table

BoundaryKind = Literal["open", "reflecting", "periodic"]
_NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
_MAX_EQUATION = 1000  # characters of a reaction equation

#: Bounds that keep validation itself cheap (no allocation grows with them); the resource
#: estimate (:mod:`adrswarm.resources`) refuses far smaller runs unless told to go ahead.
MAX_OUTPUT_TIMES = 10**6
MAX_OUTPUT_CELLS = 10**12
MAX_STEPS = 10**15  # t_end / dt: step numbers stay exact integers in float64


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def bound_tables(part) -> dict[str, Table]:
    """The tables a scenario bound to one of its parts (a Motion, a ReactionSpec; see
    :func:`with_tables`), by name; empty for a part outside a scenario."""
    return part.__dict__.get("_tables", {})


def with_tables(part, tables: dict[str, Table]):
    """A copy of ``part`` whose expressions read ``tables`` by name. They are kept outside the
    pydantic fields, so equality, dumps and hashes ignore them (the scenario's ``tables`` specs
    hold the data); a copy, so a part shared by two scenarios reads each one's tables."""
    copy = part.model_copy()
    for cached in ("field", "reaction", "D_expression"):
        copy.__dict__.pop(cached, None)
    object.__setattr__(copy, "_tables", tables)
    return copy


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

    velocity : per axis, a number [length/time] or an expression of x, y, z, t and of the
        scenario's tables by name (e.g. ``"wind_u + 0.5"``).
    D_inh : inherent noise of the robots [length^2/time]; D_act : noise the controller adds
        [length^2/time], a number >= 0 or an expression of x, y, z, t and of the scenario's
        tables by name (``"Dfield"``), finite and >= 0 over the domain and the run; a D that
        varies in space is that of the Ito step, ``dc/dt = lap(D c) - div(v c)`` (docs/model.md
        1.2).
    """

    velocity: tuple[Real | str, ...] = Field(min_length=1, max_length=3)
    D_inh: Real = Field(0.0, ge=0)
    D_act: Annotated[Real, Field(ge=0)] | str = 0.0

    @property
    def D_varies(self) -> bool:
        """True when ``D_act`` is an expression that is not a constant."""
        return isinstance(self.D_act, str) and not self.D_expression.is_constant

    @property
    def D(self) -> float:
        """D = D_inh + D_act [length^2/time]; a ValueError for a D that varies (read
        :attr:`D_expression`, or ``Scenario.diffusion()`` for its bound)."""
        if isinstance(self.D_act, str):
            if self.D_varies:
                raise ValueError(f"D_act = {self.D_act!r} varies in space or time; this reader takes one D per motion")
            return self.D_expression.constant
        return self.D_inh + self.D_act

    @cached_property
    def D_expression(self) -> Expression:
        """D = D_inh + D_act as an expression of x, y, z, t [length^2/time]."""
        if isinstance(self.D_act, str):
            return Expression.parse(f"{float(self.D_inh)!r} + ({self.D_act})", bound_tables(self))
        return Expression.parse(float(self.D_inh + self.D_act))

    @cached_property
    def field(self) -> VelocityField:
        return VelocityField.from_spec(self.velocity, bound_tables(self))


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
        and of the scenario's tables by name (``"krow"``), finite and >= 0 over the domain
        and the run.
    """

    equation: str = Field(max_length=_MAX_EQUATION)
    k: Annotated[Real, Field(ge=0)] | str

    @cached_property
    def reaction(self) -> Reaction:
        """The parsed reaction; a rate expression's bound ``k`` is NaN here (see Scenario.network)."""
        return Reaction.parse(self.equation, self.k, tables=bound_tables(self))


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
