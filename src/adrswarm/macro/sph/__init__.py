"""The SPH method of the macro model (``method="paper"`` or ``"sph"``; docs/model.md section 4).

Modules: ``smoothing`` (the cubic-spline smoothing kernel), ``particles`` (lattices, particle sets,
neighbour structure), ``coupling`` (cross-set interpolation), ``system`` (the semi-discrete system
and its stepping), ``stability`` (stable steps), ``compiled`` (numba code), ``run`` (``check``
and ``run``).
"""
