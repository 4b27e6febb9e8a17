"""``adrswarm reproduce``: the paper's figures and tables in one command."""

from __future__ import annotations

import sys

import click

from adrswarm.cli.args import check_folder
from adrswarm.cli.errors import common_options, progress_enabled, say
from adrswarm.reproduce import STEPS, reproduce

__all__ = ["reproduce_cmd"]


@click.command("reproduce")
@click.argument("targets", nargs=-1, required=True, type=click.Choice([*STEPS, "all"]))
@click.option(
    "--out",
    "-o",
    type=click.Path(file_okay=False),
    required=True,
    help="Folder for results/, figures/, sections/ and reproduction.md.",
)
@click.option("--quick", is_flag=True, help="Reduced sizes (tiny N, few seeds): the CI smoke test.")
@click.option(
    "--workers", type=click.IntRange(min=1), default=None, help="Worker processes for the simulations (default 2)."
)
@click.option("--scheduler", default=None, help="Address of a running Dask scheduler (default: a LocalCluster).")
@click.option(
    "--docs",
    type=click.Path(file_okay=False),
    default=None,
    help="Also write DOCS/reproduction.md and DOCS/figures/ (e.g. --docs docs).",
)
@click.option("--progress/--no-progress", default=True, help="Progress bars and stage messages on stderr.")
@click.option(
    "--stand-in",
    "stand_in",
    multiple=True,
    metavar="MODEL=OTHER",
    help="Development only: run OTHER in place of MODEL (e.g. micro=wellmixed); the report says so.",
)
@common_options
def reproduce_cmd(targets, out, quick, workers, scheduler, docs, progress, stand_in):
    """Reproduce the paper's TARGETS (fig2 fig3 fig4 fig5 fig6 variability sensitivity, or all).

    Runs are cached in OUT/results, so an interrupted reproduction resumes where it stopped.
    """
    subs = {}
    for pair in stand_in:
        model, _, other = pair.partition("=")
        if model not in ("micro", "macro") or other not in ("micro", "macro", "wellmixed"):
            raise click.BadParameter(
                f"{pair!r}: expected micro=OTHER or macro=OTHER, OTHER in micro, macro, wellmixed",
                param_hint="--stand-in",
            )
        subs[model] = other
    for folder in (out, docs):
        if folder is not None:
            check_folder(folder)
    report, failed = reproduce(
        list(targets),
        out,
        quick=quick,
        workers=workers,
        progress=progress_enabled(progress),
        docs=docs,
        command="adrswarm reproduce " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else None,
        stand_in=subs or None,
        scheduler=scheduler,
    )
    say(f"report: {report}")
    if failed:
        raise click.ClickException("steps failed: " + "; ".join(f"{k}: {v}" for k, v in failed.items()))
