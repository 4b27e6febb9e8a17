r"""Where the page's scenario comes from: a built-in, a file on the server, or an uploaded file.

Each goes through the same loaders as the command line (:func:`adrswarm.scenarios.scenario_from_arg`,
:func:`adrswarm.load_scenario`). The page words a refusal with the function it is given:
``adrswarm app`` gives it the CLI's own (``adrswarm.cli.errors.describe``; the package's layers
keep ``adrswarm.cli`` to the command line), so ``adrswarm run bad.toml`` and an upload of
``bad.toml`` say the same thing; :func:`one_line` is the stand-in outside the CLI. An upload is
written to a private temporary directory under its own file name (so the message names it), read
and removed.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from adrswarm.scenario import Scenario

__all__ = ["load_source", "load_upload", "load_map_upload", "one_line", "builtin_names", "KNOWN_ERRORS"]

#: What bad input raises (scenario rules, unreadable files, non-UTF-8 text, refused values).
KNOWN_ERRORS = (ValueError, KeyError, OSError, UnicodeError)

#: Largest upload accepted [bytes]; scenario files are a few kB.
MAX_UPLOAD = 1_000_000
#: Largest map upload [bytes, YAML and image together]: a 4000 x 4000 pixel PGM.
MAX_MAP_UPLOAD = 20_000_000


def builtin_names() -> list[str]:
    from adrswarm.scenarios import BUILTINS

    return list(BUILTINS)


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (the page's wording when no CLI wording is given)."""
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip()) or type(exc).__name__


def load_source(spec: str) -> Scenario:
    """A built-in name or a TOML path, as ``adrswarm run SPEC`` reads it."""
    from adrswarm.scenarios import scenario_from_arg

    return scenario_from_arg(spec)


def load_upload(filename: str, data: bytes) -> Scenario:
    """An uploaded scenario file: ``data`` (its bytes) read as the file ``filename``."""
    from adrswarm.scenario import ScenarioError, load_scenario

    name = Path(filename or "upload.toml").name or "upload.toml"
    if len(data) > MAX_UPLOAD:
        raise ScenarioError([f"the file has {len(data)} bytes; scenario files above {MAX_UPLOAD} are refused"], name)
    with tempfile.TemporaryDirectory(prefix="adrswarm-app-") as directory:
        path = Path(directory) / name
        path.write_bytes(data)
        try:
            return load_scenario(path)
        except ScenarioError as exc:  # named as the user named it, not by the temporary path
            raise ScenarioError(exc.problems, name) from None


def load_map_upload(scenario: Scenario, files: dict[str, bytes]) -> Scenario:
    """``scenario`` with an uploaded occupancy map as its ``map``: ``files`` maps file names to
    bytes, one ``.yaml`` (``map_server`` format) and the image it names (PGM or PNG). They are
    kept in a private temporary directory for as long as the server runs (the models read the
    map when they start); a map that cannot be read is refused with its one-line reason."""
    from adrswarm.environment import read_map
    from adrswarm.scenario import ScenarioError

    names = {Path(name).name: data for name, data in files.items()}
    yamls = [n for n in names if n.lower().endswith((".yaml", ".yml"))]
    if len(yamls) != 1:
        raise ScenarioError([f"a map upload needs one .yaml file and its image, got {sorted(names) or 'none'}"])
    if sum(len(d) for d in names.values()) > MAX_MAP_UPLOAD:
        raise ScenarioError([f"map files above {MAX_MAP_UPLOAD} bytes in all are refused"])
    directory = Path(tempfile.mkdtemp(prefix="adrswarm-map-"))
    for name, data in names.items():
        (directory / name).write_bytes(data)
    path = directory / yamls[0]
    read_map(path, where=yamls[0])  # refused here, in the map's own words, before the scenario is
    data = scenario.to_dict()
    data["map"] = {"file": str(path), "kind": data.get("map", {}).get("kind", "reflecting")}
    return Scenario.from_dict(data, source=yamls[0])
