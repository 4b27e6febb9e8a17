"""``adrswarm warmup``: compile the kernels before the first run, in parallel processes."""

from __future__ import annotations

import click

from adrswarm.cli.errors import common_options

__all__ = ["warmup_cmd"]


@click.command("warmup")
@click.argument("scenarios", nargs=-1)
@click.option(
    "--workers",
    "-w",
    type=click.IntRange(min=1),
    default=None,
    help="Processes compiling at once (default: one per core).",
)
@click.option("--progress/--no-progress", default=None, help="Progress bar (default: on in a terminal).")
@common_options
def warmup_cmd(scenarios, workers, progress):
    """Compile the kernels SCENARIOS use (built-in names or TOML files; default: pollination) in
    every model, so that later runs, test workers and Dask workers load them from the cache."""
    import sys
    import time

    from adrswarm.warmup import warm_up

    start = time.perf_counter()
    show = sys.stderr.isatty() if progress is None else progress
    cases = warm_up(list(scenarios) or ["pollination"], workers=workers, progress=show)
    ran = sum(1 for _, _, skipped in cases if skipped is None)
    click.echo(
        f"warm-up: {ran} of {len(cases)} runs compiled or loaded their kernels in {time.perf_counter() - start:.0f} s"
    )
