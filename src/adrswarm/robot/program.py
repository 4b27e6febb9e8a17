r"""A :class:`~adrswarm.policy.Policy` as the decision tables a robot runs (docs/robots.md).

The policy file lists tasks, encounters and switches by name; a robot needs numbers: every kind
(task or object species) gets a code, every reaction what the robot and the object it acts on
become, and every rate either a per-step probability or a whitelisted expression tree of
``x, y, z, t``. :func:`program_of` builds these tables once; the C exporter
(:mod:`adrswarm.robot.codegen`) writes them out and the Python reference runtime
(:mod:`adrswarm.robot.runtime`) reads them, so both make the same decisions.

The arithmetic follows the micro model's policy mode (docs/model.md 2.3, 2.4) operation for
operation, so that a robot and its simulated twin agree bit for bit:

* a spontaneous switch r of a task with switches of total rate K fires with ``(1 - exp(-K dt))
  k_r / K`` per step; with a rate that depends on position or time, ``k_r(x, t) * ((1 - exp(-K
  dt)) / K)`` at the position where the step began and the middle of the step;
* an encounter r with an object sensed within ``r_e`` fires with ``c_d dt = k m dt / V_e`` per
  object, or ``(m dt (1 / V_e)) * k(x, t)`` at the position where the robot sensed;
* one uniform draw ``u`` picks the first reaction whose cumulative probability exceeds it:
  switches first (reaction order), then each sensed object in the order given, each with its
  reactions in reaction order.

A reaction between two robots (``C + S -> C + R``) runs as the micro model's pair phase does
(docs/model.md 2.6): the actor hears the tasks of the robots within its ``r_e`` (their broadcast),
claims one partner with the top of its unit interval, and the step's claims are resolved in
increasing actor id (:mod:`adrswarm.micro.interactions`). What a robot cannot run is refused with
one line (:class:`ExportError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adrswarm.expression import Expression, ExpressionError
from adrswarm.network import parse_equation
from adrswarm.numerics import ball_volume

__all__ = ["ExportError", "Choice", "Task", "RobotProgram", "program_of"]


class ExportError(ValueError):
    """A policy, or a part of it, that a robot cannot run; the message is one line."""


@dataclass(frozen=True)
class Choice:
    """One reaction as the robot runs it.

    partner : kind code of the sensed object (-1: a spontaneous switch; a task code: the partner
    is a robot of that task); new_task : the robot's task after it (-1: the robot stops, it is
    consumed); new_partner : the object's kind (a partner robot's task) after it (-1: removed,
    or the partner robot stops); created : kind codes of the inert products left where it happens.
    probability : the per-step probability of a constant rate (per object for an encounter);
    k : the rate constant (for a variable rate its largest value) [1/time or volume/(mass time)];
    k_tree : the rate's expression tree when it depends on x, y, z, t, else None;
    factor : for a variable encounter, ``m dt (1 / V_e)`` [mass time / length^d], the
    probability per unit k.
    """

    reaction: int
    equation: str
    partner: int
    new_task: int
    new_partner: int
    created: tuple[int, ...]
    probability: float
    k: float
    k_tree: tuple | None
    factor: float


@dataclass(frozen=True)
class Task:
    """One task: velocity trees per axis (d of them) [length/time], diffusion D and the part the
    controller adds D_act [length^2/time], sigma = sqrt(2 D dt) [length], sensing radius r_e
    [length] (0: it senses nothing), its switches, its encounters with objects (by partner kind,
    each in reaction order) and its pairs, the encounters with robots it claims (same order)."""

    name: str
    velocity: tuple[tuple, ...]
    D: float
    D_act: float
    sigma: float
    r_e: float
    switches: tuple[Choice, ...]
    encounters: tuple[Choice, ...]
    pairs: tuple[Choice, ...] = ()

    @property
    def variable_switches(self) -> bool:
        return any(c.k_tree is not None for c in self.switches)

    @property
    def variable_encounters(self) -> bool:
        return any(c.k_tree is not None for c in self.encounters)

    def encounters_with(self, kind: int) -> tuple[Choice, ...]:
        return tuple(c for c in self.encounters if c.partner == kind)


@dataclass(frozen=True)
class RobotProgram:
    """The decision tables of a policy: ``kinds`` names every code (tasks first, in the policy's
    order); ``dim``, ``dt`` [time]; ``variable_rates``: some rate depends on x, y, z, t (a
    conflict then compares rates where the object is)."""

    name: str
    scenario_hash: str
    dim: int
    dt: float
    kinds: tuple[str, ...]
    tasks: tuple[Task, ...]
    reactions: tuple[str, ...]  # equation of every reaction code (the scenario's reaction index)
    variable_rates: bool
    units: tuple[str, str] = ("", "")  # (length, time)

    @property
    def n_tasks(self) -> int:
        return len(self.tasks)

    def kind(self, name: str) -> int:
        return self.kinds.index(name)

    @property
    def has_pairs(self) -> bool:
        """Some task claims robots as partners (the message round of docs/robots.md)."""
        return any(t.pairs for t in self.tasks)

    def choices(self):
        """Every reaction the robots run, in reaction order."""
        return sorted((c for t in self.tasks for c in (*t.switches, *t.encounters, *t.pairs)), key=lambda c: c.reaction)

    def uses(self) -> set[str]:
        """The variables (x, y, z, t) some velocity or rate reads."""
        used: set[str] = set()
        for t in self.tasks:
            for tree in t.velocity:
                used |= Expression("", tree).variables()
            for c in (*t.switches, *t.encounters, *t.pairs):
                if c.k_tree is not None:
                    used |= Expression("", c.k_tree).variables()
        return used


def _outcome(reactant: str, products: list[str], same_kind) -> tuple[str | None, list[str]]:
    """The product ``reactant`` turns into (None: consumed) and the products left over: its own
    name if listed among the products of its kind (mobile or not), else the first of them
    (docs/model.md 2.4; the rule of :mod:`adrswarm.micro.plan`)."""
    same = [p for p in products if same_kind(p)]
    if not same:
        return None, list(products)
    pick = reactant if reactant in same else same[0]
    rest = list(products)
    rest.remove(pick)
    return pick, rest


def _parse(text, where: str, tables) -> Expression:
    try:
        return Expression.parse(text, tables=tables)
    except ExpressionError as exc:  # e.g. the name of a table that was not given
        raise ExportError(f"{where}: {exc}; pass the tables it reads (program_of(policy, tables=...))") from None


def _tree(text: str | None, where: str, tables) -> tuple | None:
    if text is None:
        return None
    expr = _parse(text, where, tables)
    return None if expr.is_constant else expr.tree


def program_of(policy, tables: dict | None = None) -> RobotProgram:
    """The decision tables of ``policy``; raises :class:`ExportError` (one line) for what a robot
    cannot run. ``tables`` (name -> :class:`adrswarm.tables.Table`): the fields given as data that
    its rates and velocities read by name (the export carries them as constant tables)."""
    task_names = [t.species for t in policy.tasks]
    for e in policy.encounters:
        if (e.partner_mobile or e.partner in task_names) and e.k_expression is not None:
            raise ExportError(
                f"reactions[{e.reaction}] ({e.equation}) between two robots has a rate that depends on position "
                f"or time ({e.k_expression}); the micro model runs only constant k for robot-robot reactions"
            )
    radii = sorted({e.r_e for e in policy.encounters})
    if len(radii) > 1:
        raise ExportError(f"the policy's encounters use different sensing radii {radii}; a robot senses with one r_e")
    entries = sorted([*policy.encounters, *policy.switches], key=lambda e: e.reaction)
    kinds = list(task_names)
    for e in entries:
        reactants, products = parse_equation(e.equation)
        for name in (*reactants, *products):
            if name not in kinds:
                kinds.append(name)
    mobile = set(task_names)
    d, dt, m = policy.dim, policy.dt, policy.mass

    def code(name: str | None) -> int:
        return -1 if name is None else kinds.index(name)

    switches: dict[str, list[Choice]] = {n: [] for n in task_names}
    encounters: dict[str, list[Choice]] = {n: [] for n in task_names}
    pairs: dict[str, list[Choice]] = {n: [] for n in task_names}
    # the micro model's switch probabilities: the task's total rate K first
    totals = {n: float(np.array([s.k for s in policy.switches if s.robot == n] or [0.0]).sum()) for n in task_names}
    for e in entries:
        reactants, products = parse_equation(e.equation)
        robot = e.robot
        new_task, rest = _outcome(robot, list(products), lambda p: p in mobile)
        k_tree = _tree(e.k_expression, f"reactions[{e.reaction}].k", tables)
        if len(reactants) == 1:
            total = totals[robot]
            p = -math.expm1(-total * dt) * e.k / total if total > 0 else 0.0
            choice = Choice(e.reaction, e.equation, -1, code(new_task), -1, (), p, e.k, k_tree, 0.0)
        else:
            partner = e.partner
            # the partner turns into a product of its own kind (a robot into a task), as in micro.plan
            same_kind = (lambda p: p in mobile) if partner in mobile else (lambda p: p not in mobile)
            new_partner, rest = _outcome(partner, rest, same_kind)
            factor = m * dt * (1.0 / ball_volume(e.r_e, d))
            choice = Choice(
                e.reaction,
                e.equation,
                code(partner),
                code(new_task),
                code(new_partner),
                (),
                e.decision_probability,
                e.k,
                k_tree,
                factor,
            )
        for p in rest:
            if p in mobile:
                raise ExportError(
                    f"reactions[{e.reaction}] ({e.equation}) creates a new robot {p!r}; "
                    "a robot can only change its own task"
                )
        choice = Choice(**{**choice.__dict__, "created": tuple(code(p) for p in rest)})
        if len(reactants) == 1:
            switches[robot].append(choice)
        else:
            (pairs if e.partner in mobile else encounters)[robot].append(choice)

    tasks = []
    for t in policy.tasks:
        velocity = tuple(_parse(v, f"task {t.species}: velocity", tables).tree for v in t.velocity)
        if len(velocity) != d:
            raise ExportError(f"task {t.species}: velocity has {len(velocity)} components, the policy is {d}-D")
        r_e = radii[0] if encounters[t.species] or pairs[t.species] else 0.0
        # what apply_policy flies: D = D_inh + D_act (the policy's D but for rounding)
        D = t.D_inh + t.D_act
        tasks.append(
            Task(
                t.species,
                velocity,
                D,
                t.D_act,
                math.sqrt(2.0 * D * dt),
                r_e,
                tuple(switches[t.species]),
                tuple(encounters[t.species]),
                tuple(pairs[t.species]),
            )
        )
    names = {e.reaction: e.equation for e in entries}
    n_r = max(names) + 1 if names else 0
    return RobotProgram(
        name=policy.scenario,
        scenario_hash=policy.scenario_hash,
        dim=d,
        dt=dt,
        kinds=tuple(kinds),
        tasks=tuple(tasks),
        reactions=tuple(names.get(r, "") for r in range(n_r)),
        variable_rates=any(e.k_expression is not None for e in entries),
        units=(policy.units.get("length", ""), policy.units.get("time", "")),
    )
