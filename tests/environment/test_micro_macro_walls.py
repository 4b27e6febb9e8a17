"""Micro and macro agree, within sampling error, on a flow around an obstacle."""

from __future__ import annotations

import numpy as np

import adrswarm
from box_scenarios import box_scenario


def test_a_drift_held_by_an_obstacle_micro_against_fv():
    # robots drift at v = 1 along x through a channel (open ends, reflecting sides) into a block
    # across its middle; those in its shadow are held against its face until diffusion (D = 0.01)
    # takes them past its corners. Compared: the fraction held in front of it and the fraction
    # past it at t = 2, one micro run of n robots against the FV model.
    n = 20_000
    s = box_scenario(
        domain={"lower": [0.0, 0.0], "upper": [4.0, 1.0], "boundary": [["open", "open"], "reflecting"]},
        obstacles=[{"shape": "rectangle", "lower": [1.0, 0.3], "upper": [1.5, 0.7]}],
        motions={"m": {"velocity": [1.0, 0.0], "D_act": 0.01}},
        initial=[
            {
                "species": "A",
                "concentration": 1.0,
                "region": {"shape": "rectangle", "lower": [0.0, 0.0], "upper": [0.5, 1.0]},
            }
        ],
        population={"n_robots": n},
        time={"dt": 0.005, "t_end": 2.0, "output_times": [2.0]},
        output={"cells": [40, 10]},
    )
    micro = adrswarm.simulate(s, model="micro", seed=7)
    macro = adrswarm.simulate(s, model="macro", method="fv", fv={"refine": 4})
    x = s.grid.axis_centers(0)
    y = s.grid.axis_centers(1)
    front = (x[None, :] < 1.0) & (x[None, :] > 0.5) & (np.abs(y[:, None] - 0.5) < 0.2)
    past = np.broadcast_to(x[None, :] > 1.5, front.shape)
    for region in (front, past):
        m = [float(r["concentration"].values[-1, 0][region].sum() * s.grid.cell_volume) for r in (micro, macro)]
        total = float(s.mass * n)
        p = m[0] / total
        # binomial standard error of a fraction p of n robots; the FV scheme's own error at
        # this resolution (h = 0.025, numerical diffusion v h / 2 against D = 0.01) allowed as 1 %
        se = np.sqrt(p * (1 - p) / n)
        assert abs(m[0] - m[1]) / total < 3 * se + 0.01, (region.sum(), m, se)
