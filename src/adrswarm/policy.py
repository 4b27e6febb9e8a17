r"""The broadcast control policy: what every robot runs, derived from a Scenario (docs/model.md 2.4, 5.3).

A supervisor turns the macro parameters of a scenario into per-step settings that it broadcasts
to the swarm; each robot needs no knowledge of the population:

* per **task** (mobile species): its velocity field (heading), the diffusion its controller adds,
  ``D_act = D - D_inh`` [length^2/time] (``D_inh`` is the robot's inherent noise), and the flight
  speed the motion demands, ``max |v| + 2 sigma / dt`` with ``sigma = sqrt(2 D dt)`` [length/time];
* per **encounter** (bimolecular) reaction: the sensing radius ``r_e`` [length] and the decision
  probability per step ``c_d dt = k m dt / V_e``, ``V_e`` the volume of the d-ball of radius ``r_e``
  (eq. (6));
* per **spontaneous** (unimolecular) reaction: the switching probability per step
  ``(1 - exp(-K dt)) k / K``, K the sum of the task's spontaneous rate constants, as the micro
  model runs it (``1 - exp(-k dt)`` for a task's only switch; docs/model.md 2.3, 7.2).

A rate constant that depends on position and time (an expression of ``x, y, z, t``) travels as
that expression (``k_expression``) with the per-step probability it implies, itself an
expression the robot evaluates where it is (``decision_expression`` ``k(x, t) m dt / V_e``,
``probability_expression`` ``1 - exp(-k(x, t) dt)``); the numbers ``k``, ``c_d``,
``decision_probability`` and ``probability`` are then their largest values over the domain and
the run, and the constraint checks read those, as for a constant k.

A velocity or rate that reads tables (fields given as data, :mod:`adrswarm.tables`) travels as
its expression, which names them, and the policy carries the tables themselves as data
(``tables``: their inline form in the scenario's units, grid, values and interpolation rule),
so a robot looks the value up where it is rather than evaluating a formula that stands for it.

Robot limits are data (:class:`RobotConstraints`); :func:`from_scenario` reports every violation
at once in a :class:`PolicyError` and never clips. :func:`apply_policy` goes the other way: it
writes a policy into a scenario so that its micro run with ``encounter="policy"`` executes exactly
that policy. Policies are saved as JSON (:func:`save_policy`, :func:`load_policy`).
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from adrswarm.atomic import write_text
from adrswarm.encounter import encounter_rule, switch_probabilities, switch_rates
from adrswarm.info import Summarised
from adrswarm.network import Reaction
from adrswarm.numerics import ball_volume, min_sensing_radius
from adrswarm.probe import max_speed
from adrswarm.scenario import Motion, ReactionSpec, Scenario, ScenarioError, format_validation_error
from adrswarm.scenario.messages import fold_repeats
from adrswarm.scenario.rules import varying_diffusion_problems

__all__ = [
    "RobotConstraints",
    "TaskPolicy",
    "EncounterPolicy",
    "SwitchPolicy",
    "Policy",
    "PolicyError",
    "from_scenario",
    "policy_problems",
    "apply_policy",
    "save_policy",
    "load_policy",
    "flight_speed",
]

log = logging.getLogger(__name__)
POLICY_FORMAT = "adrswarm-policy/1"
# Relative slack on constraint checks, so that a design placed exactly on a limit (Table I's
# v + 2 sigma / dt = 16.4 ft/s) is not refused for a rounding error.
_RTOL = 1e-9


class PolicyError(ValueError):
    """A policy that cannot be realised; ``problems`` lists every reason, one per line."""

    def __init__(self, problems: list[str]):
        self.problems = fold_repeats(problems)
        n = len(self.problems)
        super().__init__(f"{n} problem{'s' if n != 1 else ''} with the policy:\n  " + "\n  ".join(self.problems))


class _Model(BaseModel):
    # A policy file is input: every number must be finite (a NaN probability would be flown).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RobotConstraints(_Model):
    """What the robots can do. ``None`` means no limit.

    max_flight_speed : [length/time], bound on ``max |v| + 2 sigma / dt``.
    r_e_min, r_e_max : [length], the sensing radii the robot's sensor supports.
    D_inh : [length^2/time], the robot's inherent noise; ``None`` takes each motion's own ``D_inh``.
    """

    max_flight_speed: float | None = Field(None, gt=0)
    r_e_min: float | None = Field(None, ge=0)
    r_e_max: float | None = Field(None, gt=0)
    D_inh: float | None = Field(None, ge=0)

    @classmethod
    def from_metadata(cls, metadata: dict) -> RobotConstraints:
        """Constraints named in a scenario's ``[metadata]`` (``max_flight_speed``, ``r_e_min``,
        ``r_e_max``, ``D_inh``, at top level or in a ``robot`` table); others are ignored."""
        table = dict(metadata)
        if isinstance(metadata.get("robot"), dict):
            table.update(metadata["robot"])
        try:
            return cls(**{k: table[k] for k in cls.model_fields if k in table})
        except ValidationError as exc:
            raise PolicyError([f"metadata.{p}" for p in format_validation_error(exc)]) from None


class TaskPolicy(_Model):
    """The motion of one task (mobile species).

    velocity : per axis, a number [length/time] or an expression of x, y, z, t.
    D, D_inh, D_act : [length^2/time]; sigma = sqrt(2 D dt) [length];
    flight_speed : ``max |v| + 2 sigma / dt`` [length/time] (max over the domain and the run).
    switch_probability : probability per step that the robot switches spontaneously,
        ``1 - exp(-K dt)`` with K the sum of its unimolecular rate constants.
    """

    species: str
    velocity: tuple[float | str, ...]
    heading: tuple[float, ...] | None
    D: float = Field(ge=0)
    D_inh: float = Field(ge=0)
    D_act: float = Field(ge=0)
    sigma: float = Field(ge=0)
    flight_speed: float = Field(ge=0)
    switch_probability: float = Field(ge=0, le=1)  # with rate expressions: at most this


class EncounterPolicy(_Model):
    """One bimolecular reaction as a robot runs it: sense within ``r_e``, decide with ``c_d dt``.

    r_e [length]; V_e [length^d]; c_d [1/time]; decision_probability = c_d dt. With a rate
    that depends on position and time, ``k_expression`` is k(x, y, z, t), ``decision_expression``
    the decision probability per step at the robot's position and time, and the numbers are the
    largest values over the domain and the run.
    """

    reaction: int
    equation: str
    robot: str
    partner: str
    partner_mobile: bool
    k: float = Field(ge=0)
    r_e: float = Field(gt=0)
    V_e: float = Field(gt=0)
    c_d: float = Field(ge=0)
    decision_probability: float = Field(ge=0)  # > 1 is a problem _build reports, not a type error
    k_expression: str | None = None
    decision_expression: str | None = None


class SwitchPolicy(_Model):
    """One unimolecular reaction: switch spontaneously with ``(1 - exp(-K dt)) k / K`` per step,
    K the sum over the task's switches (:func:`adrswarm.encounter.switch_probabilities`; with a
    rate expression, ``probability_expression`` at the robot's position and time; ``k`` and
    ``probability`` are then the largest values)."""

    reaction: int
    equation: str
    robot: str
    k: float = Field(ge=0)
    probability: float = Field(ge=0, le=1)
    k_expression: str | None = None
    probability_expression: str | None = None


class Policy(Summarised, _Model):
    """The control policy broadcast to the swarm; ``dt`` [time] is the step the probabilities
    are per. ``mass`` is the element mass m the decision probabilities were computed with."""

    format: str = POLICY_FORMAT
    scenario: str
    scenario_hash: str
    dim: int = Field(ge=1, le=3)
    dt: float = Field(gt=0)
    mass: float = Field(ge=0)
    units: dict[str, str]
    tasks: list[TaskPolicy]
    encounters: list[EncounterPolicy]
    switches: list[SwitchPolicy]
    constraints: RobotConstraints
    tables: dict[str, dict] = {}  # the tables the expressions read: adrswarm.tables.TableSpec form

    def task(self, species: str) -> TaskPolicy:
        for t in self.tasks:
            if t.species == species:
                return t
        raise KeyError(f"no task {species!r} in the policy; tasks: {', '.join(t.species for t in self.tasks)}")

    def summary(self) -> str:
        L, T = self.units.get("length", ""), self.units.get("time", "")
        counts = f"{len(self.tasks)} tasks, {len(self.encounters)} encounters, {len(self.switches)} switches"
        lines = [f"policy for {self.scenario!r} (dt = {self.dt:g} {T}, m = {self.mass:.6g}): {counts}"]
        for t in self.tasks:
            lines.append(
                f"  task {t.species}: v = {list(t.velocity)}, D_act = {t.D_act:.6g} {L}^2/{T}, "
                f"flight speed {t.flight_speed:.6g} {L}/{T}, switch p/step {t.switch_probability:.4g}"
            )
        for e in self.encounters:
            lines.append(f"  [{e.reaction}] {e.equation}: r_e = {e.r_e:.4g} {L}, c_d dt = {e.decision_probability:.4g}")
        for s in self.switches:
            lines.append(f"  [{s.reaction}] {s.equation}: p/step = {s.probability:.4g}")
        for name, spec in self.tables.items():
            grid = " x ".join(f"{a}[{len(spec[a])}]" for a in spec["axes"])
            lines.append(f"  table {name}: {grid}, {spec['interpolation']}")
        return "\n".join(lines)


def __getattr__(name: str):
    # The robot runtime (adrswarm.robot) imports on first use: most users of policies never need it.
    if name == "Runtime":
        from adrswarm.robot.runtime import Runtime

        return Runtime
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def flight_speed(scenario: Scenario, motion, speed: float | None = None) -> float:
    """``max|v| + 2 sigma / dt`` of a motion, ``sigma = sqrt(2 D dt)`` [length/time] (docs/model.md 5.3),
    at the largest D of a D that varies; ``speed`` is its max|v| if already known."""
    dt = scenario.time.dt
    speed = max_speed(scenario, motion) if speed is None else speed
    bounds = scenario.diffusion_bounds
    D = max(b for n, b in bounds.items() if scenario.motions[n] == motion) if motion.D_varies else motion.D
    return speed + 2.0 * math.sqrt(2.0 * D * dt) / dt


def _switch_expression(expr: str, task_exprs: list[str], dt: float) -> str:
    """The step probability of one spontaneous switch of rate ``expr`` among its task's switches
    of rates ``task_exprs``: ``(1 - exp(-K dt)) k / K`` with K their sum (1 - exp(-k dt) alone)."""
    if len(task_exprs) == 1:
        return f"1 - exp(-({expr}) * {dt!r})"
    total = " + ".join(f"({e})" for e in task_exprs)
    return f"(1 - exp(-({total}) * {dt!r})) * ({expr}) / ({total})"


def _switch_rates(policy: Policy) -> dict[str, float]:
    """The rate constant of every switch of a policy with constant rates, by equation key,
    inverting the switch rule task by task (:func:`adrswarm.encounter.switch_rates`)."""
    by_task: dict[str, list[SwitchPolicy]] = {}
    for sw in policy.switches:
        by_task.setdefault(sw.robot, []).append(sw)
    out = {}
    for sws in by_task.values():
        if sum(sw.probability for sw in sws) < 1:
            ks = switch_rates([sw.probability for sw in sws], policy.dt)
            out.update({_equation_key(sw.equation): float(k) for sw, k in zip(sws, ks)})
    return out


def _equation_key(equation: str) -> str:
    return Reaction.parse(equation, 0.0).equation


def _build(scenario: Scenario, constraints: RobotConstraints, r_e: float | None) -> tuple[Policy | None, list[str]]:
    """The policy of a scenario and the list of every constraint it breaks (None for the policy
    when it cannot be built: a D that varies)."""
    problems = varying_diffusion_problems(
        scenario, "a task's command carries one D (and sigma, r_e from it), so it is not exported"
    )
    if problems:
        return None, problems
    dt, d, m = scenario.time.dt, scenario.dim, scenario.mass
    L, T = scenario.units.length, scenario.units.time
    reactions = [(rs, rs.reaction, k) for rs, k in zip(scenario.reactions, scenario.rate_bounds)]
    # Spontaneous switches per species, as the micro model runs them: (1 - exp(-K dt)) k_r / K
    # (with rate expressions, at the largest values).
    spontaneous: dict[str, list[int]] = {}
    for i, (_, rx, _k) in enumerate(reactions):
        if rx.order == 1:
            spontaneous.setdefault(rx.reactants[0], []).append(i)
    switch_p = {}
    for rs in spontaneous.values():
        switch_p.update(zip(rs, switch_probabilities([reactions[i][2] for i in rs], dt)))

    tasks = []
    for name in scenario.mobile_species:
        motion = scenario.motion_of(name)
        D_inh = motion.D_inh if constraints.D_inh is None else constraints.D_inh
        D = motion.D
        D_act = D - D_inh
        if D_act < -_RTOL * max(D, D_inh):
            problems.append(
                f"task {name}: D = {D:.6g} {L}^2/{T} is below the robot's inherent noise D_inh = {D_inh:.6g}, "
                "so D_act = D - D_inh would be negative; raise D to at least D_inh"
            )
        D_act = max(D_act, 0.0)
        speed = max_speed(scenario, motion)
        fs = flight_speed(scenario, motion, speed)
        vmax = constraints.max_flight_speed
        if vmax is not None and fs > vmax * (1 + _RTOL):
            problems.append(
                f"task {name}: flight speed max|v| + 2 sigma/dt = {speed:.6g} + {fs - speed:.6g} = {fs:.6g} {L}/{T} "
                f"exceeds max_flight_speed = {vmax:.6g}; lower v or D (or dt)"
            )
        field = motion.field
        heading = None
        if field.is_uniform and speed > 0:
            heading = tuple(float(c) for c in field.vector / speed)
        tasks.append(
            TaskPolicy(
                species=name,
                velocity=motion.velocity,
                heading=heading,
                D=D,
                D_inh=D_inh,
                D_act=D_act,
                sigma=math.sqrt(2.0 * D * dt),
                flight_speed=fs,
                switch_probability=float(sum(switch_p[i] for i in spontaneous.get(name, []))),
            )
        )

    encounters, switches = [], []
    mobile = set(scenario.mobile_species)
    default_r_e = scenario.options.micro.r_e if r_e is None else r_e
    pair_total: dict[tuple[str, str], float] = {}
    for i, (_rs, rx, k) in enumerate(reactions):
        expr = rx.k_expr.text if rx.k_expr is not None else None
        robots = [r for r in rx.reactants if r in mobile]
        if not robots:
            continue  # e.g. a flower that wilts: part of the scenario, not of what robots run
        robot = robots[0]
        if rx.order == 1:
            switches.append(
                SwitchPolicy(
                    reaction=i,
                    equation=rx.equation,
                    robot=robot,
                    k=k,
                    probability=float(switch_p[i]),
                    k_expression=expr,
                    probability_expression=None
                    if expr is None
                    else _switch_expression(
                        expr,
                        [
                            reactions[j][1].k_expr.text if reactions[j][1].k_expr is not None else repr(reactions[j][2])
                            for j in spontaneous[robot]
                        ],
                        dt,
                    ),
                )
            )
            continue
        partner = rx.reactants[1] if rx.reactants[0] == robot else rx.reactants[0]
        rule = encounter_rule(False, d, math.sqrt(2.0 * scenario.motion_of(robot).D * dt), r_e=default_r_e)
        radius = rule.radius
        if radius <= 0:
            problems.append(
                f"reactions[{i}] ({rx.equation}): sensing radius r_e = sigma = 0 because D = 0; "
                "set r_e explicitly (options.micro.r_e) or give the robot some noise"
            )
            continue
        if constraints.r_e_min is not None and radius < constraints.r_e_min * (1 - _RTOL):
            problems.append(
                f"reactions[{i}] ({rx.equation}): r_e = {radius:.6g} {L} is below the sensor's "
                f"r_e_min = {constraints.r_e_min:.6g}"
            )
        if constraints.r_e_max is not None and radius > constraints.r_e_max * (1 + _RTOL):
            problems.append(
                f"reactions[{i}] ({rx.equation}): r_e = {radius:.6g} {L} is above the sensor's "
                f"r_e_max = {constraints.r_e_max:.6g}"
            )
        V_e = 1.0 / rule.norm
        c_d = k * m / V_e
        p = rule.probability(k, m, dt)
        if p > 1 + _RTOL:
            where = "" if expr is None else f" at its largest (k = {k:.6g} somewhere in the domain during the run)"
            problems.append(
                f"reactions[{i}] ({rx.equation}): decision probability c_d dt = k m dt / V_e = {p:.6g} > 1{where}; "
                f"lower k or dt, or raise r_e to at least {min_sensing_radius(k, m, dt, d):.6g} {L}"
            )
        key = (robot, partner)
        pair_total[key] = pair_total.get(key, 0.0) + p
        encounters.append(
            EncounterPolicy(
                reaction=i,
                equation=rx.equation,
                robot=robot,
                partner=partner,
                partner_mobile=partner in mobile,
                k=k,
                r_e=radius,
                V_e=V_e,
                c_d=c_d,
                decision_probability=p,
                k_expression=expr,
                decision_expression=None if expr is None else f"({expr}) * {m * dt / V_e!r}",
            )
        )
    for (robot, partner), total in pair_total.items():
        n = sum(1 for e in encounters if (e.robot, e.partner) == (robot, partner))
        if n > 1 and total > 1 + _RTOL:
            problems.append(
                f"{robot} meeting {partner}: the {n} reactions' decision probabilities add up to {total:.6g} > 1"
            )
    problems.extend(_crowding_problems(scenario, encounters))
    read = {}  # the tables the velocities and rates read, by name
    for species in scenario.mobile_species:
        read.update(scenario.motion_of(species).field.tables())
    for _, rx, _ in reactions:
        if rx.k_expr is not None:
            read.update(rx.k_expr.tables())
    policy = Policy(
        tables={name: table.to_spec() for name, table in sorted(read.items())},
        scenario=scenario.name,
        scenario_hash=scenario.hash,
        dim=d,
        dt=dt,
        mass=m,
        units={"length": L, "time": T},
        tasks=tasks,
        encounters=encounters,
        switches=switches,
        constraints=constraints,
    )
    return policy, problems


def _crowding_problems(scenario: Scenario, encounters: list[EncounterPolicy]) -> list[str]:
    r"""Steps the micro model would refuse: a robot with more stationary partners within r_e
    than ``1 / (c_d dt)`` has a total probability above 1 in that step (docs/model.md 2.4).

    Partners are Poisson-distributed with mean ``lambda = x V_e / m`` at concentration x; the
    densest place is bounded by the largest initial total concentration of the robot's partner
    species in one cell (visits conserve U_k + P_k per cell). The expected number of refused
    steps is bounded by ``P(N > floor(1 / p)) * robots * steps``; one or more is a problem.
    """
    from scipy.stats import poisson

    problems = []
    if not encounters:
        return problems
    x0 = scenario.initial_concentration()
    names = scenario.species_names
    robots = float(sum(scenario.initial_counts()[names.index(s)].sum() for s in scenario.mobile_species))
    steps = scenario.time.n_steps
    for robot in sorted({e.robot for e in encounters}):
        mine = [e for e in encounters if e.robot == robot and not e.partner_mobile]
        if not mine:
            continue
        partners = sorted({e.partner for e in mine})
        density = float(x0[[names.index(q) for q in partners]].sum(axis=0).max())
        p = max(e.decision_probability for e in mine)
        r_e, V_e = mine[0].r_e, mine[0].V_e
        lam = density * V_e / scenario.mass
        crowd = math.floor(1.0 / p) if p > 0 else math.inf
        if not math.isfinite(crowd) or lam == 0:
            continue
        expected = float(poisson.sf(crowd, lam)) * robots * steps
        if expected >= 1:
            problems.append(
                f"task {robot}: with c_d dt = {p:.4g}, {crowd + 1} partners ({', '.join(partners)}) within "
                f"r_e = {r_e:.4g} make a step's total probability exceed 1; at the densest place "
                f"{lam:.3g} are expected within r_e, so up to {expected:.3g} steps of the run would be refused; "
                "raise r_e (a larger sensing radius lowers c_d dt)"
            )
    return problems


def policy_problems(
    scenario: Scenario, constraints: RobotConstraints | None = None, r_e: float | None = None
) -> list[str]:
    """Every reason the scenario's policy breaks the constraints (empty when it is realisable),
    a reason that several tasks or reactions share word for word on one line (as in
    :class:`PolicyError`)."""
    constraints = RobotConstraints.from_metadata(scenario.metadata) if constraints is None else constraints
    return fold_repeats(_build(scenario, constraints, r_e)[1])


def from_scenario(scenario: Scenario, constraints: RobotConstraints | None = None, r_e: float | None = None) -> Policy:
    r"""The control policy of ``scenario`` (docs/model.md 2.4, 5.3).

    constraints : robot limits; ``None`` reads them from the scenario's metadata
        (:meth:`RobotConstraints.from_metadata`; the pollination scenario states
        ``max_flight_speed = 16.4`` ft/s). Pass ``RobotConstraints()`` for no limits.
    r_e : sensing radius [length] for every encounter; ``None`` takes ``options.micro.r_e`` and,
        when that is unset, each robot's own ``sigma = sqrt(2 D dt)``.

    Raises :class:`PolicyError` listing every violated constraint, including ``c_d dt > 1`` and
    ``D < D_inh``; nothing is clipped.
    """
    constraints = RobotConstraints.from_metadata(scenario.metadata) if constraints is None else constraints
    policy, problems = _build(scenario, constraints, r_e)
    if problems:
        raise PolicyError(problems)
    return policy


def apply_policy(scenario: Scenario, policy: Policy) -> Scenario:
    r"""A copy of ``scenario`` whose micro run with ``encounter="policy"`` executes ``policy``.

    The copy takes the policy's step ``dt``, each task's velocity, ``D_inh`` and ``D_act``, the
    sensing radius (``options.micro.r_e``, ``encounter = "policy"``), and rate constants that
    reproduce the broadcast probabilities with the scenario's own element mass m:
    ``k = p V_e / (m dt)`` for encounters and, for the switches of one task, ``k_r = K p_r / P``
    with ``P = sum p``, ``K = -ln(1 - P) / dt`` (:func:`adrswarm.encounter.switch_rates`). Reactions are
    matched by equation; a task or reaction present on one side only is an error, as is a policy
    whose encounters use different sensing radii (the micro model has one ``r_e``).
    """
    problems: list[str] = []
    if policy.dim != scenario.dim:
        problems.append(f"the policy is {policy.dim}-D but the scenario is {scenario.dim}-D")
    tasks = {t.species: t for t in policy.tasks}
    mobile = scenario.mobile_species
    for name in mobile:
        if name not in tasks:
            problems.append(f"scenario task {name!r} has no entry in the policy")
    for name in tasks:
        if name not in mobile:
            problems.append(f"policy task {name!r} is not a mobile species of the scenario")
    radii = sorted({e.r_e for e in policy.encounters})
    if len(radii) > 1 and (radii[-1] - radii[0]) > _RTOL * radii[-1]:
        problems.append(f"the policy's encounters use different sensing radii {radii}; the micro model takes one r_e")
    by_eq = {_equation_key(e.equation): ("encounter", e) for e in policy.encounters}
    by_eq.update({_equation_key(s.equation): ("switch", s) for s in policy.switches})
    matched = set()
    dt = policy.dt
    d = scenario.dim
    r_e = radii[-1] if radii else None
    switch_k = _switch_rates(policy)
    # Rate constants reproduce the per-step probabilities with this scenario's element mass; the
    # parsed reactions are edited, not written out and read again.
    reactions = []
    for i, rs in enumerate(scenario.reactions):
        rx = rs.reaction
        key = rx.equation
        if not set(rx.reactants) & set(mobile):
            reactions.append(rs)  # no robot takes part: not in the policy, kept as it is
            continue
        if key not in by_eq:
            problems.append(f"reactions[{i}] ({key}) has no entry in the policy")
            continue
        matched.add(key)
        kind, entry = by_eq[key]
        if entry.k_expression is not None:
            # k(x, t) itself: the policy's probabilities at each place and time with its own mass
            ratio = policy.mass / scenario.mass if kind == "encounter" else 1.0
            k = entry.k_expression if ratio == 1.0 else f"({entry.k_expression}) * {ratio!r}"
        elif kind == "encounter":
            k = entry.decision_probability * ball_volume(r_e, d) / (scenario.mass * dt)
        else:
            if key not in switch_k:
                total = sum(sw.probability for sw in policy.switches if sw.robot == entry.robot)
                problems.append(
                    f"reactions[{i}] ({key}): the switching probabilities of task {entry.robot!r} add up "
                    f"to {total} per step; they must stay below 1"
                )
                continue
            k = switch_k[key]
        reactions.append(ReactionSpec(equation=rs.equation, k=k))
    for key in by_eq:
        if key not in matched:
            problems.append(f"policy reaction {key} is not a reaction of the scenario")
    if problems:
        raise PolicyError(problems)

    # One motion per distinct task motion; a scenario motion shared by tasks that the policy
    # moves differently is split per species.
    motions: dict[str, Motion] = {}
    groups: dict[str, list[str]] = {}
    for sp in scenario.species:
        if sp.motion is not None:
            groups.setdefault(sp.motion, []).append(sp.name)
    species = []
    for sp in scenario.species:
        if sp.motion is None:
            species.append(sp)
            continue
        t = tasks[sp.name]
        same = all(
            (tasks[o].velocity, tasks[o].D_inh, tasks[o].D_act) == (t.velocity, t.D_inh, t.D_act)
            for o in groups[sp.motion]
        )
        name = sp.motion if same else f"{sp.motion}_{sp.name}"
        motions[name] = Motion(velocity=tuple(t.velocity), D_inh=t.D_inh, D_act=t.D_act)
        species.append(sp if name == sp.motion else sp.model_copy(update={"motion": name}))
    micro = {"encounter": "policy", **({"r_e": r_e} if r_e is not None else {})}
    try:
        options = scenario.options.model_dump()
        options["micro"] = {**options["micro"], **micro}
        # the tables the policy's expressions read, as the policy carries them
        tables = {"tables": {**scenario.to_dict().get("tables", {}), **policy.tables}} if policy.tables else {}
        flown = scenario.replace(
            reactions=reactions,
            motions=motions,
            species=species,
            options=options,
            time=scenario.time.model_copy(update={"dt": dt}),
            **tables,
        )
    except ScenarioError as exc:
        raise PolicyError([f"applying the policy makes an invalid scenario: {p}" for p in exc.problems]) from None
    # The file may have been edited: what will be flown must still meet the policy's own robot
    # constraints (its max_flight_speed, sensing radii), recomputed from the velocities and D.
    problems = _build(flown, policy.constraints, r_e)[1]
    if problems:
        raise PolicyError([f"the policy breaks its own constraints: {p}" for p in problems])
    log.info("policy for %r applied: dt = %g, r_e = %s, %d tasks", policy.scenario, dt, r_e, len(tasks))
    return flown


def save_policy(policy: Policy, path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Write a policy as JSON, atomically; refuses to replace a file unless ``overwrite``."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --overwrite) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, policy.model_dump_json(indent=2) + "\n")
    return path


def load_policy(path: str | os.PathLike) -> Policy:
    """Read a policy written by :func:`save_policy` (validated; unknown keys are refused)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PolicyError([f"policy file not found: {path}"]) from None
    except UnicodeDecodeError:
        raise PolicyError([f"{path} is not UTF-8 text, so not a policy file"]) from None
    except json.JSONDecodeError as exc:
        raise PolicyError([f"{path} is not valid JSON: {exc}"]) from None
    if not isinstance(data, dict):
        raise PolicyError([f"{path}: a policy is a JSON object, got a {type(data).__name__}"])
    if data.get("format") != POLICY_FORMAT:
        raise PolicyError([f"{path}: format must be {POLICY_FORMAT!r}, got {data.get('format')!r}"])
    try:
        return Policy.model_validate(data)
    except ValidationError as exc:
        raise PolicyError([f"{path}: {p}" for p in format_validation_error(exc)]) from None
