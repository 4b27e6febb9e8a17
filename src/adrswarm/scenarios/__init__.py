"""Built-in scenarios. Each is a function returning a validated Scenario, and ships as TOML."""

from importlib.resources import files

from adrswarm.scenarios.pollination import PARAMETER_SETS, pollination

__all__ = ["pollination", "PARAMETER_SETS", "builtin", "BUILTINS", "builtin_path"]

BUILTINS = {"pollination": pollination}


def builtin_path(name: str):
    """Path of the TOML file shipped for a built-in scenario."""
    return files("adrswarm.scenarios").joinpath(f"{name}.toml")


def builtin(name: str, **overrides):
    """A built-in scenario by name (``"pollination"``), with keyword overrides."""
    if name not in BUILTINS:
        raise KeyError(f"unknown built-in scenario {name!r}; available: {', '.join(BUILTINS)}")
    return BUILTINS[name](**overrides)
