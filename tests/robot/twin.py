"""Replays a micro run in policy mode through an exported robot runtime, step by step.

The micro model's :class:`~adrswarm.micro.run.Simulation` is advanced one step at a time; before
each step the state is copied, so every input a tracked robot's policy used can be rebuilt
exactly: its task and position at the start of the step, its first uniform (the counter-based
stream), its move (the runtime's motion command and the stream's normals, folded by the micro
model's boundary rule), and the stationary elements within r_e of where it arrived, in the
micro model's own candidate order (its cell list). The runtime decides from these alone; the
replay checks the decision against what the micro model did (``choice``, ``target``, the new
species), robot-step by robot-step, and resolves conflicts by the runtime's ``retarget``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from adrswarm.micro import compiled as K
from adrswarm.micro.run import Simulation
from adrswarm.micro.tracks import chosen_robots
from adrswarm.policy import apply_policy, from_scenario
from adrswarm.scenario import Scenario


def policy_scenario(scenario: Scenario, n_robots: int | None = None, t_end: float | None = None):
    """The example's policy and the scenario that flies it in policy mode; fewer robots and a
    shorter flight keep a replay quick (the per-robot probabilities are the policy's whatever the
    population: apply_policy rescales k by the element mass)."""
    policy = from_scenario(scenario)
    data = scenario.to_dict()
    if n_robots is not None:
        data["population"] = {"n_robots": n_robots}
    if t_end is not None:
        data["time"]["t_end"] = t_end
        data["time"]["output_every"] = t_end
    return policy, apply_policy(Scenario.from_dict(data), policy)


@dataclass
class Tally:
    decisions: int = 0  # robot-steps decided and compared
    reactions: int = 0  # of which a reaction fired
    encounters: int = 0  # of which with a sensed object
    sensed: int = 0  # robot-steps that sensed at least one object
    conflicts: int = 0  # retargets (another robot changed the object first)
    left: int = 0  # robots that left through an open side
    mismatches: list = field(default_factory=list)


def _codes(scenario: Scenario, kinds) -> np.ndarray:
    return np.array([kinds.index(n) if n in kinds else -2 for n in scenario.species_names], dtype=np.int64)


def _move(rt, cmd, x_start, seed, step, i, d, sim):
    """The twin's move: ``x + v dt + sigma Z`` (Z: the normals after u in its stream), folded."""
    st = rt.stream(seed, step, i)
    u, st = rt.uniform(st)
    x = [0.0, 0.0, 0.0]
    for a in range(d):
        x[a] = x_start[a] + cmd.velocity[a] * rt.dt
    for a in range(d):
        z, st = rt.normal(st)
        x[a] = x[a] + cmd.sigma * z
    box = sim.tuples.box
    x0, x1, x2, inside = K.fold_point(d, x[0], x[1], x[2], box.lower, box.upper, box.kind_lo, box.kind_hi)
    return u, st, (x0, x1, x2), inside


def _sensed(sim, x, r_e, sspc, d):
    """Stationary elements within r_e of x, in the micro model's candidate order (non-periodic)."""
    cells = sim.cells
    flat, stride = 0, 1
    for a in range(d):
        c = min(max(int(math.floor((x[a] - cells.lower[a]) * (1.0 / cells.cell_size))), 0), cells.shape[a] - 1)
        flat += c * stride
        stride *= cells.shape[a]
    ids = cells.nb_list[cells.nb_start[flat]:cells.nb_start[flat + 1]]
    ids = ids[sspc[ids] >= 0]
    diff = cells.spos[ids, 0] - x[0]
    dist2 = diff * diff
    for a in range(1, d):
        diff = cells.spos[ids, a] - x[a]
        dist2 = dist2 + diff * diff
    return ids[dist2 < r_e * r_e]


def replay(scenario: Scenario, runtimes, seed: int, n_track: int, n_steps: int | None = None) -> Tally:
    """Run ``scenario`` (policy mode) for ``n_steps`` and check the decisions of ``n_track``
    tracked robots with every runtime in ``runtimes`` (the first drives; the others must agree
    with it call for call)."""
    rt = runtimes[0]
    sim = Simulation(scenario, scenario.options.micro, seed)
    assert not sim.plan.any_periodic and sim.plan.pairs is None
    st, d = sim.state, scenario.dim
    code = _codes(scenario, list(rt.kinds))
    static_of = sim.plan.static_of
    robots = chosen_robots(len(st.pos), n_track, seed)
    tally = Tally()
    n_steps = scenario.time.n_steps if n_steps is None else n_steps
    for step in range(n_steps):
        pos0, spc0, status0, sspc0 = st.pos.copy(), st.spc.copy(), st.status.copy(), st.sspc.copy()
        sim.advance(1)
        for i in robots:
            if status0[i] != K.ACTIVE:
                continue
            task = int(code[spc0[i]])
            x_start = tuple(pos0[i]) + (0.0,) * (3 - d)
            cmd = rt.command(task, x_start, step)
            u, after_noise, x, inside = _move(rt, cmd, x_start, seed, step, i, d, sim)
            if not inside:  # it left through an open side: it decides nothing, as in the micro model
                if st.status[i] != K.LEFT:
                    tally.mismatches.append((step, int(i), "left", int(st.status[i])))
                tally.left += 1
                continue
            if tuple(st.pos[i]) != x[:d]:
                tally.mismatches.append((step, int(i), "position", tuple(st.pos[i]), x[:d]))
                continue
            ids = _sensed(sim, x, cmd.r_e, sspc0, d) if cmd.r_e > 0 else np.zeros(0, dtype=np.int64)
            kinds = [int(code[s]) for s in sspc0[ids]]
            dec = rt.step(task, x_start, x, step, kinds, u)
            for other in runtimes[1:]:
                if other.command(task, x_start, step) != cmd or other.step(task, x_start, x, step, kinds, u) != dec:
                    tally.mismatches.append((step, int(i), "runtimes differ", dec))
            tally.decisions += 1
            tally.sensed += bool(len(ids))
            target = int(ids[dec.object]) if dec.object >= 0 else -1
            if (dec.reaction, target) != (int(st.choice[i]), int(st.target[i])):
                tally.mismatches.append((step, int(i), "choice", (dec.reaction, target),
                                         (int(st.choice[i]), int(st.target[i]))))
                continue
            if dec.reaction >= 0:
                tally.reactions += 1
                tally.encounters += target >= 0
            if target >= 0:
                now = _kind_when_acting(sim, rt, code, spc0, sspc0, static_of, seed, step, i, target, d)
                if now != sspc0[target]:
                    tally.conflicts += 1
                    u2 = _second_uniform(rt, seed, step, i, d)
                    where = tuple(sim.cells.spos[target]) + (0.0,) * (3 - d)
                    kind_now = int(code[now]) if now >= 0 else -1
                    dec = rt.retarget(task, dec.reaction, kind_now, where, step, u2)
                    for other in runtimes[1:]:
                        if other.retarget(task, int(st.choice[i]), kind_now, where, step, u2) != dec:
                            tally.mismatches.append((step, int(i), "runtimes differ on retarget", dec))
            expect = int(code[st.spc[i]]) if st.status[i] == K.ACTIVE else -1
            if dec.task != expect:
                tally.mismatches.append((step, int(i), "task", dec.task, expect))
    return tally


def _second_uniform(rt, seed, step, i, d):
    st = rt.stream(seed, step, i)
    _, st = rt.uniform(st)
    for _ in range(d):
        _, st = rt.normal(st)
    return rt.uniform(st)[0]


def _kind_when_acting(sim, rt, code, spc0, sspc0, static_of, seed, step, i, target, d):
    """The species of element ``target`` when robot i acts: the robots of lower index that chose
    it this step act first, each by the conflict rule, replayed with the runtime."""
    st = sim.state
    kind = int(sspc0[target])
    species = {c: s for s, c in enumerate(code) if c >= 0}
    for k in np.flatnonzero((st.target[:i] == target) & (st.choice[:i] >= 0)):
        r = int(st.choice[k])
        if kind == static_of[r]:
            kind = int(sim.plan.new_static[r])
            continue
        if kind < 0:
            continue
        where = tuple(sim.cells.spos[target]) + (0.0,) * (3 - d)
        dec = rt.retarget(int(code[spc0[k]]), r, int(code[kind]), where, step, _second_uniform(rt, seed, step, k, d))
        if dec.reaction >= 0:
            kind = species[dec.object_kind] if dec.object_kind >= 0 else -1
    return kind
