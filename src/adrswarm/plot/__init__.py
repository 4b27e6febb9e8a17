"""Figures and animations of saved Results and design studies (matplotlib, no pyplot).

One module per concept: :mod:`~adrswarm.plot.fields` (fields side by side with an A - B column,
1-D profiles, 3-D slices), :mod:`~adrswarm.plot.masses` (masses over time, ensemble bands),
:mod:`~adrswarm.plot.design` (sweeps and an optimizer's convergence),
:mod:`~adrswarm.plot.animate` (a flight frame by frame with tracked robots) and
:mod:`~adrswarm.plot.common` (labels, slices, colour limits, the atomic save).
"""

from __future__ import annotations

from adrswarm.plot.animate import AnimationError, animate
from adrswarm.plot.common import save_figure
from adrswarm.plot.design import plot_convergence, plot_sweep, study_kind
from adrswarm.plot.fields import panel_list, plot_fields, plot_profiles
from adrswarm.plot.masses import plot_mass_bands, plot_masses

__all__ = [
    "plot_fields",
    "plot_profiles",
    "plot_masses",
    "plot_mass_bands",
    "plot_sweep",
    "plot_convergence",
    "study_kind",
    "animate",
    "AnimationError",
    "save_figure",
    "panel_list",
]
