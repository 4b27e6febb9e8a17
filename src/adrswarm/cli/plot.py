"""``adrswarm plot``: figures of saved Results."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from adrswarm.cli.args import FiniteFloat, check_outputs
from adrswarm.cli.errors import common_options, say
from adrswarm.plot import panel_list, plot_fields, plot_masses, save_figure

__all__ = ["plot_cmd"]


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
    help="Output prefix (default: first RESULT without .nc): PREFIX_fields.png, PREFIX_masses.png.",
)
@click.option(
    "--shared",
    type=click.Choice(["row", "all"]),
    default="row",
    show_default=True,
    help="Colour scale shared per row (same species and time) or over all panels.",
)
@click.option("--masses/--no-masses", default=True, help="Also draw masses over time.")
@common_options
def plot_cmd(results, species, times, out, shared, masses):
    """Replot saved RESULTS (NetCDF): fields at chosen times and species, masses over time.

    With several RESULTS, each is a column and every row shares its colour scale.
    """
    from adrswarm.result import load_result

    prefix = Path(out) if out else Path(results[0]).with_suffix("")
    fields_png, masses_png = Path(f"{prefix}_fields.png"), Path(f"{prefix}_masses.png")
    check_outputs(fields_png, masses_png if masses else None, overwrite=True)  # figures are redrawn
    data = [load_result(p) for p in results]
    labels = [f"{Path(p).stem} ({d.attrs.get('model', '?')})" for p, d in zip(results, data)]
    names = list(species) or [
        s for s in data[0]["species"].values.astype(str) if float(np.abs(data[0]["mass"].sel(species=s)).max()) > 0
    ]
    chosen = list(times) or [float(data[0]["time"].values[-1])]
    try:
        fig = plot_fields(data, panel_list(names, chosen), labels=labels, shared=shared)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    written = [save_figure(fig, fields_png)]
    if masses:
        written.append(save_figure(plot_masses(data, names, labels=labels), masses_png))
    say("wrote " + ", ".join(str(w) for w in written))
