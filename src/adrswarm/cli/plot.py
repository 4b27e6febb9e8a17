"""``adrswarm plot``: figures of saved Results and design studies."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from adrswarm.cli.args import FiniteFloat, check_outputs, require_numbers
from adrswarm.cli.errors import common_options, say

__all__ = ["plot_cmd", "default_species", "result_labels", "z_option"]

#: ``--z``, shared by ``plot`` and ``animate``.
z_option = click.option(
    "--z",
    "z",
    type=FiniteFloat(),
    default=None,
    help="3-D Results: the z of the slice drawn (default: the middle cell).",
)


def default_species(ds) -> list[str]:
    """Every species of ``ds`` with mass at some output time."""
    return [s for s in ds["species"].values.astype(str) if float(np.abs(ds["mass"].sel(species=s)).max()) > 0]


def result_labels(paths, data) -> list[str]:
    """Each file's stem, with its model when the stem does not already say it."""
    labels = []
    for p, d in zip(paths, data):
        stem, model = Path(p).stem, str(d.attrs.get("model", "?"))
        labels.append(stem if stem == model else f"{stem} ({model})")
    return labels


@click.command("plot")
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--species", "-s", multiple=True, help="Species to draw (default: every species with mass).")
@click.option(
    "--time",
    "-t",
    "times",
    multiple=True,
    type=FiniteFloat(),
    help="Output time(s) of the fields (default: last).",
)
@click.option(
    "--out",
    "-o",
    type=click.Path(),
    default=None,
    help="Output prefix (default: first RESULT without .nc): PREFIX_fields.png, PREFIX_masses.png "
    "(a sweep: PREFIX_sweep.png; an optimization: PREFIX_convergence.png).",
)
@click.option(
    "--shared",
    type=click.Choice(["row", "all"]),
    default="row",
    show_default=True,
    help="Colour scale shared per row (same species and time) or over all panels.",
)
@click.option(
    "--difference/--no-difference",
    default=True,
    show_default=True,
    help="With two RESULTS on one grid, add the column A - B (diverging, symmetric scale).",
)
@z_option
@click.option("--objective", default=None, help="Sweep or optimization: the objective drawn (default: the first).")
@click.option("--masses/--no-masses", default=True, help="Also draw masses over time.")
@common_options
def plot_cmd(results, species, times, out, shared, difference, z, objective, masses):
    """Replot saved RESULTS (NetCDF): fields at chosen times and species, masses over time.

    With several RESULTS, each is a column and every row shares its colour scale; with two, a
    third column shows A - B. 1-D Results are drawn as lines over x, 3-D Results as the slice
    through the middle (or --z). A file written by 'adrswarm sweep' is drawn as its objective
    against one variable or as a heat map over two (infeasible points apart); one written by
    'adrswarm optimize' as its convergence.
    """
    from adrswarm.plot import (
        panel_list,
        plot_convergence,
        plot_fields,
        plot_masses,
        plot_sweep,
        save_figure,
        study_kind,
    )
    from adrswarm.result import load_result

    prefix = Path(out) if out else Path(results[0]).with_suffix("")
    data = [load_result(p) for p in results]
    kind = study_kind(data[0])
    if kind is not None:
        if len(data) > 1:
            raise click.UsageError(f"a {kind} file is plotted on its own, got {len(data)} files")
        png = Path(f"{prefix}_{'sweep' if kind == 'sweep' else 'convergence'}.png")
        check_outputs(png, overwrite=True)
        fig = plot_sweep(data[0], objective) if kind == "sweep" else plot_convergence(data[0])
        say(f"wrote {save_figure(fig, png)}")
        return
    for path, ds in zip(results, data):
        require_numbers(ds, path)
    fields_png, masses_png = Path(f"{prefix}_fields.png"), Path(f"{prefix}_masses.png")
    check_outputs(fields_png, masses_png if masses else None, overwrite=True)  # figures are redrawn
    labels = result_labels(results, data)
    names = list(species) or default_species(data[0])
    chosen = list(times) or [float(data[0]["time"].values[-1])]
    try:
        fig = plot_fields(
            data, panel_list(names, chosen), labels=labels, shared=shared, difference=difference and len(data) == 2, z=z
        )
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    written = [save_figure(fig, fields_png)]
    if masses:
        written.append(save_figure(plot_masses(data, names, labels=labels), masses_png))
    say("wrote " + ", ".join(str(w) for w in written))
