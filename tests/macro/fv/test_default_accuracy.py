"""The default finite-volume configuration meets the accuracy bound of issue 7 on a reduced case.

Reduced pollination: the first three rows only (cultivars 1, 2, 1, so B1, B2, B3, P1, P2 and W
all appear) and Par 1 until the swarm has crossed the third row. The default's masses are
compared with a run at four times its resolution (cells four times smaller in each direction and
steps four times shorter); the study in ``benchmarks/macro_accuracy.py`` shows the error falling
at an observed order of 1.5-2, so the fine run's own error is a small fraction of the default's.
Bounds: P1, P2, W within 1 %, B3 within 2 %.
"""

from __future__ import annotations

import pytest

from adrswarm.macro.fv.run import run
from adrswarm.options import FiniteVolumeOptions, MacroOptions
from adrswarm.scenarios import pollination

BOUNDS = {"P1": 0.01, "P2": 0.01, "W": 0.01, "B3": 0.02}


def reduced_case():
    return pollination(
        "par1",
        t_end=4.2,
        output_every=0.6,
        field_size=(38.0, 18.0),
        row_x=(7.0, 19.0, 31.0),
        row_cultivars=(1, 2, 1),
    )


@pytest.mark.slow
def test_default_is_within_the_bound_of_a_fine_run():
    sc = reduced_case()
    default = FiniteVolumeOptions()
    fine = default.model_copy(update={"refine": 4 * default.refine})
    got = run(sc, options=MacroOptions(method="fv", fv=default))["mass"].isel(time=-1)
    ref = run(sc, options=MacroOptions(method="fv", fv=fine))["mass"].isel(time=-1)
    for species, bound in BOUNDS.items():
        a, b = float(got.sel(species=species)), float(ref.sel(species=species))
        assert b > 0.1, f"{species} must be present in the reduced case"
        assert abs(a - b) <= bound * b, f"{species}: default {a:.5f} vs fine {b:.5f} (bound {bound:.0%})"
