"""Scenario files: TOML text read into a plain dictionary and written from one (arrays of
scalars on one line, no ``None``, which TOML cannot hold)."""

from __future__ import annotations

import os
import re
import tomllib
import warnings
from pathlib import Path

import tomli_w

from adrswarm.scenario.messages import ScenarioError

_SCALAR_ARRAY = re.compile(r"\[\n((?:[ ]+[^\[\]{}\n]+,\n)+)[ ]*\]")


def _compact_arrays(text: str) -> str:
    """Put arrays of scalars on one line (tomli_w writes one item per line)."""
    return _SCALAR_ARRAY.sub(
        lambda m: "[" + ", ".join(i.strip().rstrip(",") for i in m.group(1).splitlines()) + "]", text
    )


def drop_none(value):
    """``value`` without the ``None`` entries of its dicts, at any depth."""
    if isinstance(value, dict):
        return {k: drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [drop_none(v) for v in value]
    return value


def dumps(data: dict) -> str:
    """TOML text of a plain dictionary (as :meth:`Scenario.to_dict` gives it)."""
    return _compact_arrays(tomli_w.dumps(data))


def read(path: str | os.PathLike) -> dict:
    """The dictionary a TOML file holds; raises :class:`ScenarioError` naming the file."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError([f"file not found: {path}"], str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"not valid TOML: {exc}"], str(path)) from None
    if isinstance(data.get("map"), dict) and isinstance(data["map"].get("file"), str):
        # a map file is named relative to the scenario file
        data["map"]["file"] = str(path.parent / data["map"]["file"])
    return data


def _macro_options(data: dict) -> dict:
    options = data.get("options")
    macro = options.get("macro") if isinstance(options, dict) else None
    return macro if isinstance(macro, dict) else {}


def without_default_method(data: dict) -> dict:
    """``data`` (a scenario dictionary) without ``options.macro.method`` when it is the default
    "fv": a written file then states a method only when one was chosen."""
    if _macro_options(data).get("method") == "fv":
        data["options"]["macro"] = {k: v for k, v in data["options"]["macro"].items() if k != "method"}
    return data


def warn_ignored_particle_sets(data: dict, path) -> None:
    """Warn in one line when a file states ``method = "fv"`` and ``particle_sets``, which only
    the SPH methods read (a file that leaves the method unstated keeps them for SPH runs)."""
    macro = _macro_options(data)
    if macro.get("method") == "fv" and macro.get("particle_sets"):
        warnings.warn(
            f'{path}: options.macro.particle_sets is not read with method = "fv" (only by "sph" and '
            '"paper"): drop method = "fv" to keep the sets for SPH runs, or drop particle_sets',
            UserWarning,
            stacklevel=2,  # load_scenario, in the package: an error under the tests
        )
