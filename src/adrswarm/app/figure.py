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


def opening_view(scenario: Scenario) -> tuple[str, float | None]:
    """The field and time [time] the page opens on, the ones that show a design's effect: the
    first stationary species that reactions create and no initial condition places (the
    pollinated flowers of cultivar 1) at the last output time (None); with none, the robots in
    mid-flight, at ``t_end / 2``."""
    stoich = scenario.network.stoich  # [n_r, n_s]
    placed = {ic.species for ic in scenario.initial}
    for s, name in enumerate(scenario.species_names):
        created = bool((stoich[:, s] > 0).any()) if stoich.size else False
        if name not in scenario.mobile_species and name not in placed and created:
            return name, None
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
