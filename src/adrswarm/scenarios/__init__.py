"""Built-in scenarios, and scenarios named on a command line (a built-in name or a TOML file).

Each built-in is a function returning a validated Scenario, and ships as TOML.
"""

from __future__ import annotations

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
]

BUILTINS = {"pollination": pollination}


def builtin_path(name: str):
    """Path of the TOML file shipped for a built-in scenario."""
    return files("adrswarm.scenarios").joinpath(f"{name}.toml")


def builtin(name: str, **overrides) -> Scenario:
    """A built-in scenario by name (``"pollination"``), with keyword overrides."""
    if name not in BUILTINS:
        raise KeyError(f"unknown built-in scenario {name!r}; available: {', '.join(BUILTINS)}")
    return BUILTINS[name](**overrides)


def parse_assignments(pairs, what: str) -> dict:
    """``("k=3", "encounter=policy", "fv.refine=4")`` to ``{"k": 3, "encounter": "policy",
    "fv": {"refine": 4}}`` (values as TOML, else as strings; a dotted key names a nested option).

    what : the flag the pairs came from (``"--param"``), named in the errors. Raises
    :class:`ScenarioError` listing every malformed pair.
    """
    import tomllib

    out: dict = {}
    problems = []
    for pair in pairs:
        if "=" not in pair:
            problems.append(f"{what} {pair!r} must look like KEY=VALUE")
            continue
        key, raw = pair.split("=", 1)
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
            target[leaf] = value
    if problems:
        raise ScenarioError(problems)
    return out


def scenario_from_arg(spec: str, params=()) -> Scenario:
    """A Scenario from a TOML path or a built-in name (with ``--param`` KEY=VALUE overrides)."""
    if spec in BUILTINS and not Path(spec).exists():
        return builtin(spec, **parse_assignments(params, "--param"))
    if params:
        raise ScenarioError(["--param applies to built-in scenarios only; edit the TOML file instead"])
    return load_scenario(spec)
