"""The macro model's entry points: ``check`` and ``run`` dispatched to the chosen method.

``options.method`` names the method: ``"fv"`` goes to :mod:`adrswarm.macro.fv.run`, ``"paper"``
and ``"sph"`` to :mod:`adrswarm.macro.sph.run`. Each method module is imported on first use.
"""

from __future__ import annotations

import xarray as xr

from adrswarm.options.macro import MacroOptions

__all__ = ["check", "run", "method_module"]


def method_module(options: MacroOptions):
    """The module (with ``check`` and ``run``) of the method ``options.method``."""
    if options.method == "fv":
        from adrswarm.macro.fv import run as module
    else:
        from adrswarm.macro.sph import run as module
    return module


def check(scenario, options: MacroOptions) -> list[str]:
    """Every reason the macro model cannot run ``scenario`` with ``options`` (empty: it can)."""
    return method_module(options).check(scenario, options)


def run(scenario, *, seed=None, progress=False, options: MacroOptions) -> xr.Dataset:
    """Solve eq. (7) for ``scenario`` with the chosen method; returns a Result."""
    return method_module(options).run(scenario, seed=seed, progress=progress, options=options)
