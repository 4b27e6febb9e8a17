"""One error path for the commands: a known input error becomes its message on stderr, exit 1."""

from __future__ import annotations

import functools
import sys

import click

__all__ = ["fail_cleanly"]


def fail_cleanly(func=None, *, also: tuple[type[Exception], ...] = (), prefix: str = ""):
    """Wrap a click command so that ScenarioError, PolicyError and the exception types ``also``
    print ``prefix`` and their message and exit 1 instead of showing a traceback."""

    def wrap(command):
        @functools.wraps(command)
        def wrapper(*args, **kwargs):
            from adrswarm.policy import PolicyError
            from adrswarm.scenario import ScenarioError

            try:
                return command(*args, **kwargs)
            except (ScenarioError, PolicyError, *also) as exc:
                click.echo(f"{prefix}{exc}", err=True)
                sys.exit(1)

        return wrapper

    return wrap(func) if func is not None else wrap
