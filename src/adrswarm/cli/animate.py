"""``adrswarm animate``: a flight frame by frame, as a GIF or MP4."""

from __future__ import annotations

from pathlib import Path

import click

from adrswarm.cli.args import FiniteFloat, check_outputs
from adrswarm.cli.errors import common_options, progress_enabled, say
from adrswarm.cli.plot import default_species, result_labels, z_option

__all__ = ["animate_cmd"]


@click.command("animate")
@click.argument("result", type=click.Path(exists=True, dir_okay=False))
@click.argument("other", required=False, type=click.Path(exists=True, dir_okay=False))
@click.option(
    "--out",
    "-o",
    type=click.Path(dir_okay=False),
    required=True,
    help="Animation file: .gif (always available) or .mp4 (needs ffmpeg).",
)
@click.option(
    "--species", "-s", multiple=True, help="Species to draw, one row each (default: every species with mass)."
)
@click.option("--fps", type=FiniteFloat(0.0, strict=True), default=8.0, show_default=True, help="Frames per second.")
@click.option("--dpi", type=click.IntRange(20, 600), default=80, show_default=True, help="Resolution of the frames.")
@z_option
@click.option(
    "--difference/--no-difference",
    default=True,
    show_default=True,
    help="With OTHER, add the column RESULT - OTHER (diverging, symmetric scale).",
)
@click.option("--progress/--no-progress", default=None, help="Progress bar (default: on in a terminal).")
@common_options
def animate_cmd(result, other, out, species, fps, dpi, z, difference, progress):
    """Animate saved RESULT (and OTHER beside it, with the difference) one frame per output time.

    Each species is a row with one colour scale over the whole flight; robots tracked by a micro
    run (run --track N) are drawn over the fields, coloured by species.
    """
    from adrswarm.plot.animate import FORMATS, animate
    from adrswarm.result import load_result

    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise click.BadParameter(f"{out} must end in {' or '.join(FORMATS)}", param_hint="'--out'")
    check_outputs(out, overwrite=True)
    paths = [result] + ([other] if other else [])
    data = [load_result(p) for p in paths]
    names = list(species) or default_species(data[0])
    written = animate(
        data,
        out,
        species=names,
        labels=result_labels(paths, data),
        difference=difference and len(data) == 2,
        z=z,
        fps=fps,
        dpi=dpi,
        progress=progress_enabled(progress),
    )
    say(f"wrote {written} ({data[0].sizes['time']} frames)")
