r"""The per-step decision rules robots run, for the micro model and the exported policy alike:
the encounter rule (docs/model.md 2.4, eq. (6)), how far a robot searches for a partner and
what one partner adds to its step probability; and the spontaneous switch (2.3).

A robot (the actor, step ``sigma_a = sqrt(2 D_a dt)``) meets a partner (a stationary element,
or a robot of step ``sigma_b``) within the search radius; one partner at distance ``r`` adds
``k m dt norm w(r)`` to the actor's probability of reacting in that step:

* ``encounter="policy"``: within the sensing radius ``r_e`` (default ``sigma_a``), ``norm = 1 /
  V_e`` with ``V_e`` the volume of the d-ball of radius ``r_e``, ``w = 1``; ``k m dt / V_e`` is
  the decision probability ``c_d dt``;
* ``encounter="shortcut"`` (the paper's): ``s^2 = sigma_a^2 + sigma_b^2`` (the Gaussian of the
  relative step; ``sigma_b = 0`` for a stationary partner), radius ``r_sim s``, ``norm = (2 pi
  s^2)^(-d/2)``, ``w = exp(-r^2 g)`` with ``g = 1 / (2 s^2)``.

This module is the one place these rules are written: :mod:`adrswarm.micro.plan` (stationary
partners), :mod:`adrswarm.micro.interactions` (robot partners) and :mod:`adrswarm.policy` read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adrswarm.numerics import ball_volume

__all__ = ["EncounterRule", "encounter_rule", "switch_probabilities", "switch_rates"]


@dataclass(frozen=True)
class EncounterRule:
    """One actor-partner pairing: the search ``radius`` [length] (0: none possible, the actor
    has D = 0 and no r_e), ``norm`` [1/length^d] (what one partner at distance 0 adds, per
    unit ``k m dt``), and the Gaussian weight's ``g`` = 1 / (2 s^2) [1/length^2] (0: the
    policy's step function)."""

    radius: float
    norm: float
    g: float

    def probability(self, k: float, m: float, dt: float) -> float:
        """What one partner at distance 0 adds to the step probability: ``k m dt norm`` (the
        policy's ``c_d dt``)."""
        return k * (m * dt * self.norm)


def encounter_rule(
    shortcut: bool, d: int, sigma_a: float, sigma_b: float = 0.0, r_e: float | None = None, r_sim: float = 3.0
) -> EncounterRule:
    """The rule of an actor of step ``sigma_a`` [length] meeting a partner of step ``sigma_b``
    (0: stationary) in d dimensions; ``r_e`` [length] the policy's sensing radius (None:
    ``sigma_a``), ``r_sim`` the shortcut's truncation [in units of s]."""
    if shortcut:
        s2 = sigma_a * sigma_a if sigma_b == 0.0 else sigma_a**2 + sigma_b**2
        if s2 <= 0.0:
            return EncounterRule(0.0, 0.0, 0.0)
        s = sigma_a if sigma_b == 0.0 else math.sqrt(s2)
        return EncounterRule(r_sim * s, (2.0 * math.pi * s2) ** (-d / 2), 1.0 / (2.0 * s2))
    radius = r_e if r_e is not None else sigma_a
    if radius <= 0.0:
        return EncounterRule(0.0, 0.0, 0.0)
    return EncounterRule(radius, 1.0 / ball_volume(radius, d), 0.0)


def switch_probabilities(ks, dt: float) -> np.ndarray:
    r"""The step probabilities of one species' spontaneous (unimolecular) reactions of rate
    constants ks [1/time] (docs/model.md 2.3): ``(1 - exp(-K dt)) k_r / K`` with ``K = sum k``,
    float64 [len(ks)]: the species leaves with probability ``1 - exp(-K dt)`` and goes the way
    of reaction r with the share ``k_r / K``. Inverse: :func:`switch_rates`."""
    ks = np.asarray(ks, dtype=np.float64)
    total = float(ks.sum()) if len(ks) else 0.0
    if total <= 0:
        return np.zeros(len(ks))
    return np.array([-math.expm1(-total * dt) * k / total for k in ks])


def switch_rates(ps, dt: float) -> np.ndarray:
    """The rate constants [1/time] whose :func:`switch_probabilities` are ps (one species' step
    probabilities, summing to < 1): ``k_r = K p_r / P`` with ``P = sum p`` and ``K = -ln(1 - P) / dt``."""
    ps = np.asarray(ps, dtype=np.float64)
    total = float(ps.sum()) if len(ps) else 0.0
    if total <= 0:
        return np.zeros(len(ps))
    return -math.log1p(-total) / dt * ps / total
