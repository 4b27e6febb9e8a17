r"""The Python reference runtime of an exported policy: the same step contract as the C.

For simulators and ROS 2 nodes written in Python (docs/robots.md). :class:`Runtime` reads the
decision tables of :mod:`adrswarm.robot.program` and evaluates expressions with Python floats
and :mod:`math` (IEEE double, as C's ``<math.h>``), so that its decisions equal the generated
C's, which the tests check bit for bit against each other and against the micro model.

Step contract (one call per robot and step n, time ``t = n dt``):

1. ``u`` = the first uniform of the robot's stream for step n (``generator.stream(seed, n,
   robot)``), drawn before it moves; its twin's motion noise are the normals after it;
2. the robot moves by the command of its task (:meth:`Runtime.command` at the position where
   the step began and time n dt);
3. it senses the objects within ``r_e`` of where it arrived, by kind, in any fixed order, and
   (policies with robot-robot reactions) hears the tasks the robots within ``r_e`` broadcast;
4. :meth:`Runtime.step` decides: the new task, the reaction (-1: none), which sensed object it
   acts on (index, -1: none) and that object's new kind, or which heard robot it claims as
   partner (index, -1: none) and that robot's new task, and the command for step n + 1;
5. claims of the step are settled by :meth:`Runtime.resolve` in increasing actor id (the micro
   model's pair rule); a robot taken as a partner drops its own choice;
6. if the object's kind changed before the robot acted (another robot was first),
   :meth:`Runtime.retarget` with the kind it has now and the robot's next uniform.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from adrswarm.robot.program import ExportError, RobotProgram, program_of

__all__ = ["Command", "Decision", "Runtime", "OK", "OVERFULL", "BAD_TASK", "BAD_CLAIMS", "evaluate", "fired_claims"]

OK, OVERFULL, BAD_TASK, BAD_CLAIMS = 0, 1, 2, 3  # step status, as the C's return codes


@dataclass(frozen=True)
class Command:
    """The motion of one step: drift ``velocity`` [length/time] (3 components, unused axes 0),
    the task's diffusion ``D`` and the part the controller adds ``D_act`` [length^2/time],
    ``sigma = sqrt(2 D dt)`` [length] and the sensing radius ``r_e`` [length] (0: sense nothing)."""

    velocity: tuple[float, float, float]
    D: float
    D_act: float
    sigma: float
    r_e: float


STOPPED = Command((0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Decision:
    """What one step decided: ``task`` (-1: the robot stops), ``reaction`` (-1: none), ``object``
    (index into the sensed list, -1: none), ``object_kind`` (its kind after the reaction, -1:
    removed), ``command`` for the next step, ``status`` (OK; OVERFULL: the step's probabilities
    added up to more than 1, the step is too coarse; BAD_TASK: an unknown task code), ``partner``
    (index into the heard robots of the one claimed, -1: none) and ``partner_task`` (its task if
    the claim fires, -1: it stops)."""

    task: int
    reaction: int
    object: int
    object_kind: int
    command: Command
    status: int = OK
    partner: int = -1
    partner_task: int = -1


def fired_claims(claims) -> list[bool]:
    """Which claims ``(actor id, partner id, reaction)`` fire, settled in increasing actor id (the
    micro model's pair rule, :data:`adrswarm.micro.interactions.PAIR_RULE`): a claim fires only
    if neither robot took part in a claim that fired before it."""
    fired = [False] * len(claims)
    busy: set[int] = set()
    for k in sorted(range(len(claims)), key=lambda k: claims[k][0]):
        actor, partner = int(claims[k][0]), int(claims[k][1])
        if actor not in busy and partner not in busy:
            fired[k] = True
            busy.update((actor, partner))
    return fired


def _div(a: float, b: float) -> float:
    try:
        return a / b
    except ZeroDivisionError:
        return math.nan if a == 0.0 or a != a else math.copysign(math.inf, a) * math.copysign(1.0, b)


def share(k_new: float, k_chosen: float) -> float:
    """The conflict rule's k_new / k_chosen (micro.compiled.conflict_share): a chosen rate that is
    0 where the object is counts as its limit, inf for k_new > 0 and 0 for k_new = 0."""
    if k_chosen == 0.0:
        return math.inf if k_new > 0.0 else 0.0
    return k_new / k_chosen


def _pow(a: float, b: float) -> float:
    try:
        return math.pow(a, b)
    except ValueError:
        return math.inf if a == 0.0 else math.nan  # 0 to a negative power; a negative base
    except OverflowError:
        return math.inf if a > 0 or float(b).is_integer() and b % 2 == 0 else -math.inf


def _log(a: float) -> float:
    if a == 0.0:
        return -math.inf
    return math.log(a) if a > 0 else math.nan


def _exp(a: float) -> float:
    try:
        return math.exp(a)
    except OverflowError:
        return math.inf


def _sign(a: float) -> float:
    return 1.0 if a > 0 else (-1.0 if a < 0 else a)


_FUNCS = {
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "exp": _exp,
    "log": _log,
    "sqrt": lambda a: math.sqrt(a) if a >= 0 else math.nan,
    "tanh": math.tanh,
    "abs": math.fabs,
    "sign": _sign,
    "atan2": math.atan2,
}
_BIN = {
    "+": lambda a, b: a + b,
    "-": lambda a, b: a - b,
    "*": lambda a, b: a * b,
    "/": _div,
    "**": _pow,
    "<": lambda a, b: 1.0 if a < b else 0.0,
    "<=": lambda a, b: 1.0 if a <= b else 0.0,
    ">": lambda a, b: 1.0 if a > b else 0.0,
    ">=": lambda a, b: 1.0 if a >= b else 0.0,
}
_AXIS = {"x": 0, "y": 1, "z": 2}


_PACKED: dict[tuple[int, tuple], object] = {}


def _table_at(node: tuple, x, t: float) -> float:
    """A table node ("tab", name, Table, derivative axes) at (x, t): the tables module's lookup."""
    from adrswarm.interpreter import packed_at_xyzt
    from adrswarm.tables import pack

    key = (id(node[2]), node[3])
    if key not in _PACKED:
        _PACKED[key] = (node[2], pack(node[2], node[3]))  # the table kept alive with its packed data
    return float(packed_at_xyzt(_PACKED[key][1], 0, float(x[0]), float(x[1]), float(x[2]), float(t)))


def evaluate(tree: tuple, x, t: float) -> float:
    """An expression tree (:mod:`adrswarm.expression`) at x [3] [length] and t [time]."""
    kind = tree[0]
    if kind == "tab":
        return _table_at(tree, x, t)
    if kind == "c":
        return float(tree[1])
    if kind == "v":
        return float(t) if tree[1] == "t" else float(x[_AXIS[tree[1]]])
    if kind == "neg":
        return -evaluate(tree[1], x, t)
    if kind == "f":
        return float(_FUNCS[tree[1]](*(evaluate(a, x, t) for a in tree[2:])))
    return _BIN[kind](evaluate(tree[1], x, t), evaluate(tree[2], x, t))


def _point(x) -> tuple[float, float, float]:
    x = [float(v) for v in x] + [0.0, 0.0, 0.0]
    return x[0], x[1], x[2]


class Runtime:
    """The exported policy in Python; ``Runtime(policy, tables=None)`` (a Policy, with the tables
    its expressions read by name, or its RobotProgram).

    Task and object kinds are codes: ``kinds`` names them (tasks first).
    """

    def __init__(self, policy, tables: dict | None = None):
        self.program: RobotProgram = policy if isinstance(policy, RobotProgram) else program_of(policy, tables)
        self.kinds = self.program.kinds
        self.dt = self.program.dt

    def _task(self, task: int):
        if not 0 <= task < self.program.n_tasks:
            raise ExportError(f"task must be a task code in [0, {self.program.n_tasks - 1}], got {task}")
        return self.program.tasks[task]

    def command(self, task: int, x, step: int) -> Command:
        """The motion command of ``task`` at position x [length] in step ``step`` (t = step dt)."""
        if task < 0:
            return STOPPED
        spec = self._task(task)
        q, t = _point(x), step * self.dt
        v = [evaluate(tree, q, t) for tree in spec.velocity] + [0.0] * (3 - len(spec.velocity))
        return Command((v[0], v[1], v[2]), spec.D, spec.D_act, spec.sigma, spec.r_e)

    def step(self, task: int, x_start, x, step: int, sensed, u: float, heard=()) -> Decision:
        """Decide step ``step``: the robot began it at x_start and sensed ``sensed`` (kind codes of
        the objects within r_e, in a fixed order) at x, where it is now, and heard ``heard`` (the
        tasks of the robots within r_e, in a fixed order); u is its first uniform."""
        if not 0 <= task < self.program.n_tasks:
            return Decision(task, -1, -1, -1, STOPPED, BAD_TASK)
        spec = self.program.tasks[task]
        dt = self.dt
        t_mid = step * dt + 0.5 * dt
        chosen, obj, cum = None, -1, 0.0
        if spec.variable_switches:
            q = _point(x_start)
            rates = [evaluate(c.k_tree, q, t_mid) if c.k_tree is not None else c.k for c in spec.switches]
            total = 0.0
            for k in rates:
                total += k
            scale = -math.expm1(-total * dt) / total if total > 0.0 else 0.0
            probabilities = [k * scale for k in rates]
        else:
            probabilities = [c.probability for c in spec.switches]
        for c, p in zip(spec.switches, probabilities):
            cum += p
            if chosen is None and u < cum:
                chosen = c
        if spec.r_e > 0.0 and len(sensed):
            q = _point(x)
            by_kind: dict[int, list] = {}
            for c in spec.encounters:
                p = c.factor * evaluate(c.k_tree, q, t_mid) if c.k_tree is not None else c.probability
                by_kind.setdefault(c.partner, []).append((c, p))
            for j, kind in enumerate(sensed):
                for c, p in by_kind.get(int(kind), ()):
                    cum += p
                    if chosen is None and u < cum:
                        chosen, obj = c, j
        status = OVERFULL if cum > 1.0 else OK
        mate = -1
        if spec.r_e > 0.0 and spec.pairs:
            # the robots heard: pair probabilities from the top of the unit interval (1 - u)
            v, top, pair = 1.0 - u, 0.0, None
            for j, kind in enumerate(heard):
                for c in spec.pairs:
                    if c.partner != int(kind):
                        continue
                    top += c.probability
                    if pair is None and v < top:
                        pair, mate = c, j
            if cum + top > 1.0:  # the whole total, objects and robots (the micro model's check)
                status = OVERFULL
            if pair is not None:
                chosen, obj = pair, -1
        return self._decided(task, chosen, obj, x, step, status, mate)

    def _decided(self, task, chosen, obj, x, step, status, mate=-1) -> Decision:
        if chosen is None:
            return Decision(task, -1, -1, -1, self.command(task, x, step + 1), status)
        return Decision(
            chosen.new_task,
            chosen.reaction,
            obj,
            chosen.new_partner if obj >= 0 else -1,
            self.command(chosen.new_task, x, step + 1),
            status,
            mate,
            chosen.new_partner if mate >= 0 else -1,
        )

    def resolve(self, me: int, task: int, x, step: int, decision: Decision, claims) -> Decision:
        """The message round's second phase: robot ``me`` (of ``task``, at x, in step ``step``)
        with its ``decision`` and the step's ``claims`` ((actor id, partner id, reaction), its
        own among them) settled by :func:`fired_claims`. Taken as a partner, the robot takes the
        claim's partner task and drops its own choice; its own claim failed, it keeps its task.
        Exact when ``claims`` holds every claim connected to ``me`` through shared robots."""
        self._task(task)
        claims = list(claims)
        fired = fired_claims(claims)
        mine = [k for k, c in enumerate(claims) if int(c[0]) == me]
        if decision.partner >= 0 and not mine:
            return Decision(**{**decision.__dict__, "status": BAD_CLAIMS})
        taken = [k for k, c in enumerate(claims) if fired[k] and int(c[1]) == me]
        if taken:
            r = int(claims[taken[0]][2])
            match = [c for t in self.program.tasks for c in t.pairs if c.reaction == r and c.partner == task]
            if not match:
                return Decision(**{**decision.__dict__, "status": BAD_CLAIMS})
            new = match[0].new_partner
            return Decision(new, r, -1, -1, self.command(new, x, step + 1), OK)
        if decision.partner >= 0 and not fired[mine[0]]:
            return self._decided(task, None, -1, x, step, OK)
        return Decision(**{**decision.__dict__, "status": OK})

    def retarget(self, task: int, reaction: int, kind_now: int, x, step: int, u2: float) -> Decision:
        """The robot chose ``reaction`` on an object that is now of kind ``kind_now`` (-1: gone):
        it fires the matching reaction r' with probability k_r' / k_r (u2: its next uniform),
        else none. Rates that depend on position are read at x (the object's position) and the
        middle of the step. ``object`` is 0 when it fires (the same object)."""
        spec = self._task(task)
        picked = [c for c in spec.encounters if c.reaction == reaction]
        if not picked:
            raise ExportError(f"reaction {reaction} is not an encounter of task {self.kinds[task]}")
        chosen = None
        if kind_now >= 0:
            q, t_mid = _point(x), step * self.dt + 0.5 * self.dt
            variable = self.program.variable_rates

            def rate(c):
                return (evaluate(c.k_tree, q, t_mid) if c.k_tree is not None else c.k) if variable else c.k

            k_chosen, cum = rate(picked[0]), 0.0
            for c in spec.encounters_with(kind_now):
                cum += share(rate(c), k_chosen)
                if u2 < cum:
                    chosen = c
                    break
        return self._decided(task, chosen, 0, x, step, OK)
