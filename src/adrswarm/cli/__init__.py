"""The ``adrswarm`` command line. Subcommands import their modules on first use, so ``--help``
is fast; each lives in the module of this package named after what it does.
"""

from __future__ import annotations

import click

from adrswarm.cli.errors import common_options, run_main

__all__ = ["main"]


def _run():
    from adrswarm.cli.run import run_cmd

    return run_cmd


def _validate():
    from adrswarm.cli.run import validate_cmd

    return validate_cmd


def _info():
    from adrswarm.cli.run import info_cmd

    return info_cmd


def _compare():
    from adrswarm.cli.run import compare_cmd

    return compare_cmd


def _plot():
    from adrswarm.cli.plot import plot_cmd

    return plot_cmd


def _animate():
    from adrswarm.cli.animate import animate_cmd

    return animate_cmd


def _reproduce():
    from adrswarm.cli.reproduce import reproduce_cmd

    return reproduce_cmd


def _policy():
    from adrswarm.cli.policy import policy_cmd

    return policy_cmd


def _sweep():
    from adrswarm.cli.design import sweep_cmd

    return sweep_cmd


def _optimize():
    from adrswarm.cli.design import optimize_cmd

    return optimize_cmd


def _campaign():
    from adrswarm.cli.campaign import campaign_cmd

    return campaign_cmd


def _warmup():
    from adrswarm.cli.warmup import warmup_cmd

    return warmup_cmd


def _app():
    from adrswarm.cli.app import app_cmd

    return app_cmd


#: name -> (loader of the click command, one-line help shown by ``adrswarm --help``)
COMMANDS = {
    "run": (_run, "Run a model on a scenario file or built-in and save the Result."),
    "validate": (_validate, "Check a scenario file and list every problem."),
    "info": (_info, "Print versions, threads and numba settings."),
    "compare": (_compare, "Compare two saved Results (eps per species and time)."),
    "plot": (_plot, "Plot a saved Result: fields and masses."),
    "animate": (_animate, "Animate a saved Result (GIF or MP4), tracked robots on top."),
    "reproduce": (_reproduce, "Reproduce the paper's figures and tables."),
    "policy": (_policy, "Export the per-robot control policy of a scenario."),
    "sweep": (_sweep, "Sweep parameters with the macro model."),
    "optimize": (_optimize, "Optimize parameters for an objective."),
    "campaign": (_campaign, "Fly several flights over one field, with feedback."),
    "app": (_app, "Serve the interactive design page on 127.0.0.1."),
    "warmup": (_warmup, "Compile the kernels ahead of the first run, in parallel processes."),
}


class _LazyGroup(click.Group):
    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        # Every command's errors, and its logging set-up, go through one place (cli/errors.py).
        return run_main(self, click.Group.main, args, prog_name, complete_var, standalone_mode, extra)

    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        load, help_text = COMMANDS[name]
        try:
            return load()
        except ImportError as exc:
            reason = str(exc)

            @click.command(name=name, help=f"{help_text} (unavailable: {reason})")
            def _unavailable():
                raise click.ClickException(f"'{name}' is not available in this installation: {reason}")

            return _unavailable

    def format_commands(self, ctx, formatter):
        rows = [(name, help_text) for name, (_, help_text) in COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=_LazyGroup)
@click.version_option(package_name="adrswarm")
@common_options
def main():
    """adrswarm: design robot-swarm control policies with advection-diffusion-reaction models."""


if __name__ == "__main__":
    main()
