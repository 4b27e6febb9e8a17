r"""Concentration fields of saved Results, side by side, with an optional A - B column.

Panels that are compared share one colour scale: every panel of a row (the same species at the
same time, one column per Result) uses the same limits, so a micro field and a macro field can
be read against each other. The difference column (two Results) is drawn with a diverging map
whose limits are symmetric about zero. 2-D Results are images; 3-D Results are drawn as the
(y, x) slice through the middle z cell or the cell holding a chosen ``z``; 1-D Results are lines
over x, one per species, one row per time. Figures are built on ``matplotlib.figure.Figure``
directly (no pyplot, no global backend change).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from adrswarm.metrics import time_index
from adrswarm.plot.common import (
    DIVERGING,
    as_results,
    extent_of,
    field_at,
    labels_for,
    same_grid,
    symmetric_limit,
    units,
    upper_limit,
    z_index,
)
from adrswarm.plot.walls import draw_environment

__all__ = ["plot_fields", "panel_list", "plot_profiles"]


def panel_list(species: Sequence[str], times: Sequence[float]) -> list[tuple[str, float]]:
    """Every (species, time) pair: the rows of :func:`plot_fields`."""
    return [(s, float(t)) for t in times for s in species]


def _checked(results, labels, difference: bool) -> tuple[list[xr.Dataset], list[str]]:
    results = as_results(results)
    if not results:
        raise ValueError("plotting fields needs at least one Result")
    labels = labels_for(results, labels)
    if difference:
        if len(results) != 2:
            raise ValueError(f"the difference column needs exactly two Results, got {len(results)}")
        same_grid(*results)
    dims = {r["concentration"].ndim for r in results}
    if len(dims) != 1:
        raise ValueError("the Results have fields of different dimensions")
    return results, labels


def plot_fields(
    results: Sequence[xr.Dataset] | xr.Dataset,
    panels: Sequence[tuple[str, float]],
    *,
    labels: Sequence[str] | None = None,
    cmap: str = "viridis",
    shared: str = "row",
    title: str | None = None,
    difference: bool = False,
    z: float | None = None,
) -> Figure:
    """Concentration fields: one row per (species, time) panel, one column per Result.

    results : Results on the same grid; panels : [(species, time [time]), ...];
    shared : "row" (one colour scale per row: the same species and time across Results) or
    "all" (one scale for every panel); difference : add a column A - B (two Results on one
    grid); z : [length] the slice drawn from 3-D Results (default the middle cell).
    1-D Results are drawn by :func:`plot_profiles` (the species of the panels, at their times).
    Returns the Figure.
    """
    if shared not in ("row", "all"):
        raise ValueError(f"shared must be 'row' or 'all', got {shared!r}")
    results, labels = _checked(results, labels, difference)
    if not panels:
        raise ValueError("plot_fields needs at least one (species, time) panel")
    if results[0]["concentration"].ndim == 3:
        species = list(dict.fromkeys(s for s, _ in panels))
        times = list(dict.fromkeys(t for _, t in panels))
        return plot_profiles(results, species, times, labels=labels, title=title, difference=difference)
    fields = [[field_at(r, s, time_index(r, t), z) for r in results] for s, t in panels]
    diffs = [row[0] - row[1] for row in fields] if difference else []
    ref = results[0]
    extent = extent_of(ref)
    units_len, units_c, units_t = units(ref, "x"), units(ref, "concentration"), units(ref, "time")
    where = ""
    if "z" in ref.coords:
        where = f", z = {float(ref['z'].values[z_index(ref, z)]):g} {units(ref, 'z')}"
    n_rows, n_cols = len(panels), len(results) + bool(difference)
    aspect = (extent[3] - extent[2]) / max(extent[1] - extent[0], 1e-12)
    fig = Figure(
        figsize=(4.2 * n_cols + 1.0 + 0.8 * bool(difference), (4.2 * aspect + 0.9) * n_rows + 0.4), layout="constrained"
    )
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    vmax_all = upper_limit(f for row in fields for f in row)
    dmax_all = symmetric_limit(diffs)
    for i, ((s, t), row) in enumerate(zip(panels, fields)):
        vmax = vmax_all if shared == "all" else upper_limit(row)
        for j, f in enumerate(row):
            im = _image(axes[i, j], f, extent, 0.0, vmax, cmap)
            draw_environment(axes[i, j], results[j], z)
            axes[i, j].set_title(f"{labels[j]}: {s}, t = {t:g} {units_t}{where}", fontsize=9)
        fig.colorbar(im, ax=list(axes[i, : len(results)]), label=f"{s} [{units_c}]", shrink=0.9)
        if difference:
            dmax = dmax_all if shared == "all" else symmetric_limit([diffs[i]])
            ax = axes[i, -1]
            im = _image(ax, diffs[i], extent, -dmax, dmax, DIVERGING)
            draw_environment(ax, results[0], z)
            ax.set_title(f"{labels[0]} - {labels[1]}: {s}, t = {t:g} {units_t}", fontsize=9)
            fig.colorbar(im, ax=ax, label=f"difference [{units_c}]", shrink=0.9)
    for ax in axes.ravel():
        ax.set_xlabel(f"x [{units_len}]")
        ax.set_ylabel(f"y [{units_len}]")
    if title:
        fig.suptitle(title)
    return fig


def _image(ax, field: np.ndarray, extent, vmin: float, vmax: float, cmap: str):
    return ax.imshow(field, origin="lower", extent=extent, vmin=vmin, vmax=vmax, cmap=cmap, interpolation="nearest")


def plot_profiles(
    results: Sequence[xr.Dataset] | xr.Dataset,
    species: Sequence[str],
    times: Sequence[float],
    *,
    labels: Sequence[str] | None = None,
    title: str | None = None,
    difference: bool = False,
) -> Figure:
    """1-D fields: one row per time, one column per Result (and A - B), a line per species over x.

    Every panel of a Result column shares the y range of its row, so the lines compare directly.
    """
    results, labels = _checked(results, labels, difference)
    ref = results[0]
    if ref["concentration"].ndim != 3:
        raise ValueError("plot_profiles draws 1-D fields (concentration(time, species, x))")
    if not species or not times:
        raise ValueError("plot_profiles needs at least one species and one time")
    x = ref["x"].values
    n_rows, n_cols = len(times), len(results) + bool(difference)
    fig = Figure(figsize=(4.6 * n_cols + 0.6, 3.0 * n_rows + 0.6), layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    units_len, units_c, units_t = units(ref, "x"), units(ref, "concentration"), units(ref, "time")
    for i, t in enumerate(times):
        lines = [{s: field_at(r, s, time_index(r, t)) for s in species} for r in results]
        top = upper_limit(v for per in lines for v in per.values())
        for j, per in enumerate(lines):
            for k, s in enumerate(species):
                axes[i, j].plot(x, per[s], color=f"C{k % 10}", label=s)
            axes[i, j].set_ylim(0.0, 1.05 * top)
            axes[i, j].set_title(f"{labels[j]}, t = {t:g} {units_t}", fontsize=9)
            axes[i, j].set_ylabel(f"concentration [{units_c}]")
        if difference:
            ax = axes[i, -1]
            for k, s in enumerate(species):
                ax.plot(x, lines[0][s] - lines[1][s], color=f"C{k % 10}", label=s)
            limit = symmetric_limit([lines[0][s] - lines[1][s] for s in species])
            ax.set_ylim(-1.05 * limit, 1.05 * limit)
            ax.axhline(0.0, color="0.6", linewidth=0.8)
            ax.set_title(f"{labels[0]} - {labels[1]}, t = {t:g} {units_t}", fontsize=9)
            ax.set_ylabel(f"difference [{units_c}]")
        axes[i, 0].legend(fontsize=7)
    for ax in axes.ravel():
        ax.set_xlabel(f"x [{units_len}]")
    if title:
        fig.suptitle(title)
    return fig
