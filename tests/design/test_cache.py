"""The run cache trusts an entry only when it reads back and answers the request: a copied or
renamed entry, a truncated one or one without a record is computed again (and logged)."""

from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest

from adrswarm.design import Objective, ResultCache, sweep
from adrswarm.design.cache import REQUEST_ATTR, cache_key, run_request
from adrswarm.result import load_result, save_result


def _b(result):
    return float(result["mass"].sel(species="B").values[-1])


B = Objective("B", _b, "max")
VARY = {"reactions[*].k": [1.0, 2.0]}


def _entries(cache) -> list:
    """The cache paths of the sweep's points, in the order of its k axis."""
    keys = cache.keys()
    by_k = {}
    for key in keys:
        result = load_result(cache.path(key))
        by_k[_k_of(result)] = cache.path(key)
    return [by_k[k] for k in VARY["reactions[*].k"]]


def _k_of(result) -> float:
    from adrswarm.result import scenario_of

    return float(scenario_of(result).reactions[0].k)


def test_a_copied_entry_is_recomputed_and_the_mismatch_logged(chains, client, tmp_path, caplog):
    cache = ResultCache(tmp_path)
    first = sweep(chains(), VARY, [B], model="wellmixed", cache=cache, client=client)
    assert first["B"].values[0] != pytest.approx(first["B"].values[1])
    k1, k2 = _entries(cache)
    shutil.copyfile(k1, k2)  # the k = 1 Result now sits under the key of k = 2
    with caplog.at_level(logging.WARNING, logger="adrswarm.design.cache"):
        second = sweep(chains(), VARY, [B], model="wellmixed", cache=cache, client=client)
    assert second["from_cache"].values.tolist() == [True, False]
    np.testing.assert_array_equal(second["B"].values, first["B"].values)  # the true k = 2 value
    messages = [r.getMessage() for r in caplog.records if r.name == "adrswarm.design.cache"]
    assert len(messages) == 1
    assert f"cache entry {k2} does not match the run requested" in messages[0]
    assert "scenario_hash: recorded" in messages[0] and "key: recorded" in messages[0]
    # The recomputed run replaced the bad entry: a third sweep loads both points.
    third = sweep(chains(), VARY, [B], model="wellmixed", cache=cache, client=client)
    assert bool(third["from_cache"].all())
    np.testing.assert_array_equal(third["B"].values, first["B"].values)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_an_unreadable_entry_is_recomputed(damage, chains, client, tmp_path, caplog):
    cache = ResultCache(tmp_path)
    first = sweep(chains(), VARY, [B], model="wellmixed", cache=cache, client=client)
    _, k2 = _entries(cache)
    data = k2.read_bytes()
    k2.write_bytes({"truncate": data[: len(data) // 2], "garbage": b"not a NetCDF file", "empty": b""}[damage])
    with caplog.at_level(logging.WARNING, logger="adrswarm.design.cache"):
        second = sweep(chains(), VARY, [B], model="wellmixed", cache=cache, client=client)
    assert second["from_cache"].values.tolist() == [True, False]
    np.testing.assert_array_equal(second["B"].values, first["B"].values)
    messages = [r.getMessage() for r in caplog.records if r.name == "adrswarm.design.cache"]
    assert len(messages) == 1 and f"cache entry {k2} is unreadable" in messages[0]
    assert load_result(k2)["mass"].shape == load_result(_entries(cache)[0])["mass"].shape  # rewritten whole


def test_entries_record_their_request_and_are_checked_field_by_field(chains, tmp_path, caplog):
    from adrswarm import simulate

    sc = chains()
    result = simulate(sc, model="wellmixed")
    cache = ResultCache(tmp_path)
    request = run_request(sc.hash, "wellmixed", {"rtol": 1e-8}, None)
    key = cache_key(sc.hash, "wellmixed", {"rtol": 1e-8}, None)
    cache.put(key, result, request)
    assert cache.get(key, request) is not None
    assert not list(tmp_path.glob("**/.*.tmp"))  # written through a temporary name, renamed
    with caplog.at_level(logging.WARNING, logger="adrswarm.design.cache"):
        assert cache.get(key, {**request, "options": {"rtol": 1e-6}}) is None
        assert cache.get(key, {**request, "seed": 3}) is None
        assert cache.get(key, {**request, "model": "macro"}) is None
    messages = [r.getMessage() for r in caplog.records]
    assert 'options: recorded {"rtol":1e-08}, requested {"rtol":1e-06}' in messages[0]
    assert "seed: recorded null, requested 3" in messages[1]
    assert 'model: recorded "wellmixed", requested "macro"' in messages[2]
    assert "the Result's own model is 'wellmixed'" in messages[2]
    # An entry without a record (written by hand or by an older version) is not trusted.
    save_result(result, cache.path(key), overwrite=True)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="adrswarm.design.cache"):
        assert cache.get(key, request) is None
    assert f"{REQUEST_ATTR} attribute missing" in caplog.records[0].getMessage()
