r"""Robotic-bee pollination of a rabbiteye blueberry orchard (docs/model.md section 5).

Robots ``B0..B3`` leave a hive and fly in +x with speed ``v`` and diffusion ``D`` over four rows of
three plants; rows alternate cultivars 1 and 2. A visit (rate constant ``k``, the same for every
reaction) picks up pollen, pollinates a flower of the other cultivar, or is wasted (``W``).

The published layout (Fig. 1 of the paper) is not recoverable from its text, so every layout
value below is a documented default and a keyword argument: the hive ``[1,3] x [7,10]`` ft, row
centres ``x = 7, 19, 31, 43`` ft, plant centres ``y = 3, 9, 15`` ft and a 4 ft x 4 ft canopy.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from adrswarm.options.types import Real, Whole
from adrswarm.scenario import Scenario, ScenarioError, format_validation_error

__all__ = ["pollination", "PARAMETER_SETS", "REACTIONS", "MAX_FLIGHT_SPEED", "flight_speed", "constrained_D"]

#: Table I of the paper: v [ft/s], D [ft^2/s], k [ft^2/(mass s)].
PARAMETER_SETS = {
    "par1": {"v": 8.20, "D": 0.01681, "k": 10.0},
    "par2": {"v": 3.28, "D": 0.04303, "k": 10.0},
    "par3": {"v": 8.20, "D": 0.01681, "k": 5.0},
    "par4": {"v": 3.28, "D": 0.04303, "k": 5.0},
}

#: The robots' top speed: ``v + 2 sigma / dt`` [ft/s] (docs/model.md 5.3).
MAX_FLIGHT_SPEED = 16.4

#: Reactions (19): every visit has the same rate constant k.
REACTIONS = (
    "B0 + U1 -> B1 + U1",
    "B0 + U2 -> B2 + U2",
    "B0 + P1 -> B1 + P1",
    "B0 + P2 -> B2 + P2",
    "B1 + U1 -> B1 + U1 + W",
    "B1 + U2 -> B3 + P2",
    "B1 + P1 -> B1 + P1 + W",
    "B1 + P2 -> B3 + P2",
    "B2 + U1 -> B3 + P1",
    "B2 + U2 -> B2 + U2 + W",
    "B2 + P1 -> B3 + P1",
    "B2 + P2 -> B2 + P2 + W",
    "B3 + U1 -> B3 + P1",
    "B3 + U2 -> B3 + P2",
    "B3 + P1 -> B3 + P1 + W",
    "B3 + P2 -> B3 + P2 + W",
)

_SPECIES = {
    "B0": "robot without pollen",
    "B1": "robot carrying cultivar-1 pollen",
    "B2": "robot carrying cultivar-2 pollen",
    "B3": "robot carrying both pollens",
    "U1": "unpollinated cultivar-1 flower",
    "U2": "unpollinated cultivar-2 flower",
    "P1": "pollinated cultivar-1 flower",
    "P2": "pollinated cultivar-2 flower",
    "W": "unproductive visit (created at the flower)",
}


def flight_speed(v: float, D: float, dt: float) -> float:
    """``v + 2 sigma / dt`` with ``sigma = sqrt(2 D dt)`` [ft/s]."""
    return v + 2.0 * math.sqrt(2.0 * D * dt) / dt


def constrained_D(v: float, dt: float, max_speed: float = MAX_FLIGHT_SPEED) -> float:
    """The D that puts ``flight_speed(v, D, dt)`` exactly at ``max_speed`` [ft^2/s]."""
    if not 0 <= v <= max_speed:
        raise ValueError(f"v must lie in [0, {max_speed}] ft/s, got {v}")
    sigma = (max_speed - v) * dt / 2.0
    return sigma**2 / (2.0 * dt)


def _paper_particle_sets(hive, width: float, height: float) -> dict:
    cx, cy = (hive[0][0] + hive[1][0]) / 2, (hive[0][1] + hive[1][1]) / 2
    return {
        "flight": {"lower": [cx - 13.0, cy - 8.5], "upper": [cx + 13.0, cy + 8.5]},
        "stationary": {"lower": [0.0, 0.0], "upper": [float(width), float(height)]},
    }


class _Arguments(BaseModel):
    """The keyword arguments of :func:`pollination`, checked before the scenario is built (a
    wrong one is named as the parameter the user gave, e.g. ``n_robots must be a whole number``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    params: str
    n_robots: Whole
    v: Real | None
    D: Real | None = Field(ge=0)
    D_inh: Real = Field(ge=0)
    k: Real | None
    dt: Real
    t_end: Real | None
    output_times: list[Real] | None
    output_every: Real | None
    flowers_per_plant: Whole = Field(ge=0)
    field_size: tuple[Real, Real]
    hive: tuple[tuple[Real, Real], tuple[Real, Real]]
    row_x: tuple[Real, ...]
    row_cultivars: tuple[Literal[1, 2], ...]
    plant_y: tuple[Real, ...]
    canopy: tuple[Real, Real]
    cell_size: Real = Field(gt=0)
    boundary: str


def pollination(
    params: str = "par1",
    n_robots: int = 10_000,
    *,
    v: float | None = None,
    D: float | None = None,
    D_inh: float = 0.0,
    k: float | None = None,
    dt: float = 0.002,
    t_end: float | None = None,
    output_times: list[float] | None = None,
    output_every: float | None = 0.1,
    flowers_per_plant: int = 10_000,
    field_size: tuple[float, float] = (50.0, 18.0),
    hive: tuple[tuple[float, float], tuple[float, float]] = ((1.0, 7.0), (3.0, 10.0)),
    row_x: tuple[float, ...] = (7.0, 19.0, 31.0, 43.0),
    row_cultivars: tuple[int, ...] = (1, 2, 1, 2),
    plant_y: tuple[float, ...] = (3.0, 9.0, 15.0),
    canopy: tuple[float, float] = (4.0, 4.0),
    cell_size: float = 1.0,
    boundary: str = "open",
) -> Scenario:
    r"""The pollination scenario with a Table I preset and any value overridden.

    params : "par1".."par4" (Table I); v [ft/s], D [ft^2/s] (total, D_inh + D_act), k override it.
    t_end : [s]; default: the time for the swarm to fly just past the field, ``round(1.02 W / v, 1)``.
    hive : ((x0, y0), (x1, y1)) [ft]; row_x, plant_y : centres [ft]; canopy : (width, height) [ft].
    """
    arguments = {name: value for name, value in locals().items() if name in _Arguments.model_fields}
    try:
        a = _Arguments(**arguments)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(exc)) from None
    key = a.params.lower().replace(" ", "")
    problems = []
    if key not in PARAMETER_SETS:
        problems.append(f"params must be one of {', '.join(PARAMETER_SETS)}, got {params!r}")
    else:
        preset = PARAMETER_SETS[key]
        v = preset["v"] if a.v is None else a.v
        D = preset["D"] if a.D is None else a.D
        k = preset["k"] if a.k is None else a.k
        if D < a.D_inh:
            problems.append(f"D ({D!r}) must be >= D_inh ({a.D_inh!r}): D = D_inh + D_act with D_act >= 0")
    if len(a.row_cultivars) != len(a.row_x):
        problems.append(f"row_cultivars must have one entry per row ({len(a.row_x)}), got {len(a.row_cultivars)}")
    width, height = a.field_size
    cells = (width / a.cell_size, height / a.cell_size)
    if not all(math.isfinite(c) for c in cells):
        problems.append(
            f"cell_size must give a finite number of cells over field_size {list(a.field_size)}, got {a.cell_size!r}"
        )
    if problems:
        raise ScenarioError(problems)
    n_robots, flowers_per_plant, D_inh, dt = a.n_robots, a.flowers_per_plant, a.D_inh, a.dt
    hive, row_x, row_cultivars, plant_y, canopy = a.hive, a.row_x, a.row_cultivars, a.plant_y, a.canopy
    t_end, output_times, output_every = a.t_end, a.output_times, a.output_every
    if t_end is None:
        t_end = round(1.02 * width / v, 1) if v > 0 else 10.0
    if output_times is not None:
        output_every = None

    def canopies(cultivar: int) -> list[dict]:
        half_w, half_h = canopy[0] / 2, canopy[1] / 2
        return [
            {"shape": "rectangle", "lower": [x - half_w, y - half_h], "upper": [x + half_w, y + half_h]}
            for x, c in zip(row_x, row_cultivars)
            if c == cultivar
            for y in plant_y
        ]

    initial = [
        {
            "species": "B0",
            "region": {"shape": "rectangle", "lower": list(hive[0]), "upper": list(hive[1])},
            "concentration": 1.0,
        }
    ]
    for cultivar in (1, 2):
        regions = canopies(cultivar)
        if regions:
            initial.append({"species": f"U{cultivar}", "region": regions, "count": flowers_per_plant * len(regions)})

    data = {
        "name": "pollination",
        "description": (
            f"Robotic bees pollinating a rabbiteye blueberry orchard ({key}: v={v} ft/s, D={D} ft^2/s, k={k})"
        ),
        "units": {"length": "ft", "time": "s"},
        "domain": {"lower": [0.0, 0.0], "upper": [float(width), float(height)], "boundary": boundary},
        "motions": {"flight": {"velocity": [v, 0.0], "D_inh": D_inh, "D_act": D - D_inh}},
        "species": [
            {"name": n, "motion": "flight" if n.startswith("B") else None, "description": desc}
            for n, desc in _SPECIES.items()
        ],
        "reactions": [{"equation": eq, "k": k} for eq in REACTIONS],
        "initial": initial,
        "population": {"n_robots": n_robots},
        "time": {"dt": dt, "t_end": float(t_end), "output_times": output_times, "output_every": output_every},
        "output": {"cells": [round(c) for c in cells]},
        "metadata": {"params": key, "flowers_per_plant": flowers_per_plant, "max_flight_speed": MAX_FLIGHT_SPEED},
        # The paper's SPH particle sets (docs/model.md 5.5): set B, 26 ft x 17 ft centred on the hive
        # ([-11, 15] x [0, 17] for the default hive: 53 x 35 particles at dr = 0.5 ft), and set F
        # over the field ([0, 50] x [0, 18]: 101 x 37). Other boundaries use the solver's
        # defaults (periodic sets must tile the field).
        "options": {"macro": {"particle_sets": _paper_particle_sets(hive, width, height)}}
        if boundary == "open"
        else {},
    }
    data["time"] = {k_: val for k_, val in data["time"].items() if val is not None}
    return Scenario.from_dict(data)
