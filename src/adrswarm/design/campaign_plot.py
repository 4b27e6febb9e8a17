r"""Figure of campaign summaries (:func:`adrswarm.design.campaign.campaign`): progress, waste and
robots per flight, one line per campaign, so a feedback campaign and a fixed policy can be read
side by side. Built on ``matplotlib.figure.Figure`` (no pyplot, no global backend change).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import xarray as xr
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from adrswarm.atomic import atomic_path

__all__ = ["campaign_figure", "plot_campaign"]


def campaign_figure(summaries: Sequence[xr.Dataset], labels: Sequence[str] | None = None) -> Figure:
    """Panels over the flight number: the measured progress (and the controller's prediction,
    dashed; the target, dotted), the cumulative waste and, only when some campaign loses robots
    (its count of robots flown changes), the robots flown; a constant count gets no panel."""
    labels = (
        list(labels)
        if labels is not None
        else [ds.attrs.get("controller", f"campaign {i + 1}") for i, ds in enumerate(summaries)]
    )
    if len(labels) != len(summaries):
        raise ValueError(f"give one label per summary: {len(summaries)} summaries, {len(labels)} labels")
    lost = any(len(set(ds["robots_flown"].values.tolist())) > 1 for ds in summaries)
    fig = Figure(figsize=(12, 3.8) if lost else (8.5, 3.8), layout="constrained")
    axes = fig.subplots(1, 3 if lost else 2)
    ax_p, ax_w = axes[:2]
    ax_r = axes[2] if lost else None
    for ds, label in zip(summaries, labels):
        flight = ds["flight"].values
        (line,) = ax_p.plot(flight, ds["progress"].values, "o-", label=label)
        if ds["predicted"].notnull().any():
            ax_p.plot(flight, ds["predicted"].values, "x--", color=line.get_color(), alpha=0.7)
        ax_w.plot(flight, ds["total_waste"].values, "o-", color=line.get_color())
        if ax_r is not None:
            ax_r.plot(flight, ds["robots_flown"].values, "o-", color=line.get_color())
        target = ds.attrs.get("target", "none")
        if target != "none":
            ax_p.axhline(float(target), color="grey", linestyle=":")
    progress = summaries[0].attrs.get("progress_objective", "progress") if summaries else "progress"
    ax_p.set(xlabel="flight", ylabel=f"{progress} after the flight", title="measured (o), predicted (x)")
    ax_w.set(xlabel="flight", ylabel="waste so far", title="cumulative waste")
    if ax_r is not None:
        ax_r.set(xlabel="flight", ylabel="robots", title="robots flown")
    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_p.legend(fontsize="small")
    return fig


def plot_campaign(
    summaries: Sequence[xr.Dataset],
    path: str | Path,
    labels: Sequence[str] | None = None,
    overwrite: bool = False,
    dpi: int = 110,
) -> Path:
    """Write :func:`campaign_figure` to ``path`` (format from its suffix) atomically."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --overwrite) to replace it")
    fig = campaign_figure(summaries, labels)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    return path
