"""Masses over time: one line per species and Result, and ensemble bands (mean +- sd)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from adrswarm.plot.common import as_results, labels_for

__all__ = ["plot_masses", "plot_mass_bands"]


def plot_masses(
    results: Sequence[xr.Dataset] | xr.Dataset,
    species: Sequence[str] | None = None,
    *,
    labels: Sequence[str] | None = None,
    title: str | None = None,
) -> Figure:
    """Total mass of each species against time, one line style per Result."""
    results = as_results(results)
    labels = labels_for(results, labels)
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
