"""Scenario files: TOML text read into a plain dictionary and written from one (arrays of
scalars on one line, no ``None``, which TOML cannot hold)."""

from __future__ import annotations

import os
import re
import tomllib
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
