r"""The files the page offers: the design's policy (JSON) and its scenario (TOML).

Both are the files the library writes (:func:`adrswarm.policy.save_policy`,
:meth:`adrswarm.Scenario.to_toml`), so a download reads back with :func:`adrswarm.policy.load_policy`
and :func:`adrswarm.load_scenario`. The policy is refused (:class:`adrswarm.policy.PolicyError`,
every reason listed) when the design breaks a robot limit.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from adrswarm.app.violations import constraints_of
from adrswarm.policy import from_scenario, save_policy
from adrswarm.scenario import Scenario

__all__ = ["policy_bytes", "scenario_bytes", "file_stem"]


def file_stem(scenario: Scenario) -> str:
    """A file name stem from the scenario's name (letters, digits, ``-`` and ``_``)."""
    stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in scenario.name).strip("_")
    return stem or "scenario"


def policy_bytes(scenario: Scenario) -> bytes:
    """The policy file of ``scenario`` under its own robot limits, as :func:`save_policy` writes it."""
    policy = from_scenario(scenario, constraints=constraints_of(scenario))
    with tempfile.TemporaryDirectory(prefix="adrswarm-app-") as directory:
        return save_policy(policy, Path(directory) / "policy.json").read_bytes()


def scenario_bytes(scenario: Scenario) -> bytes:
    """The scenario as TOML, as :meth:`Scenario.to_toml` writes it."""
    return scenario.to_toml().encode("utf-8")
