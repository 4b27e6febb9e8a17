"""Replays a micro run in policy mode through an exported robot runtime, step by step.

The micro model's :class:`~adrswarm.micro.run.Simulation` is advanced one step at a time; before
each step the state is copied, so every input a tracked robot's policy used can be rebuilt
exactly: its task and position at the start of the step, its first uniform (the counter-based
stream), its move (the runtime's motion command and the stream's normals, folded by the micro
model's boundary rule), and the stationary elements within r_e of where it arrived, in the
micro model's own candidate order (its cell list). With robot-robot reactions also the robots
it heard: the robots of partner tasks within r_e, in the order of the micro model's pair phase
(its robot cell list), with their tasks at the start of the step. The runtime decides from these
alone; the replay checks the decision against what the micro model did (``choice``, ``target``,
its claim ``pair_choice``/``partner``, the new species), robot-step by robot-step, settles the
step's claims by the runtime's ``resolve`` and conflicts by its ``retarget``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from adrswarm._jit import jit
from adrswarm.micro import compiled as K
from adrswarm.micro.run import Simulation
from adrswarm.micro.tracks import chosen_robots
from adrswarm.policy import apply_policy, from_scenario
from adrswarm.robot.runtime import fired_claims
from adrswarm.scenario import Scenario


def policy_scenario(
    scenario: Scenario, n_robots: int | None = None, t_end: float | None = None, r_e: float | None = None
):
    """The example's policy (sensing radius ``r_e``, None: the scenario's) and the scenario that
    flies it in policy mode; fewer robots and a shorter flight keep a replay quick (the per-robot
    probabilities are the policy's whatever the population: apply_policy rescales k by the
    element mass)."""
    policy = from_scenario(scenario, r_e=r_e)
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
    python: int = 0  # robot-steps also decided by the Python runtime
    heard: int = 0  # robot-steps that heard at least one robot of a partner task
    claims: int = 0  # of which the robot claimed a partner
    failed: int = 0  # claims of tracked robots that did not fire (a robot had reacted before)
    taken: int = 0  # tracked robots taken as a partner (their task changed by another robot)
    swarm_claims: int = 0  # claims of every robot, each step's checked against the micro model's rule
    cluster: int = 0  # the most claims connected through shared robots in one step
    conflicts: int = 0  # retargets (another robot changed the object first)
    flowers: int = 0  # objects chosen by tracked robots, their species after the step rebuilt
    left: int = 0  # robots that left through an open side
    mismatches: list = field(default_factory=list)


def largest_cluster(claims) -> int:
    """The most claims ``(actor, partner, reaction)`` connected through shared robots."""
    root: dict[int, int] = {}

    def find(a):
        while root.setdefault(a, a) != a:
            a = root[a]
        return a

    for a, b, _ in claims:
        root[find(a)] = find(b)
    sizes: dict[int, int] = {}
    for a, _, _ in claims:
        sizes[find(a)] = sizes.get(find(a), 0) + 1
    return max(sizes.values(), default=0)


def _codes(scenario: Scenario, kinds) -> np.ndarray:
    """Kind code of each scenario species (-2: a species the policy never names)."""
    return np.array([kinds.index(n) if n in kinds else -2 for n in scenario.species_names], dtype=np.int64)


@jit(inline=True)
def _within(pos, j, x, i, r_e):
    """Is element j (of pos [n, d]) within r_e of x[i]? The micro model's squared distance."""
    diff = pos[j, 0] - x[i, 0]
    dist2 = diff * diff
    for a in range(1, pos.shape[1]):
        diff = pos[j, a] - x[i, a]
        dist2 += diff * diff
    return dist2 < r_e * r_e


@jit(inline=True)
def _array(out):
    ids = np.empty(len(out), dtype=np.int64)
    for i in range(len(out)):
        ids[i] = out[i]
    return ids


@jit
def _sense(x, r_e, sspc, spos, lower, cell_size, shape, nb_start, nb_list):
    """Stationary elements within r_e of each x [k, 3], in the micro model's candidate order (its
    cell list, non-periodic): ``(start int64 [k + 1], ids int64)``."""
    k, d = x.shape[0], spos.shape[1]
    start = np.zeros(k + 1, dtype=np.int64)
    out = []
    inv = 1.0 / cell_size
    for i in range(k):
        if r_e[i] > 0.0:
            flat, stride = 0, 1
            for a in range(d):
                c = min(max(int(math.floor((x[i, a] - lower[a]) * inv)), 0), shape[a] - 1)
                flat += c * stride
                stride *= shape[a]
            for p in range(nb_start[flat], nb_start[flat + 1]):
                j = nb_list[p]
                if sspc[j] >= 0 and _within(spos, j, x, i, r_e[i]):
                    out.append(np.int64(j))
        start[i + 1] = len(out)
    return start, _array(out)


@jit
def _hear(x, r_e, me, pos, starts, order, lower, inv_size, shape):
    """Robots within r_e of each x [k, 3] (robot me[k] itself excluded) in the micro model's pair
    phase order (pair_search: its robot cell list, non-periodic): ``(start int64 [k + 1], ids)``."""
    k, d = x.shape[0], pos.shape[1]
    start = np.zeros(k + 1, dtype=np.int64)
    out = []
    for i in range(k):
        if r_e[i] > 0.0:
            c0 = K.axis_cell(x[i, 0], lower[0], inv_size, shape[0])
            c1 = K.axis_cell(x[i, 1], lower[1], inv_size, shape[1]) if d > 1 else 0
            c2 = K.axis_cell(x[i, 2], lower[2], inv_size, shape[2]) if d > 2 else 0
            for m in range(3**d):
                c = K.neighbour_cell(m, d, c0, c1, c2, shape)
                if c < 0:
                    continue
                for p in range(starts[c], starts[c + 1]):
                    j = order[p]
                    if j != me[i] and _within(pos, j, x, i, r_e[i]):
                        out.append(np.int64(j))
        start[i + 1] = len(out)
    return start, _array(out)


@jit
def _fold_all(x, d, lower, upper, kind_lo, kind_hi):
    """The micro model's walls on each x [k, 3] (in place); returns inside bool [k]."""
    inside = np.empty(x.shape[0], dtype=np.bool_)
    for i in range(x.shape[0]):
        x[i, 0], x[i, 1], x[i, 2], inside[i] = K.fold_point(
            d, x[i, 0], x[i, 1], x[i, 2], lower, upper, kind_lo, kind_hi
        )
    return inside


def _second_uniform(rt, seed, step, i, d):
    """The uniform a robot draws after its u and its d normals (the conflict rule's)."""
    st = rt.stream(seed, step, i)
    _, st = rt.uniform(st)
    for _ in range(d):
        _, st = rt.normal(st)
    return rt.uniform(st)[0]


def _kind_when_acting(sim, rt, code, spc0, sspc0, seed, step, i, target, d):
    """The species of element ``target`` when robot i acts: the robots of lower index that chose
    it this step act first, each by the conflict rule, replayed with the runtime."""
    st, plan = sim.state, sim.plan
    kind = int(sspc0[target])
    species = {int(c): s for s, c in enumerate(code) if c >= 0}
    where = tuple(sim.cells.spos[target]) + (0.0,) * (3 - d)
    for k in np.flatnonzero((st.target[:i] == target) & (st.choice[:i] >= 0)):
        r = int(st.choice[k])
        if kind == plan.outcome.static_of[r]:
            kind = int(plan.outcome.new_static[r])
        elif kind >= 0:
            dec = rt.retarget(
                int(code[spc0[k]]), r, int(code[kind]), where, step, _second_uniform(rt, seed, step, k, d)
            )
            if dec.reaction >= 0:
                kind = species[dec.object_kind] if dec.object_kind >= 0 else -1
    return kind, where


def replay(scenario: Scenario, native, python, seed: int, n_track: int, every: int = 20) -> Tally:
    """Run ``scenario`` (policy mode) and check every decision of ``n_track`` tracked robots with
    the compiled export ``native`` (a harness-linked NativeRuntime), and the Python runtime
    ``python`` against it on every robot-step that sensed something or reacted and on every
    ``every``-th of the others."""
    sim = Simulation(scenario, scenario.options.micro, seed)
    assert not sim.plan.any_periodic
    st, d, cells = sim.state, scenario.dim, sim.cells
    code = _codes(scenario, list(native.kinds))
    r_e = np.array([t.r_e for t in native.program.tasks])
    r_pair = np.array([t.r_e if t.pairs else 0.0 for t in native.program.tasks])
    pc = sim.pairs[1] if sim.pairs is not None else None  # the pair phase's scratch, kept after a step
    robots = chosen_robots(len(st.pos), n_track, seed)
    keys = ("task", "robot", "step", "x_start", "x", "status", "choice", "target", "after", "pair", "partner")
    rec = {k: [] for k in keys}
    sensed_kinds, sensed_ids, sensed_counts, conflicts, base = [], [], [], [], 0
    heard_kinds, heard_ids, heard_counts, claims, rule_bad = [], [], [], {}, []
    flowers, flower_bad, swarm_claims, cluster = 0, [], 0, 0
    for step in range(scenario.time.n_steps):
        pos0, spc0, status0, sspc0 = st.pos.copy(), st.spc.copy(), st.status.copy(), st.sspc.copy()
        sim.advance(1)
        if pc is not None:
            # every claim of the step; the robots of the claims that fire by the pair rule in
            # increasing actor id are exactly those the micro model marked busy
            actors = np.flatnonzero((pc.pair_choice >= 0) & (status0 == K.ACTIVE))
            claims[step] = [(int(i), int(pc.partner[i]), int(pc.pair_choice[i])) for i in actors]
            fired = fired_claims(claims[step])
            busy = sorted({r for c, f in zip(claims[step], fired) if f for r in c[:2]})
            swarm_claims += len(actors)
            cluster = max(cluster, largest_cluster(claims[step]))
            if busy != np.flatnonzero(pc.busy).tolist():
                rule_bad.append(("pair rule", step))
        live = robots[status0[robots] == K.ACTIVE]
        if not len(live):
            continue
        task = code[spc0[live]]
        x = np.zeros((len(live), 3))
        x[:, :d] = st.pos[live]
        left = st.status[live] == K.LEFT
        start, ids = _sense(
            x,
            np.where(left, 0.0, r_e[task]),
            sspc0,
            cells.spos,
            cells.lower,
            cells.cell_size,
            cells.shape,
            cells.nb_start,
            cells.nb_list,
        )
        hs, hids = np.zeros(len(live) + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if pc is not None:
            hs, hids = _hear(
                x,
                np.where(left, 0.0, r_pair[task]),
                live,
                st.pos,
                pc.starts,
                pc.order,
                pc.lower,
                pc.inv_size,
                pc.shape,
            )
        # another robot may have changed it first (a robot taken as a partner dropped its choice)
        for j in np.flatnonzero((st.target[live] >= 0) & (st.choice[live] >= 0)):
            i = int(live[j])
            now, where = _kind_when_acting(sim, native, code, spc0, sspc0, seed, step, i, int(st.target[i]), d)
            if now != sspc0[st.target[i]]:
                conflicts.append(
                    (
                        base + int(j),
                        int(code[now]) if now >= 0 else -1,
                        where,
                        _second_uniform(native, seed, step, i, d),
                    )
                )
        for target in np.unique(st.target[live][st.target[live] >= 0]):
            # every robot that chose it, resolved in robot order by the runtime's conflict rule,
            # leaves it in the species the micro model left it in
            after, _ = _kind_when_acting(sim, native, code, spc0, sspc0, seed, step, len(st.pos), int(target), d)
            flowers += 1
            if after != st.sspc[target]:
                flower_bad.append(("object", step, int(target), int(after), int(st.sspc[target])))
        x_start = np.zeros((len(live), 3))
        x_start[:, :d] = pos0[live]
        for key, value in (
            ("task", task),
            ("robot", live),
            ("step", np.full(len(live), step)),
            ("x_start", x_start),
            ("x", x),
            ("status", st.status[live]),
            ("choice", st.choice[live]),
            ("target", st.target[live]),
            ("after", np.where(st.status[live] == K.ACTIVE, code[st.spc[live]], -1)),
            ("pair", pc.pair_choice[live] if pc is not None else np.full(len(live), -1)),
            (
                "partner",
                np.where(pc.pair_choice[live] >= 0, pc.partner[live], -1) if pc is not None else np.full(len(live), -1),
            ),
        ):
            rec[key].append(value)
        sensed_ids.append(ids)
        sensed_kinds.append(code[sspc0[ids]])
        sensed_counts.append(np.diff(start))
        heard_ids.append(hids)
        heard_kinds.append(code[spc0[hids]])
        heard_counts.append(np.diff(hs))
        base += len(live)
    start = np.concatenate([[0], np.cumsum(np.concatenate(sensed_counts))]).astype(np.int64)
    heard = (
        np.concatenate([[0], np.cumsum(np.concatenate(heard_counts))]).astype(np.int64),
        np.concatenate(heard_ids),
        np.concatenate(heard_kinds),
        claims,
    )
    tally = _check(
        native,
        python,
        sim,
        seed,
        d,
        {k: np.concatenate(v) for k, v in rec.items()},
        np.concatenate(sensed_ids),
        np.concatenate(sensed_kinds),
        start,
        conflicts,
        every,
        heard,
    )
    tally.flowers = flowers
    tally.swarm_claims = swarm_claims
    tally.cluster = cluster
    tally.mismatches += flower_bad[:5] + rule_bad[:5]
    return tally


def _c(a, dtype):
    return np.ascontiguousarray(a, dtype=dtype)


def _check(native, python, sim, seed, d, rec, ids, kinds, start, conflicts, every, heard) -> Tally:
    """Compare the recorded micro run with the export's decisions on the same inputs; ``heard``:
    (start, robot ids, their tasks) of the robots each robot-step heard, and the claims by step."""
    n = len(rec["task"])
    tally = Tally(decisions=n)
    task = _c(rec["task"], np.int32)
    x_start, x_micro = _c(rec["x_start"], np.float64), _c(rec["x"], np.float64)
    step, robot = _c(rec["step"], np.int64), _c(rec["robot"], np.int64)
    # 1. the move: the export's command and the stream's normals, through the micro model's walls
    x, u, v = np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3))
    native.lib.adrs_batch_move(
        n,
        seed,
        d,
        task.ctypes.data,
        robot.ctypes.data,
        step.ctypes.data,
        x_start.ctypes.data,
        x.ctypes.data,
        u.ctypes.data,
        v.ctypes.data,
    )
    box = sim.plan.box
    inside = _fold_all(x, d, box.lower, box.upper, box.kind_lo, box.kind_hi)
    left = rec["status"] == K.LEFT
    tally.left = int(left.sum())
    bad = np.flatnonzero((inside == left) | (inside & np.any(x != x_micro, axis=1)))
    tally.mismatches += [("move", int(step[i]), int(robot[i])) for i in bad[:5]]
    # 2. the decisions, from the micro model's position (robots that left decide nothing)
    out = np.zeros((n, 7), dtype=np.int32)
    kinds_c, start_c = _c(kinds, np.int32), _c(start, np.int64)
    heard_start, heard_ids, heard_kinds, claims = heard
    heard_start, heard_c = _c(heard_start, np.int64), _c(np.append(heard_kinds, 0), np.int32)
    native.lib.adrs_batch_step(
        n,
        task.ctypes.data,
        x_start.ctypes.data,
        x_micro.ctypes.data,
        step.ctypes.data,
        start_c.ctypes.data,
        kinds_c.ctypes.data,
        heard_start.ctypes.data,
        heard_c.ctypes.data,
        u.ctypes.data,
        out.ctypes.data,
    )
    acted = out[:, 2] >= 0
    target = np.full(n, -1, dtype=np.int64)
    target[acted] = ids[start[:-1][acted] + out[acted, 2]]
    claimed = out[:, 5] >= 0
    mate = np.full(n, -1, dtype=np.int64)
    mate[claimed] = heard_ids[heard_start[:-1][claimed] + out[claimed, 5]]
    # the claim: its reaction and partner robot, as the micro model's pair phase chose them
    pair = np.where(claimed, out[:, 1], -1)
    bad = np.flatnonzero(~left & ((pair != rec["pair"]) | (mate != rec["partner"])))
    tally.mismatches += [
        (
            "claim",
            int(step[i]),
            int(robot[i]),
            (int(pair[i]), int(mate[i])),
            (int(rec["pair"][i]), int(rec["partner"][i])),
        )
        for i in bad[:5]
    ]
    # the step's claims settled by resolve: a robot taken as a partner drops its own choice
    new_task = np.where(left, rec["after"], out[:, 0])
    settled = {}
    pair_reactions = {c.reaction for t in native.program.tasks for c in t.pairs}
    for i in np.flatnonzero(~left):
        s = int(step[i])
        named = [c for c in claims.get(s, ()) if int(robot[i]) in c[:2]]
        if not named:
            continue
        args = (int(task[i]), x_start[i], x_micro[i], s, kinds[start[i] : start[i + 1]].tolist(), float(u[i]))
        listened = heard_kinds[heard_start[i] : heard_start[i + 1]].tolist()
        dec = python.step(*args, heard=listened)
        got = native.resolve(int(robot[i]), int(task[i]), x_micro[i], s, native.step(*args, heard=listened), claims[s])
        if got != python.resolve(int(robot[i]), int(task[i]), x_micro[i], s, dec, claims[s]):
            tally.mismatches.append(("resolve differs", s, int(robot[i])))
        settled[int(i)] = got
        if got.reaction in pair_reactions and got.partner < 0:
            tally.taken += 1
        tally.failed += int(dec.partner >= 0 and got.partner < 0)
    taken = np.array([i for i, g in settled.items() if g.reaction in pair_reactions and g.partner < 0], dtype=np.int64)
    chosen = np.where(left | claimed, -1, out[:, 1])
    chosen[taken] = -1
    target = np.where(left, -1, target)
    bad = np.flatnonzero((chosen != rec["choice"]) | (target != rec["target"]))
    tally.mismatches += [
        (
            "choice",
            int(step[i]),
            int(robot[i]),
            (int(chosen[i]), int(target[i])),
            (int(rec["choice"][i]), int(rec["target"][i])),
        )
        for i in bad[:5]
    ]
    for i, kind_now, where, u2 in conflicts:  # the conflict rule, by the export's retarget
        dec = native.retarget(int(task[i]), int(out[i, 1]), kind_now, where, int(step[i]), u2)
        if dec != python.retarget(int(task[i]), int(out[i, 1]), kind_now, where, int(step[i]), u2):
            tally.mismatches.append(("retarget differs", int(step[i]), int(robot[i])))
        new_task[i] = dec.task
    tally.conflicts = len(conflicts)
    for i, got in settled.items():
        if got.reaction in pair_reactions or claimed[i]:  # taken, or its own claim: the settled task
            new_task[i] = got.task
    bad = np.flatnonzero(new_task != rec["after"])
    tally.mismatches += [("task", int(step[i]), int(robot[i]), int(new_task[i]), int(rec["after"][i])) for i in bad[:5]]
    tally.reactions = int((chosen >= 0).sum())
    tally.encounters = int((target >= 0).sum())
    tally.sensed = int((np.diff(start) > 0).sum())
    tally.heard = int((np.diff(heard_start) > 0).sum())
    tally.claims = int(claimed.sum())
    # 3. the Python runtime, call for call
    pick = np.flatnonzero(
        (np.diff(start) > 0) | (np.diff(heard_start) > 0) | (out[:, 1] >= 0) | (np.arange(n) % every == 0)
    )
    for i in pick:
        s = int(step[i])
        cmd = python.command(int(task[i]), x_start[i], s)
        listened = heard_kinds[heard_start[i] : heard_start[i + 1]].tolist()
        sensed = kinds[start[i] : start[i + 1]].tolist()
        dec = python.step(int(task[i]), x_start[i], x_micro[i], s, sensed, float(u[i]), heard=listened)
        same = cmd.velocity == tuple(v[i]) and (
            dec.task,
            dec.reaction,
            dec.object,
            dec.object_kind,
            dec.status,
            dec.partner,
            dec.partner_task,
        ) == tuple(int(c) for c in out[i])
        same = same and dec.command == native.command(dec.task, x_micro[i], s + 1)
        if not same:
            tally.mismatches.append(("python runtime", s, int(robot[i])))
            if len(tally.mismatches) > 20:
                break
    tally.python = len(pick)
    return tally
