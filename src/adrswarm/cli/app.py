"""``adrswarm app``: serve the interactive design page on a local address."""

from __future__ import annotations

import click

from adrswarm.cli.errors import common_options

__all__ = ["app_cmd"]

INSTALL_HINT = "the design page needs Panel; install it with: pip install 'adrswarm[app]'"


@click.command("app")
@click.argument("scenario", default="pollination")
@click.option("--param", "-p", multiple=True, help="Built-in scenario argument, KEY=VALUE.")
@click.option("--address", default="127.0.0.1", show_default=True, help="Interface to listen on.")
@click.option("--port", type=click.IntRange(0, 65535), default=5006, show_default=True, help="Port (0: a free one).")
@click.option("--show/--no-show", default=False, help="Open the page in a web browser.")
@click.option(
    "--seed",
    type=click.IntRange(0, 2**32 - 1),
    default=0,
    show_default=True,
    help="Seed of the micro verification runs.",
)
@common_options
def app_cmd(scenario, param, address, port, show, seed):
    """Serve the design page for SCENARIO (TOML file or built-in, default pollination): sliders
    for its decision variables, the macro preview, robot-constraint violations, micro
    verification and the policy and scenario files."""
    try:
        import panel  # noqa: F401
    except ImportError:
        raise click.ClickException(INSTALL_HINT) from None
    from adrswarm.app.server import serve
    from adrswarm.cli.errors import describe
    from adrswarm.scenarios import scenario_from_arg

    sc = scenario_from_arg(scenario, param)  # refused before the server starts
    # the page words refusals as this command line does
    serve(sc, scenario, address=address, port=port, show=show, seed=seed, describe=describe)
