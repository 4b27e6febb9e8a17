"""Command-line inputs checked before any work: numbers, seeds and output paths."""

from __future__ import annotations

import math
from pathlib import Path

import click

__all__ = ["FiniteFloat", "SEED", "check_outputs", "check_folder", "require_numbers", "r_e_option"]

#: Seeds are non-negative 63-bit integers (a fresh seed is ``secrets.randbits(63)``).
SEED = click.IntRange(0, 2**63 - 1)


class FiniteFloat(click.ParamType):
    """A finite number, optionally ``> low`` (``strict``) or ``>= low``; nan and inf are refused."""

    name = "number"

    def __init__(self, low: float | None = None, strict: bool = False):
        self.low, self.strict = low, strict

    def convert(self, value, param, ctx):
        if isinstance(value, float) and math.isfinite(value):
            number = value
        else:
            try:
                number = float(value)
            except (TypeError, ValueError):
                self.fail(f"{value!r} is not a number", param, ctx)
            if not math.isfinite(number):
                self.fail(f"must be a finite number, got {value!r}", param, ctx)
        if self.low is not None and (number <= self.low if self.strict else number < self.low):
            self.fail(f"must be {'>' if self.strict else '>='} {self.low:g}, got {number:g}", param, ctx)
        return number


def r_e_option(what: str = "Sensing radius"):
    """``--r-e``, the sensing radius of a policy [length], declared once for every command."""
    return click.option(
        "--r-e",
        "r_e",
        type=FiniteFloat(0, strict=True),
        default=None,
        help=f"{what} [length] (default: options.micro.r_e, else sigma).",
    )


def check_outputs(*paths, overwrite: bool) -> None:
    """Refuse, before any work, every output that could not be written at the end
    (:func:`adrswarm.atomic.check_writable`); ``None`` entries are skipped."""
    from adrswarm.atomic import check_writable

    for path in paths:
        if path is not None:
            check_writable(path, overwrite=overwrite, hint="--overwrite")


def check_folder(path) -> None:
    """Refuse, before any work, an output folder that could not be made or written: its nearest
    existing ancestor must be a writable directory (the command creates the rest)."""
    from adrswarm.atomic import OutputPathError, check_writable

    folder = Path(path)
    existing = next(p for p in (folder, *folder.parents) if p.exists() or p == Path("."))
    if not existing.is_dir():
        raise OutputPathError(f"output folder {str(folder)!r}: {str(existing)!r} is not a directory")
    check_writable(existing / "reproduction.md", what="output folder")


def require_numbers(ds, path) -> None:
    """Refuse a Result with no finite value in its fields or masses (a failed run, a damaged
    file): comparing it prints ``nan`` and drawing it gives blank panels. Exit 1, one line."""
    import numpy as np

    for name in ("concentration", "mass"):
        if name in ds and ds[name].size and not np.isfinite(ds[name].values).any():
            raise click.ClickException(
                f"{path}: every value of {name} is NaN or infinite, so there is nothing to compare or draw "
                "(was the run that wrote it stopped or broken?)"
            )
