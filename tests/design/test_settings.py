"""RunSettings: the run arguments every study takes the same way, as one dataclass or as keywords."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrswarm.design import Objective, RunSettings, campaign, ensemble, optimize, sweep
from adrswarm.design.best_fixed import best_fixed_policy
from adrswarm.design.controllers import FixedPolicy


def _b():
    return Objective("B", lambda r: float(r["mass"].sel(species="B").values[-1]), "max")


def test_a_sweep_with_settings_equals_the_sweep_with_keywords(chains, client, tmp_path):
    # B(T) = k T exp(-k T) for the chain A -> B -> C with both rates k (A0 = 1)
    vary, T = {"reactions[*].k": [1.0, 2.0]}, 0.5
    keywords = sweep(chains(T), vary, [_b()], model="wellmixed", options={"rtol": 1e-9}, cache=False, client=client)
    settings = RunSettings(model="wellmixed", options={"rtol": 1e-9}, cache=False, client=client)
    given = sweep(chains(T), vary, [_b()], settings=settings)
    np.testing.assert_array_equal(keywords["B"].values, given["B"].values)
    assert given["B"].values == pytest.approx([k * T * math.exp(-k * T) for k in (1.0, 2.0)], rel=1e-6)
    for key in ("model", "options", "ties", "constraints"):
        assert keywords.attrs[key] == given.attrs[key]
    assert given.attrs["model"] == "wellmixed" and given.attrs["options"] == '{"rtol": 1e-09}'


def test_the_defaults_of_each_study_stay_its_own():
    assert RunSettings.resolve(None, {}, "sweep", "macro").model == "macro"
    assert RunSettings.resolve(None, {}, "ensemble", "micro").model == "micro"
    # a model the settings name wins over the study's default
    assert RunSettings.resolve(RunSettings(model="wellmixed"), {}, "ensemble", "micro").model == "wellmixed"


def test_unknown_keywords_both_ways_and_cluster_settings_of_a_campaign_are_refused(chains):
    with pytest.raises(TypeError, match=r"sweep\(\) got an unexpected keyword argument 'modle' \(run settings: cache"):
        sweep(chains(), {"reactions[*].k": [1.0]}, [_b()], modle="wellmixed")
    with pytest.raises(TypeError, match=r"ensemble\(\) takes settings=RunSettings\(...\) or its keywords, not both"):
        ensemble(chains(), [_b()], settings=RunSettings(model="wellmixed"), workers=1)
    with pytest.raises(TypeError, match="settings must be a RunSettings, got dict"):
        optimize(chains(), [], _b(), settings={"model": "wellmixed"})
    with pytest.raises(TypeError, match=r"campaign\(\) runs its flights in this process: cache, workers do not apply"):
        campaign(chains(), FixedPolicy({}), flights=1, progress_objective=_b(), cache=False, workers=2)
    with pytest.raises(TypeError, match=r"best_fixed_policy\(\) runs its flights in this process: client"):
        best_fixed_policy(chains(), [{}], flights=1, progress_objective=_b(), settings=RunSettings(client=object()))
