r"""Figures of design studies: a sweep's objective over its variables, an optimizer's convergence.

A sweep Dataset (:func:`adrswarm.design.sweep`, ``kind = "sweep"``) of one variable is drawn
as the objective against it, of two as a heat map; infeasible points (``feasible`` false) are
drawn apart, as grey cells or red crosses on the lower edge, and the best feasible point is
starred. An optimization Dataset (:func:`adrswarm.design.optimize`, ``kind = "optimization"``)
is drawn as every evaluation's objective with the best-so-far line, over the variables' values.
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr
from matplotlib import colormaps
from matplotlib.figure import Figure

__all__ = ["plot_sweep", "plot_convergence", "study_kind"]

_INFEASIBLE = {"marker": "x", "color": "tab:red", "linestyle": "none"}


def study_kind(ds: xr.Dataset) -> str | None:
    """ "sweep", "optimization", or None for a Dataset that is not a design study."""
    kind = ds.attrs.get("kind")
    return kind if kind in ("sweep", "optimization") else None


def _objective(ds: xr.Dataset, objective: str | None) -> tuple[str, str, xr.DataArray]:
    from adrswarm.design.sweep import var_name

    senses = json.loads(ds.attrs.get("objectives", "{}"))
    if not senses:
        raise ValueError("the Dataset records no objectives (attribute 'objectives'); is it a sweep or optimization?")
    name = objective or next(iter(senses))
    if name not in senses:
        raise ValueError(f"objective {name!r} is not in the Dataset; it has {', '.join(senses)}")
    return name, senses[name], ds[var_name(name)]


def _best(values: np.ndarray, feasible: np.ndarray, sense: str) -> int | None:
    ok = feasible & np.isfinite(values)
    if not ok.any():
        return None
    masked = np.where(ok, values, -np.inf if sense == "max" else np.inf)
    return int(np.argmax(masked) if sense == "max" else np.argmin(masked))


def plot_sweep(ds: xr.Dataset, objective: str | None = None, *, title: str | None = None) -> Figure:
    """The objective of a sweep of one variable (a line) or two (a heat map), infeasible apart."""
    if study_kind(ds) != "sweep":
        raise ValueError(f"plot_sweep needs a sweep Dataset (kind = 'sweep'), got kind {ds.attrs.get('kind')!r}")
    name, sense, da = _objective(ds, objective)
    feasible = ds["feasible"].values.astype(bool)
    values = np.where(feasible, da.values, np.nan)
    dims = list(da.dims)
    labels = [ds[d].attrs.get("long_name", d) for d in dims]
    fig = Figure(figsize=(7.0, 4.8), layout="constrained")
    ax = fig.subplots()
    best = _best(values.ravel(), feasible.ravel(), sense)
    if len(dims) == 1:
        x = ds[dims[0]].values
        ax.plot(x[feasible], values[feasible], "o-", color="C0", label=f"{name} (feasible)")
        if (~feasible).any():
            ax.plot(
                x[~feasible],
                np.zeros((~feasible).sum()),
                transform=ax.get_xaxis_transform(),
                clip_on=False,
                label="infeasible",
                **_INFEASIBLE,
            )
        if best is not None:
            ax.plot(
                x[best],
                values[best],
                "*",
                color="gold",
                markeredgecolor="k",
                markersize=14,
                label=f"best ({sense}): {values[best]:.4g} at {x[best]:.4g}",
            )
        ax.set_xlabel(labels[0])
        ax.set_ylabel(name)
    elif len(dims) == 2:
        y, x = ds[dims[0]].values, ds[dims[1]].values
        cmap = colormaps["viridis"].with_extremes(bad="0.8")  # infeasible cells grey
        mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(values), cmap=cmap, shading="nearest")
        fig.colorbar(mesh, ax=ax, label=name)
        bad = np.argwhere(~feasible)
        if len(bad):
            ax.plot(x[bad[:, 1]], y[bad[:, 0]], label="infeasible", **_INFEASIBLE)
        if best is not None:
            i, j = np.unravel_index(best, values.shape)
            ax.plot(
                x[j],
                y[i],
                "*",
                color="gold",
                markeredgecolor="k",
                markersize=16,
                label=f"best ({sense}): {values[i, j]:.4g}",
            )
        ax.set_xlabel(labels[1])
        ax.set_ylabel(labels[0])
    else:
        raise ValueError(
            f"a sweep figure shows one or two variables; this sweep has {len(dims)} "
            f"({', '.join(labels)}): select values of the others first (ds.sel(...))"
        )
    ax.legend(fontsize=8)
    n_bad = int((~feasible).sum())
    ax.set_title(
        title or f"sweep of {name} ({ds.attrs.get('model', '?')} model, {feasible.size} points, {n_bad} infeasible)",
        fontsize=10,
    )
    return fig


def plot_convergence(ds: xr.Dataset, *, title: str | None = None) -> Figure:
    """An optimization's objective per evaluation with the best-so-far line, and each variable's
    value per evaluation (one panel each); infeasible evaluations are red crosses."""
    if study_kind(ds) != "optimization":
        raise ValueError(
            f"plot_convergence needs an optimization Dataset (kind = 'optimization'), got kind {ds.attrs.get('kind')!r}"
        )
    from adrswarm.design.sweep import var_name

    name, sense, da = _objective(ds, ds.attrs.get("objective"))
    variables = list(json.loads(ds.attrs.get("variables", "{}")))
    n = ds.sizes["evaluation"]
    e = np.arange(n)
    feasible = ds["feasible"].values.astype(bool)
    values = np.where(feasible, da.values, np.nan)
    fig = Figure(figsize=(7.5, 3.2 + 1.6 * len(variables)), layout="constrained")
    axes = fig.subplots(1 + len(variables), 1, sharex=True, squeeze=False)[:, 0]
    ax = axes[0]
    ax.plot(e[feasible], values[feasible], "o", color="C0", markersize=4, label="evaluation")
    running = np.fmax.accumulate if sense == "max" else np.fmin.accumulate
    ax.plot(e, running(values), "-", color="k", label=f"best so far ({sense})")
    if (~feasible).any():
        ax.plot(
            e[~feasible],
            np.zeros((~feasible).sum()),
            transform=ax.get_xaxis_transform(),
            clip_on=False,
            label="infeasible",
            **_INFEASIBLE,
        )
    ax.set_ylabel(name)
    ax.legend(fontsize=8)
    ax.set_title(
        title or f"{ds.attrs.get('method', '?')} on {name}: {n} evaluations; {ds.attrs.get('message', '')}"[:110],
        fontsize=10,
    )
    for ax, v in zip(axes[1:], variables):
        x = ds[var_name(v)].values
        ax.plot(e[feasible], x[feasible], "o", color="C1", markersize=3)
        ax.plot(e[~feasible], x[~feasible], **_INFEASIBLE, markersize=4)
        ax.set_ylabel(v)
    axes[-1].set_xlabel("evaluation")
    return fig
