"""Monte Carlo ensembles: seeds, Student-t intervals, and deterministic members."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrswarm.design import confidence_interval, ensemble, objectives
from adrswarm.design.ensemble import member_seeds


def test_student_t_interval_against_the_table():
    mean, low, high = confidence_interval([1.0, 2.0, 3.0, 4.0, 5.0], level=0.95)
    # s = sqrt(2.5); t_{0.975, 4} = 2.776445 (statistical tables), so half-width = 1.963.
    half = 2.776445 * math.sqrt(2.5) / math.sqrt(5)
    assert mean == 3.0
    assert (low, high) == pytest.approx((3.0 - half, 3.0 + half), rel=1e-6)
    assert confidence_interval([2.0, math.nan, 2.0]) == (2.0, 2.0, 2.0)
    assert math.isnan(confidence_interval([1.0])[1])
    with pytest.raises(ValueError, match="level"):
        confidence_interval([1.0, 2.0], level=1.5)


def test_interval_covers_the_mean_at_its_level():
    # 2000 intervals from n = 8 normal samples: the coverage is binomial(2000, 0.9),
    # standard error sqrt(0.9 * 0.1 / 2000) = 0.0067; accept 5 standard errors.
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(2000):
        _, low, high = confidence_interval(rng.normal(1.0, 2.0, size=8), level=0.9)
        hits += low <= 1.0 <= high
    assert abs(hits / 2000 - 0.9) < 5 * 0.0067


def test_member_seeds_are_reproducible_and_distinct():
    assert member_seeds(3, 16) == member_seeds(3, 16)
    assert len(set(member_seeds(3, 16))) == 16
    assert member_seeds(3, 4) != member_seeds(4, 4)


def test_ensemble_of_a_deterministic_model_has_a_zero_width_interval(client, tmp_path):
    ds = ensemble(
        "pollination",
        [objectives.eta_poll(6.2)],
        n=3,
        model="wellmixed",
        assignment={"k": 3.0},
        cache=tmp_path,
        client=client,
    )
    values = ds["eta_poll_at_6.2"].values
    assert values.shape == (3,) and np.all(values == values[0])
    assert float(ds["eta_poll_at_6.2_low"]) == float(ds["eta_poll_at_6.2_high"]) == values[0]
    assert ds["seed"].values.tolist() == member_seeds(0, 3)
    with pytest.raises(ValueError, match="n >= 2"):
        ensemble("pollination", [objectives.eta_poll()], n=1, model="wellmixed", client=client)
