"""Gradients of the macro model and optimal-control design of whole fields (docs/optimal-control.md).

* :mod:`~adrswarm.adjoint.controls`: designed fields (values on a grid, piecewise constant or
  linear, over x, y, z, t) and constants, and the flat control vector;
* :mod:`~adrswarm.adjoint.flux`: the flux scheme of the finite-volume method in JAX, the model
  that is differentiated;
* :mod:`~adrswarm.adjoint.discrete`: its discrete adjoint written by hand in numba (the default
  gradient; JAX's reverse mode is its check);
* :mod:`~adrswarm.adjoint.gradient`: value and gradient of an objective of the run.

JAX is an optional dependency (``pip install 'adrswarm[design]'``); it is imported on first use.
"""

from adrswarm.adjoint.controls import Constant, ControlField, Controls

__all__ = ["Constant", "ControlField", "Controls"]
