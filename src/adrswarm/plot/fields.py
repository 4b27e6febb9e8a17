r"""Figures of saved Results (matplotlib): concentration fields and masses over time.

Panels that are compared share one colour scale: in :func:`plot_fields` every panel of a row
(the same species at the same time, one column per Result) uses the same limits, so a micro
field and a macro field can be read against each other. Figures are built on
``matplotlib.figure.Figure`` directly (no pyplot, no global backend change).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from adrswarm.atomic import atomic_path
from adrswarm.metrics import time_index

__all__ = ["plot_fields", "plot_masses", "plot_mass_bands", "save_figure", "panel_list"]


def _label(ds: xr.Dataset, default: str) -> str:
    return str(ds.attrs.get("label", ds.attrs.get("model", default)))


def panel_list(species: Sequence[str], times: Sequence[float]) -> list[tuple[str, float]]:
    """Every (species, time) pair: the rows of :func:`plot_fields`."""
    return [(s, float(t)) for t in times for s in species]


def _field(ds: xr.Dataset, species: str, time: float) -> np.ndarray:
    names = list(ds["species"].values.astype(str))
    if species not in names:
        raise ValueError(f"species {species!r} not in the Result (it has {names})")
    if ds["concentration"].ndim != 4:
        raise ValueError("plot_fields draws 2-D fields only (concentration(time, species, y, x))")
    return ds["concentration"].isel(time=time_index(ds, time)).sel(species=species).values


def plot_fields(
    results: Sequence[xr.Dataset] | xr.Dataset,
    panels: Sequence[tuple[str, float]],
    *,
    labels: Sequence[str] | None = None,
    cmap: str = "viridis",
    shared: str = "row",
    title: str | None = None,
) -> Figure:
    """Concentration fields: one row per (species, time) panel, one column per Result.

    results : Results on the same 2-D grid; panels : [(species, time [time]), ...];
    shared : "row" (one colour scale per row: the same species and time across Results) or
    "all" (one scale for every panel). Returns the Figure.
    """
    if isinstance(results, xr.Dataset):
        results = [results]
    results = list(results)
    if not results or not panels:
        raise ValueError("plot_fields needs at least one Result and one (species, time) panel")
    if shared not in ("row", "all"):
        raise ValueError(f"shared must be 'row' or 'all', got {shared!r}")
    labels = list(labels) if labels is not None else [_label(r, f"result {i}") for i, r in enumerate(results)]
    if len(labels) != len(results):
        raise ValueError(f"labels must have one entry per Result ({len(results)}), got {len(labels)}")
    fields = [[_field(r, s, t) for r in results] for s, t in panels]
    ref = results[0]
    x, y = ref["x"].values, ref["y"].values
    dx = x[1] - x[0] if len(x) > 1 else 1.0
    dy = y[1] - y[0] if len(y) > 1 else 1.0
    extent = (x[0] - dx / 2, x[-1] + dx / 2, y[0] - dy / 2, y[-1] + dy / 2)
    units_len = ref["x"].attrs.get("units", "")
    units_c = ref["concentration"].attrs.get("units", "")
    units_t = ref["time"].attrs.get("units", "")
    n_rows, n_cols = len(panels), len(results)
    aspect = (extent[3] - extent[2]) / max(extent[1] - extent[0], 1e-12)
    fig = Figure(figsize=(4.2 * n_cols + 1.0, (4.2 * aspect + 0.9) * n_rows + 0.4), layout="constrained")
    axes = np.atleast_2d(fig.subplots(n_rows, n_cols, squeeze=False))
    vmax_all = max(float(np.nanmax(f)) for row in fields for f in row)
    for i, ((s, t), row) in enumerate(zip(panels, fields)):
        vmax = vmax_all if shared == "all" else max(float(np.nanmax(f)) for f in row)
        vmax = vmax if vmax > 0 else 1.0
        for j, f in enumerate(row):
            ax = axes[i, j]
            im = ax.imshow(
                f,
                origin="lower",
                extent=extent,
                vmin=0.0,
                vmax=vmax,
                cmap=cmap,
                interpolation="nearest",
            )
            ax.set_title(f"{labels[j]}: {s}, t = {t:g} {units_t}", fontsize=9)
            ax.set_xlabel(f"x [{units_len}]")
            ax.set_ylabel(f"y [{units_len}]")
        fig.colorbar(im, ax=list(axes[i, :]), label=f"{s} [{units_c}]", shrink=0.9)
    if title:
        fig.suptitle(title)
    return fig


def plot_masses(
    results: Sequence[xr.Dataset] | xr.Dataset,
    species: Sequence[str] | None = None,
    *,
    labels: Sequence[str] | None = None,
    title: str | None = None,
) -> Figure:
    """Total mass of each species against time, one line style per Result."""
    if isinstance(results, xr.Dataset):
        results = [results]
    results = list(results)
    labels = list(labels) if labels is not None else [_label(r, f"result {i}") for i, r in enumerate(results)]
    names = list(species) if species is not None else list(results[0]["species"].values.astype(str))
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.subplots()
    styles = ["-", "--", ":", "-."]
    colours = {s: f"C{i % 10}" for i, s in enumerate(names)}
    for j, r in enumerate(results):
        for s in names:
            ax.plot(
                r["time"].values,
                r["mass"].sel(species=s).values,
                styles[j % len(styles)],
                color=colours[s],
                label=f"{s} ({labels[j]})" if len(results) > 1 else s,
            )
    ax.set_xlabel(f"time [{results[0]['time'].attrs.get('units', '')}]")
    ax.set_ylabel(f"mass [{results[0]['mass'].attrs.get('units', 'mass')}]")
    ax.legend(fontsize=8, ncol=2)
    if title:
        ax.set_title(title)
    return fig


def plot_mass_bands(
    ensemble: Sequence[xr.Dataset],
    species: Sequence[str],
    *,
    reference: xr.Dataset | None = None,
    reference_label: str = "macro",
    title: str | None = None,
) -> Figure:
    """Ensemble mean +- one standard deviation (band) of each species' mass over time, with an
    optional deterministic ``reference`` Result drawn as a dashed line."""
    if len(ensemble) < 2:
        raise ValueError(f"an ensemble needs at least 2 Results, got {len(ensemble)}")
    times = ensemble[0]["time"].values
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.subplots()
    for i, s in enumerate(species):
        m = np.stack([r["mass"].sel(species=s).values for r in ensemble])
        mean, std = m.mean(axis=0), m.std(axis=0, ddof=1)
        c = f"C{i % 10}"
        ax.fill_between(times, mean - std, mean + std, color=c, alpha=0.3, linewidth=0)
        ax.plot(times, mean, color=c, label=f"{s}: micro mean +- sd ({len(ensemble)} seeds)")
        if reference is not None:
            ax.plot(
                reference["time"].values,
                reference["mass"].sel(species=s).values,
                "--",
                color=c,
                label=f"{s}: {reference_label}",
            )
    ax.set_xlabel(f"time [{ensemble[0]['time'].attrs.get('units', '')}]")
    ax.set_ylabel("mass")
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` as PNG (parent folders created), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    return path
