"""The message round of robot-robot reactions: the C's adrs_step claims as the Python runtime
does, and adrs_resolve settles any set of claims as the Python runtime and a plain sequential
reading of the micro model's pair rule (resolve_pairs) do, whatever order the claims come in."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adrswarm.policy import from_scenario
from adrswarm.robot import Runtime, program_of
from adrswarm.robot.native import compile_policy
from adrswarm.robot.runtime import BAD_CLAIMS, Decision
from adrswarm.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def runtimes(tmp_path_factory):
    program = program_of(from_scenario(load_scenario(EXAMPLES / "recruitment.toml"), r_e=0.05))
    return program, compile_policy(program, tmp_path_factory.mktemp("pairs")), Runtime(program)


def micro_rule(claims):
    """resolve_pairs of adrswarm.micro.compiled, read literally: actors in increasing index, busy flags."""
    busy, fired = set(), {}
    for actor, partner, _ in sorted(claims):
        fired[actor] = actor not in busy and partner not in busy
        if fired[actor]:
            busy |= {actor, partner}
    return fired


def test_claims_settle_as_the_micro_models_pair_rule_in_any_order(runtimes):
    program, native, python = runtimes
    S, R, C = (program.kind(n) for n in ("S", "R", "C"))
    (pair,) = program.tasks[C].pairs
    assert (pair.partner, pair.new_task, pair.new_partner) == (S, C, R)
    rng = np.random.default_rng(3)
    x = (5.0, 5.0, 0.0)
    seen = {"taken": 0, "failed": 0, "fired": 0}
    for _ in range(400):
        # a cluster of carriers claiming searchers among 6 robots: chains, two claims on one
        # searcher, a carrier both claiming and claimed is impossible (a claimed robot is S)
        ids = rng.permutation(40)[:6]
        carriers, searchers = ids[:3], ids[3:]
        claims = [(int(a), int(rng.choice(searchers)), pair.reaction) for a in carriers if rng.uniform() < 0.8]
        fired = micro_rule(claims)
        for order in (claims, claims[::-1]):
            for me in ids:
                me = int(me)
                mine = [c for c in claims if c[0] == me]
                task = C if me in carriers else S
                if mine:
                    own = Decision(C, pair.reaction, -1, -1, python.command(C, x, 8), 0, 2, R)
                else:
                    own = python.step(task, x, x, 7, [], 0.5)
                got = native.resolve(me, task, x, 7, own, order)
                assert got == python.resolve(me, task, x, 7, own, order)
                taken = any(fired[a] for a, p, _ in claims if p == me)
                if taken:
                    assert (got.task, got.reaction, got.object, got.partner) == (R, pair.reaction, -1, -1)
                elif mine:
                    assert got.task == C and (got.reaction >= 0) == fired[me] and (got.partner >= 0) == fired[me]
                else:
                    assert got == Decision(**{**own.__dict__, "status": 0})
                seen["taken"] += taken
                seen["fired"] += bool(mine) and fired[me]
                seen["failed"] += bool(mine) and not fired[me]
    assert min(seen.values()) > 50  # every outcome met many times
    # the own claim missing from the claims, or a claim naming a robot whose task it does not take
    own = Decision(C, pair.reaction, -1, -1, python.command(C, x, 8), 0, 0, R)
    for rt in (native, python):
        assert rt.resolve(1, C, x, 7, own, [(2, 1, pair.reaction)]).status == BAD_CLAIMS


def test_a_carrier_claims_the_searcher_the_top_of_its_interval_picks(runtimes):
    program, native, python = runtimes
    S, R, C = (program.kind(n) for n in ("S", "R", "C"))
    p = program.tasks[C].pairs[0].probability
    x = (5.0, 5.0, 0.0)
    heard = [R, S, C, S]  # only searchers can be claimed: the second and the fourth robot
    for u, partner in ((1.0 - 0.5 * p, 1), (1.0 - 1.5 * p, 3), (1.0 - 2.5 * p, -1), (0.5, -1)):
        d = native.step(C, x, x, 3, [], u, heard=heard)
        assert d == python.step(C, x, x, 3, [], u, heard=heard)
        assert d.partner == partner and (d.partner_task == R) == (partner >= 0)
        assert d.reaction == (program.tasks[C].pairs[0].reaction if partner >= 0 else -1)
    # a searcher claims no one; it only is claimed
    assert native.step(S, x, x, 3, [], 1.0 - 1e-12, heard=[S, C]).partner == -1


def test_a_step_whose_whole_total_exceeds_1_is_overfull(runtimes):
    # as the micro model's pair phase: the switches' and objects' total plus the pairs' against 1
    program, native, python = runtimes
    S, C = program.kind("S"), program.kind("C")
    p, switch = program.tasks[C].pairs[0].probability, program.tasks[C].switches[0].probability
    n = int(1.0 / p)  # searchers heard: the pairs alone stay below 1, with the switch above it
    assert n * p < 1.0 < n * p + switch
    x = (5.0, 5.0, 0.0)
    for heard, status in (([S] * n, 1), ([S] * (n - 10), 0)):
        for u in (0.001, 0.5, 0.999):
            d = native.step(C, x, x, 3, [], u, heard=heard)
            assert d == python.step(C, x, x, 3, [], u, heard=heard) and d.status == status
