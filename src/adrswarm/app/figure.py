r"""The page's figure: one macro field at one output time, as PNG bytes.

``concentration(time, species, y, x)`` of a 2-D Result, for one species or summed over the
robots (every mobile species). Drawn on a ``matplotlib.figure.Figure`` (no pyplot), so the
page's worker thread can render it while the event loop serves other requests. 1-D Results are
drawn as a line, 3-D ones summed over z.
"""

from __future__ import annotations

import io

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from adrswarm.metrics import time_index
from adrswarm.plot.walls import draw_environment
from adrswarm.scenario import Scenario

__all__ = ["ROBOTS", "field_choices", "field_png", "opening_view"]

#: The choice that sums every mobile species.
ROBOTS = "robots (all tasks)"


def _made(scenario: Scenario) -> tuple[list[str], list[str]]:
    """The stationary species no initial condition places that reactions make: ``(transformed,
    created)``, those a stationary reactant turns into (``B2 + U1 -> B3 + P1``: P1, a pollinated
    flower) and those created beside it or from nothing (``B1 + U1 -> B1 + U1 + W``: W)."""
    placed = {ic.species for ic in scenario.initial}
    mobile = set(scenario.mobile_species)
    transformed: list[str] = []
    created: list[str] = []
    for spec in scenario.reactions:
        reaction = spec.reaction
        consumed = [r for r in reaction.reactants if r not in mobile and r not in reaction.products]
        for name in reaction.products:
            if name in mobile or name in placed or name in reaction.reactants:
                continue
            target = transformed if consumed else created
            if name not in target:
                target.append(name)
    return transformed, [name for name in created if name not in transformed]


def opening_view(scenario: Scenario, result: xr.Dataset) -> tuple[str, float | None]:
    """The field and time [time] the page opens on, the ones that show the design's effect.

    The stationary species that reactions make and no initial condition places, at the last
    output time of ``result`` (the preview; time None): of those a reactant turns into (the
    pollinated flowers) the one with the most mass there, else of those created (markers of a
    visit, dropped items); when none has any mass yet, the robots in mid-flight at ``t_end / 2``.
    An empty field shows no design's effect (a 2 s flight pollinates no cultivar-1 flower: its
    picture stays blank, and unchanged, when a slider moves).
    """
    last = float(result["time"].values[-1])
    for names in _made(scenario):
        mass = {name: float(np.nansum(_field(result, scenario, name, last))) for name in names}
        best = max(names, key=lambda name: mass[name], default=None)
        if best is not None and mass[best] > 0.0:
            return best, None
    return ROBOTS, scenario.time.t_end / 2


def field_choices(scenario: Scenario) -> list[str]:
    """What the figure can show: the robots, then every species."""
    return [ROBOTS, *scenario.species_names]


def _field(result: xr.Dataset, scenario: Scenario, choice: str, t: float) -> np.ndarray:
    names = list(scenario.mobile_species) if choice == ROBOTS else [choice]
    conc = result["concentration"].isel(time=time_index(result, t)).sel(species=names).sum("species")
    while conc.ndim > 2:  # a 3-D field (z, y, x): summed over z
        conc = conc.sum(conc.dims[0])
    return conc.values


def field_png(result: xr.Dataset, scenario: Scenario, choice: str, t: float, dpi: int = 80) -> bytes:
    """PNG of the field ``choice`` (a species or :data:`ROBOTS`) at output time ``t`` [time]."""
    field = _field(result, scenario, choice, t)
    L = scenario.units.length
    units_c = result["concentration"].attrs.get("units", "")
    fig = Figure(figsize=(7.5, 3.4))
    ax = fig.add_axes((0.08, 0.15, 0.78, 0.75))  # fixed placement: a layout engine costs more than the drawing
    x = result["x"].values
    if field.ndim == 1:
        ax.plot(x, field)
        ax.set_xlabel(f"x [{L}]")
        ax.set_ylabel(f"{choice} [{units_c}]")
    else:
        y = result["y"].values
        dx = x[1] - x[0] if len(x) > 1 else 1.0
        dy = y[1] - y[0] if len(y) > 1 else 1.0
        extent = (x[0] - dx / 2, x[-1] + dx / 2, y[0] - dy / 2, y[-1] + dy / 2)
        top = float(np.nanmax(field)) if field.size else 0.0
        vmax = top if top > 0 else 1.0  # an empty field (every robot gone) keeps a readable scale
        image = ax.imshow(field, origin="lower", extent=extent, cmap="viridis", vmin=0.0, vmax=vmax, aspect="equal")
        fig.colorbar(image, cax=fig.add_axes((0.88, 0.15, 0.025, 0.75)), label=units_c)
        draw_environment(ax, result)  # obstacles, outline and map walls over the field
        ax.set_xlabel(f"x [{L}]")
        ax.set_ylabel(f"y [{L}]")
    # the colour scale runs to the field's peak, so the title states the peak and the mass shown:
    # a design that changes the field only slightly (one slider step, saturated flowers near the
    # hive) is then seen to change it
    if field.ndim == 1:
        stated = ""
    else:
        mass = float(np.nansum(field)) * abs(dx * dy)
        stated = f", peak {top:.4g}, mass {mass:.5g}"
    ax.set_title(f"{choice} at t = {t:g} {scenario.units.time} (macro preview{stated})")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
