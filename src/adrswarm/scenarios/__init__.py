"""Built-in scenarios, and scenarios named on a command line (a built-in name or a TOML file).

Each built-in is a function returning a validated Scenario, and ships as TOML.
"""

from __future__ import annotations

import inspect
from importlib.resources import files
from pathlib import Path

from adrswarm.scenario import Scenario, ScenarioError, load_scenario
from adrswarm.scenarios.pollination import PARAMETER_SETS, pollination

__all__ = [
    "pollination",
    "PARAMETER_SETS",
    "builtin",
    "BUILTINS",
    "builtin_path",
    "parse_assignments",
    "scenario_from_arg",
    "AssignmentError",
]

BUILTINS = {"pollination": pollination}


class AssignmentError(ScenarioError):
    """A command line's ``KEY=VALUE`` pairs that are malformed, or ``--param`` given with a TOML
    file: a usage error of the command line (exit 2 there), not a problem of a scenario."""

    usage_error = True


def builtin_path(name: str):
    """Path of the TOML file shipped for a built-in scenario."""
    return files("adrswarm.scenarios").joinpath(f"{name}.toml")


def builtin(name: str, **overrides) -> Scenario:
    """A built-in scenario by name (``"pollination"``), with keyword overrides.

    Raises :class:`ScenarioError` for an unknown name (listing the built-ins), an unknown
    keyword (listing the known ones) or a bad value.
    """
    if name not in BUILTINS:
        raise ScenarioError([f"unknown built-in scenario {name!r}; the built-ins are: {', '.join(BUILTINS)}"])
    function = BUILTINS[name]
    known = [p.name for p in inspect.signature(function).parameters.values()]
    unknown = [key for key in overrides if key not in known]
    if unknown:
        raise ScenarioError(
            [
                f"{key} is not a parameter of the built-in {name!r}; its parameters are: {', '.join(known)}"
                for key in unknown
            ]
        )
    return function(**overrides)


def parse_assignments(pairs, what: str) -> dict:
    """``("k=3", "encounter=policy", "fv.refine=4")`` to ``{"k": 3, "encounter": "policy",
    "fv": {"refine": 4}}`` (values as TOML, else as strings; a dotted key names a nested option).

    what : the flag the pairs came from (``"--param"``), named in the errors. Raises
    :class:`AssignmentError` listing every malformed pair.
    """
    import tomllib

    out: dict = {}
    problems = []
    for pair in pairs:
        if "=" not in pair:
            problems.append(f"{what} {pair!r} must look like KEY=VALUE")
            continue
        key, raw = pair.split("=", 1)
        if not key.strip() or any(not part.strip() for part in key.split(".")):
            problems.append(f"{what} {pair!r} must look like KEY=VALUE with a non-empty KEY")
            continue
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        *parents, leaf = [part.strip() for part in key.split(".")]
        target = out
        for part in parents:
            target = target.setdefault(part, {})
            if not isinstance(target, dict):
                problems.append(f"{what} {pair!r}: {part} is given both as a value and as a table")
                break
        else:
            if leaf in target:
                problems.append(f"{what} {pair!r}: {key.strip()} is given more than once")
            else:
                target[leaf] = value
    if problems:
        raise AssignmentError(problems)
    return out


def scenario_from_arg(spec: str, params=()) -> Scenario:
    """A Scenario from a TOML path or a built-in name (with ``--param`` KEY=VALUE overrides)."""
    if spec in BUILTINS and not Path(spec).exists():
        return builtin(spec, **parse_assignments(params, "--param"))
    if params:
        raise AssignmentError([f"--param applies to built-in scenarios only, not to the file {spec!r}; edit the file"])
    return load_scenario(spec)
