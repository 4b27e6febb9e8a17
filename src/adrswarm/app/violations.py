r"""Every reason the robots could not fly a design, as the page lists them on each move.

The checks are those of :mod:`adrswarm.policy` against the robot limits stated in the
scenario's ``[metadata]`` (the pollination scenario's ``max_flight_speed = 16.4`` ft/s): flight
speed ``max|v| + 2 sigma / dt``, decision probabilities ``c_d dt > 1``, crowded canopies (more
partners within ``r_e`` than ``1 / (c_d dt)``), ``D < D_inh`` and the sensor's radii.
"""

from __future__ import annotations

from adrswarm.policy import PolicyError, RobotConstraints, policy_problems
from adrswarm.scenario import Scenario

__all__ = ["constraints_of", "violations"]


def constraints_of(scenario: Scenario) -> RobotConstraints:
    """The robot limits in the scenario's metadata (:meth:`RobotConstraints.from_metadata`)."""
    return RobotConstraints.from_metadata(scenario.metadata)


def violations(scenario: Scenario) -> list[str]:
    """One line per robot constraint the design breaks (empty: the robots can fly it)."""
    try:
        constraints = constraints_of(scenario)
    except PolicyError as exc:
        return exc.problems
    return policy_problems(scenario, constraints)
