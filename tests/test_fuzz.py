"""Property-based mutations of the shipped scenarios (examples/*.toml and the built-in
pollination's TOML): wrong types, non-finite, huge, negative, empty, unknown keys, broken
expressions, deleted keys. Each mutated file is loaded and, when valid, run by the well-mixed
model; the outcome must be a ScenarioError whose problems are single lines, or a Result with
finite values: never another exception, a NaN or a hang (each example under a SIGALRM limit).

Derandomized, so CI tries the same examples every time; ``OUTCOMES`` counts what they gave.
"""

from __future__ import annotations

import collections
import copy
import signal
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import adrswarm
from adrswarm import ScenarioError, load_scenario, simulate

ROOT = Path(__file__).resolve().parent.parent
LIMIT = 20  # seconds per example: a hang fails the test

SOURCES = {p.name: tomllib.loads(p.read_text()) for p in sorted((ROOT / "examples").glob("*.toml"))}
SOURCES["pollination"] = tomllib.loads(adrswarm.scenarios.pollination(n_robots=3000).to_toml())

OUTCOMES: collections.Counter = collections.Counter()


def _paths(node, prefix=()):
    """Every path to a value (dict keys and list indices) of a nested TOML document."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield prefix + (key,)
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield prefix + (i,)
            yield from _paths(value, prefix + (i,))


PATHS = [(name, path) for name, doc in SOURCES.items() for path in _paths(doc)]

BAD_VALUES = st.sampled_from(
    [
        float("inf"), float("-inf"), float("nan"), 1e308, -1e308, 1e20, 1e-320, -1.0, 0, 0.0, 1.5, 10**19,
        True, "", "abc", "sin(x", "1/0", "x ** 1e6", "__import__('os')", "10 ** 10 ** 10", "y" * 3000,
        [], [1.0], [float("nan"), 0.0], {}, {"bogus": 1},
    ]
)  # fmt: skip

MUTATION = st.one_of(
    st.tuples(st.just("set"), BAD_VALUES),
    st.tuples(st.just("delete"), st.none()),
    st.tuples(st.just("unknown key"), st.none()),
    st.tuples(st.just("scale"), st.sampled_from([1e6, 1e12, -1.0, 0.0, 1e-9])),
)


def _mutate(doc: dict, path: tuple, mutation) -> dict:
    doc = copy.deepcopy(doc)
    *parents, leaf = path
    node = doc
    for key in parents:
        node = node[key]
    kind, value = mutation
    if kind == "set":
        node[leaf] = value
    elif kind == "delete":
        del node[leaf]
    elif kind == "unknown key":
        target = node[leaf] if isinstance(node[leaf], dict) else node
        (target if isinstance(target, dict) else doc)["no_such_key"] = 1
    elif isinstance(node[leaf], (int, float)) and not isinstance(node[leaf], bool):
        node[leaf] = node[leaf] * value
    else:
        node[leaf] = value
    return doc


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang(f"no answer within {LIMIT} s")


def _outcome(doc: dict, tmp: Path) -> str:
    path = tmp / "mutated.toml"
    try:
        path.write_text(tomli_w.dumps(doc))
    except (TypeError, ValueError):
        return "not writable as TOML"
    try:
        scenario = load_scenario(path)
        ds = simulate(scenario, model="wellmixed")
    except ScenarioError as exc:
        assert exc.problems and all("\n" not in p and "np.float64" not in p for p in exc.problems), exc.problems
        return "clear error"
    for var in ("concentration", "mass"):
        assert np.all(np.isfinite(ds[var].values)), f"{var} not finite"
    return "valid Result"


@pytest.mark.timeout(300)
@settings(max_examples=300, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(target=st.sampled_from(PATHS), mutation=MUTATION)
def test_a_mutated_scenario_is_refused_clearly_or_runs_finite(target, mutation, tmp_path_factory):
    name, path = target
    doc = _mutate(SOURCES[name], path, mutation)
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT)
    try:
        outcome = _outcome(doc, tmp_path_factory.mktemp("fuzz"))
    except _Hang:
        OUTCOMES["hang"] += 1
        raise
    except Exception as exc:  # anything but a clear error is a bug: count it, then fail
        OUTCOMES[f"other: {type(exc).__name__}"] += 1
        raise
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    OUTCOMES[outcome] += 1


def test_zz_report_outcomes(capsys):
    """Prints the counts (run with -s); runs after the fuzz test in file order."""
    if OUTCOMES:
        with capsys.disabled():
            print("\nfuzz outcomes:", dict(OUTCOMES), "total", sum(OUTCOMES.values()))
