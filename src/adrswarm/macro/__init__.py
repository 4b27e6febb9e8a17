"""The macro-continuous model: the ADR PDEs (7) of docs/model.md section 3, whose cost does not
depend on the number of robots.

Two methods, chosen by ``options.macro.method``: ``"fv"`` (the default; finite volumes on grids,
:mod:`adrswarm.macro.fv`) and ``"paper"`` / ``"sph"`` (smoothed particle hydrodynamics,
:mod:`adrswarm.macro.sph`). :mod:`adrswarm.macro.run` dispatches ``check`` and ``run`` to them.
"""
