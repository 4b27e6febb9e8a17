r"""A swarm of robots that each run only the exported C, in a simulated world (docs/robots.md).

:func:`fly` places the robots and objects of a scenario (the micro model's initial placement for
a seed), then steps every robot with the compiled policy (``harness.c``) through the step
contract: the world integrates the motion command (``x + v dt + sigma N(0, 1)``, the walls of
the domain), lists the objects within ``r_e`` by plain distance checks and the robots each one
hears, every robot decides, the robots the step's claims name settle them (``adrs_resolve``),
and the robots act in index order (``adrs_retarget`` when an object changed first). No part of
the micro model's step runs: it reproduces the swarm only if the exported policy does.

The result carries, per robot, what it contributed to every species' count (its final task, the
objects it changed, the products it left), so that the standard error of each count follows
from the sample (:meth:`Flight.standard_errors`).
"""

from __future__ import annotations

import ctypes
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adrswarm.robot.native import CClaim, CDecision, NativeRuntime, compile_policy
from adrswarm.robot.program import ExportError, RobotProgram

__all__ = ["HARNESS_SOURCE", "Flight", "compile_harness", "fly"]

HARNESS_SOURCE = Path(__file__).with_name("harness.c")
_MAX_CELLS = 1 << 20  # the sensing grid's cells: edge >= r_e, at most about this many
_FLYING, _LEFT, _STOPPED = 0, 1, 2


def compile_harness(policy, directory: str | os.PathLike) -> NativeRuntime:
    """The compiled export of ``policy`` with the harness (and its batch drivers) linked in."""
    native = compile_policy(policy, directory, extra_sources=(HARNESS_SOURCE,))
    lib, p = native.lib, ctypes.c_void_p
    lib.adrs_swarm_run.argtypes = [
        ctypes.c_int,
        ctypes.c_int64,
        ctypes.c_uint64,
        ctypes.c_int64,
        ctypes.c_int64,
        *[p] * 6,
        ctypes.c_double,
        *[p] * 8,
        ctypes.c_int64,
        *[p] * 6,
        ctypes.c_int64,
        *[p] * 11,
    ]
    lib.adrs_swarm_run.restype = ctypes.c_int
    lib.adrs_batch_step.argtypes = [ctypes.c_int64, *[p] * 10]
    lib.adrs_batch_move.argtypes = [ctypes.c_int64, ctypes.c_uint64, ctypes.c_int, *[p] * 7]
    return native


def _ptr(a: np.ndarray):
    assert a.flags.c_contiguous
    return a.ctypes.data


@dataclass(frozen=True)
class Flight:
    """What a harness flight ended with: ``counts`` int64 [n_s] per scenario species (flying
    robots by task, objects by kind, created products); ``left`` int64 [n_s] robots gone through
    an open side by their task; ``contributions`` int64 [n_robots, n_s], robot i's part of
    ``counts`` (its final task and the changes it made), so counts = objects at the start + the
    column sums; ``gone`` int64 [n_robots, n_s], robot i's part of ``left``; ``mass`` [mass]
    the element mass."""

    species: tuple[str, ...]
    counts: np.ndarray
    left: np.ndarray
    contributions: np.ndarray
    gone: np.ndarray
    mass: float

    def standard_errors(self) -> tuple[np.ndarray, np.ndarray]:
        r"""Standard errors of ``counts`` and ``left`` from the sample of robots: ``sqrt(n) s``,
        s the sample standard deviation of the robots' contributions (robots are independent)."""
        n = self.contributions.shape[0]
        return (math.sqrt(n) * self.contributions.std(axis=0, ddof=1), math.sqrt(n) * self.gone.std(axis=0, ddof=1))


def fly(native: NativeRuntime, scenario, seed: int, n_steps: int | None = None) -> Flight:
    """Fly ``scenario``'s robots, every one running only ``native``'s C, for its n_steps."""
    from adrswarm.micro.plan import make_plan
    from adrswarm.micro.state import initial_state
    from adrswarm.numerics import boundary_codes

    program: RobotProgram = native.program
    d, names = scenario.dim, scenario.species_names
    if scenario.options.micro.encounter == "shortcut":
        raise ExportError(
            "the scenario runs the shortcut encounter mode, which moves a robot onto the object it reacts with "
            "(a Gaussian-weighted jump) and no robot can do; fly apply_policy(scenario, policy), which senses "
            "within r_e (encounter = 'policy')"
        )
    if scenario.dim != program.dim:
        raise ExportError(f"the policy is {program.dim}-D but the scenario is {d}-D")
    plan = make_plan(scenario, scenario.options.micro)
    state = initial_state(scenario, plan, seed)
    code = np.array([program.kinds.index(s) if s in program.kinds else -2 for s in names], dtype=np.int32)
    species_of = {int(c): s for s, c in enumerate(code) if c >= 0}
    n = len(state.pos)
    pos = np.zeros((n, 3))
    pos[:, :d] = state.pos
    task = code[state.spc].astype(np.int32)
    status = np.zeros(n, dtype=np.uint8)
    obj = np.zeros((len(state.spos), 3))
    obj[:, :d] = state.spos
    kind = np.where(state.sspc >= 0, code[np.maximum(state.sspc, 0)], -1).astype(np.int32)
    lower, upper = np.asarray(scenario.domain.lower, float), np.asarray(scenario.domain.upper, float)
    r_e = max([t.r_e for t in program.tasks] + [0.0])
    edge = max(r_e * (1 + 1e-9), (float(np.prod(upper - lower)) / _MAX_CELLS) ** (1.0 / d))
    shape = np.maximum(1, np.ceil((upper - lower) / edge).astype(np.int64))
    cells = np.zeros(len(obj), dtype=np.int64)
    stride = 1
    for a in range(d):
        c = np.clip(np.floor((obj[:, a] - lower[a]) / edge).astype(np.int64), 0, shape[a] - 1)
        cells += c * stride
        stride *= shape[a]
    order = np.argsort(cells, kind="stable").astype(np.int64)
    start = np.zeros(int(np.prod(shape)) + 1, dtype=np.int64)
    np.add.at(start, cells + 1, 1)
    start = np.cumsum(start)
    bounds = scenario.domain.boundaries()
    kind_lo = boundary_codes([lo for lo, _ in bounds]).astype(np.int32)
    kind_hi = boundary_codes([hi for _, hi in bounds]).astype(np.int32)
    n_r = len(program.reactions)
    created_start = np.zeros(n_r + 1, dtype=np.int64)
    created_kind = []
    for c in program.choices():
        created_start[c.reaction + 1] = len(c.created)
        created_kind += list(c.created)
    created_start = np.cumsum(created_start)
    created_kind = np.array(created_kind or [0], dtype=np.int32)
    events = np.zeros((n, max(n_r, 1)), dtype=np.int64)
    created = np.zeros(len(program.kinds), dtype=np.int64)
    is_pair = np.zeros(max(n_r, 1), dtype=np.uint8)
    for t in program.tasks:
        for c in t.pairs:
            is_pair[c.reaction] = 1
    room = 1 << 16
    sensed_id, sensed_kind = np.zeros(room, dtype=np.int64), np.zeros(room, dtype=np.int32)
    # per-robot scratch of the phased step (harness.c): new positions, draws, decisions, claims
    x_new, u_of, stream = np.zeros((n, 3)), np.zeros(n), np.zeros(n, dtype=np.uint64)
    decision = np.zeros(max(n, 1) * ctypes.sizeof(CDecision), dtype=np.uint8)
    object_of, seen = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int32)
    claims = np.zeros(max(n, 1) * ctypes.sizeof(CClaim), dtype=np.uint8)
    claim_state = np.zeros(max(n, 1), dtype=np.uint8)
    robot_start, robot_list = np.zeros(int(np.prod(shape)) + 1, dtype=np.int64), np.zeros(max(n, 1), dtype=np.int64)
    problem = np.zeros(2, dtype=np.int64)
    steps = scenario.time.n_steps if n_steps is None else int(n_steps)
    kinds_before = kind.copy()
    result = native.lib.adrs_swarm_run(
        d,
        n,
        seed,
        0,
        steps,
        _ptr(pos),
        _ptr(task),
        _ptr(status),
        _ptr(obj),
        _ptr(kind),
        _ptr(lower),
        edge,
        _ptr(shape),
        _ptr(start),
        _ptr(order),
        _ptr(lower),
        _ptr(upper),
        _ptr(kind_lo),
        _ptr(kind_hi),
        _ptr(events),
        max(n_r, 1),
        _ptr(created_start),
        _ptr(created_kind),
        _ptr(created),
        _ptr(is_pair),
        _ptr(sensed_id),
        _ptr(sensed_kind),
        room,
        _ptr(x_new),
        _ptr(u_of),
        _ptr(stream),
        _ptr(decision),
        _ptr(object_of),
        _ptr(seen),
        _ptr(claims),
        _ptr(claim_state),
        _ptr(robot_start),
        _ptr(robot_list),
        _ptr(problem),
    )
    if result != 0:
        what = {1: "its probabilities added up to more than 1", 3: "its claims did not settle"}.get(
            result, "it sensed too many objects and robots"
        )
        raise ExportError(f"robot {problem[0]} at step {problem[1]}: {what}")
    n_s = len(names)
    # each reaction's change of the counts: the robot's task, the object's kind, the products
    delta = np.zeros((max(n_r, 1), n_s), dtype=np.int64)
    for c in program.choices():
        if c.partner >= program.n_tasks:  # an object; a partner robot's change is its final task
            delta[c.reaction, species_of[c.partner]] -= 1
            if c.new_partner >= 0:
                delta[c.reaction, species_of[c.new_partner]] += 1
        for k in c.created:
            delta[c.reaction, species_of[k]] += 1
    contributions = events @ delta
    flying = status == _FLYING
    contributions[np.flatnonzero(flying), [species_of[int(t)] for t in task[flying]]] += 1
    start_counts = np.bincount([species_of[int(k)] for k in kinds_before if k >= 0], minlength=n_s)
    counts = start_counts + contributions.sum(axis=0)
    check = np.bincount([species_of[int(k)] for k in kind if k >= 0], minlength=n_s)
    check += np.bincount([species_of[int(t)] for t in task[flying]], minlength=n_s)
    for k in np.flatnonzero(created):
        check[species_of[int(k)]] += created[k]
    if not np.array_equal(check, counts):  # the world's state and the robots' tallies must agree
        raise AssertionError(f"harness bookkeeping: {check} != {counts}")
    gone = np.zeros((n, n_s), dtype=np.int64)
    away = np.flatnonzero(status == _LEFT)
    gone[away, [species_of[int(t)] for t in task[away]]] = 1
    return Flight(tuple(names), counts, gone.sum(axis=0), contributions, gone, float(scenario.mass))
