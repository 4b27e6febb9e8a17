r"""Micro verification of the design on the page: the exported policy flown ``n`` times.

As ``adrswarm optimize --verify`` does, the design's policy (:func:`adrswarm.policy.from_scenario`
under the scenario's robot limits) is written into the scenario with
:func:`adrswarm.policy.apply_policy` and flown by the micro model with ``encounter = "policy"``:
what the robots would run. The members are the runs :func:`adrswarm.design.ensemble` makes (the
same :class:`~adrswarm.design.evaluate.Evaluator` preparation, the same member seeds, the same
Student-t interval), run one after the other in the calling thread so that the page can show a
progress bar member by member. The prediction beside each interval is the macro model at the
scenario's own settings, not the coarser preview.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from adrswarm.app.objectives import objectives_at
from adrswarm.app.violations import constraints_of
from adrswarm.design.ensemble import confidence_interval, member_seeds
from adrswarm.design.evaluate import Evaluator, run_one
from adrswarm.design.variables import as_template
from adrswarm.policy import apply_policy, from_scenario
from adrswarm.scenario import Scenario

__all__ = ["Row", "Verification", "flown_scenario", "verify", "VerificationStopped"]


class VerificationStopped(Exception):
    """The verification was stopped before its last member (a newer design replaced it)."""


@dataclass(frozen=True)
class Row:
    """One objective: the macro prediction and the micro mean with its ``level`` interval."""

    name: str
    prediction: float
    mean: float
    low: float
    high: float

    @property
    def inside(self) -> bool:
        """Whether the prediction lies inside the interval."""
        return self.low <= self.prediction <= self.high


@dataclass(frozen=True)
class Verification:
    """The outcome of :func:`verify`: rows, members' values per objective, seeds, the level, the wall time [s]."""

    rows: tuple[Row, ...]
    values: dict
    seeds: tuple[int, ...]
    level: float
    wall_time: float


def flown_scenario(scenario: Scenario) -> Scenario:
    """What the robots fly: ``scenario`` with its own policy applied (``encounter = "policy"``).

    Raises :class:`adrswarm.policy.PolicyError` listing every robot limit the design breaks.
    """
    policy = from_scenario(scenario, constraints=constraints_of(scenario))
    return apply_policy(scenario, policy)


def verify(
    scenario: Scenario,
    n: int = 4,
    seed: int = 0,
    level: float = 0.95,
    on_member: Callable[[int, int], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> Verification:
    """Fly the design's policy ``n`` times in the micro model (seeds from ``seed`` as in
    :func:`adrswarm.design.ensemble`); return each objective's interval beside the macro prediction.

    on_member(done, n) is called after each member; when ``stop()`` turns true between members
    :class:`VerificationStopped` is raised. A micro run that refuses the design raises ``ValueError``
    with its reason.
    """
    from adrswarm.simulate import simulate

    if n < 2:
        raise ValueError(f"a verification needs at least 2 members for an interval, got {n}")
    start = _time.perf_counter()
    flown = flown_scenario(scenario)
    objectives = tuple(objectives_at(scenario))
    evaluator = Evaluator(as_template(flown), objectives, "micro")
    seeds = member_seeds(seed, n)
    outcomes, specs = evaluator.prepare([{}] * n, seeds)
    if not outcomes[0].feasible:
        raise ValueError(f"the design is infeasible: {outcomes[0].reason}")
    prediction = simulate(scenario, model="macro")
    values: dict[str, list[float]] = {o.name: [] for o in objectives}
    for i, spec in enumerate(specs):
        if stop is not None and stop():
            raise VerificationStopped(f"stopped after {i} of {n} members")
        out = run_one(spec)
        if out["error"] is not None:
            raise ValueError(f"the micro model refused the run (seed {seeds[i]}): {out['error']}")
        for o in objectives:
            values[o.name].append(out["values"][o.name])
        if on_member is not None:
            on_member(i + 1, n)
    rows = []
    for o in objectives:
        mean, low, high = confidence_interval(values[o.name], level)
        rows.append(Row(o.name, o(prediction), mean, low, high))
    return Verification(
        tuple(rows),
        {k: np.array(v) for k, v in values.items()},
        tuple(seeds),
        level,
        _time.perf_counter() - start,
    )
