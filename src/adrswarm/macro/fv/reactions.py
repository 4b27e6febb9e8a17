"""The reaction network in the form the finite-volume reaction kernels read."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adrswarm.macro.fv.compiled import ReactionTables, Where
from adrswarm.rates import rate_programs

__all__ = ["SplitNetwork", "split_network", "where"]


@dataclass(frozen=True)
class SplitNetwork:
    """The reaction network split by where its reactions happen (species indices are global):
    ``mobile`` holds the reactions with a mobile reactant or product (they react on the pieces
    of the robot grids), ``fixed`` those of stationary species alone (on fixed cells)."""

    mobile: ReactionTables
    fixed: ReactionTables
    mobile_rows: np.ndarray  # int64 [n_mobile]: robot-array row of each mobile species, in scenario order

    @property
    def n_reactions(self) -> int:
        return int(self.mobile.k.size)


def split_network(network, is_mob: np.ndarray, mobile_order=None) -> SplitNetwork:
    """Split a CompiledNetwork by ``is_mob`` (bool [n_s]: species on the robot grids);
    ``mobile_order`` lists the mobile species (global indices) in robot-array row order
    (default: the scenario's order)."""
    reactants = network.reactants.astype(np.int64)
    has_mob = np.array([any(is_mob[s] for s in row if s >= 0) for row in reactants], dtype=bool)
    # a reaction of stationary reactants that makes robots (a source) reacts on the pieces too
    makes_mob = np.array([bool(np.any(network.stoich[r][is_mob] > 0)) for r in range(network.n_reactions)], dtype=bool)
    source = makes_mob & ~has_mob
    has_mob = has_mob | source
    mobile_only = np.array([all(is_mob[s] for s in row if s >= 0) for row in reactants], dtype=bool)
    ptr, ent_s, ent_v = [0], [], []
    for r in range(network.n_reactions):
        for s in np.flatnonzero(network.stoich[r]):
            ent_s.append(int(s))
            ent_v.append(float(network.stoich[r, s]))
        ptr.append(len(ent_s))
    local = np.zeros(len(is_mob), dtype=np.int64)
    order = np.flatnonzero(is_mob) if mobile_order is None else np.asarray(mobile_order, dtype=np.int64)
    local[order] = np.arange(len(order))
    local[~is_mob] = np.arange(int((~is_mob).sum()))
    common = dict(
        k=network.k.astype(np.float64),
        reactants=reactants,
        ptr=np.array(ptr, dtype=np.int64),
        ent_s=np.array(ent_s, dtype=np.int64),
        ent_v=np.array(ent_v, dtype=np.float64),
        is_mob=is_mob.copy(),
        local=local,
        any_mobile_only=bool(np.any(mobile_only & has_mob)),
        rates=rate_programs(network),
    )

    def tables(rx: np.ndarray) -> ReactionTables:
        is_reactant = np.zeros(len(is_mob), dtype=bool)
        for r in rx:
            is_reactant[[q for q in reactants[r] if q >= 0]] = True
        return ReactionTables(
            rx=rx.astype(np.int64), is_reactant=is_reactant, any_source=bool(np.any(source[rx])), **common
        )

    return SplitNetwork(
        mobile=tables(np.flatnonzero(has_mob)),
        fixed=tables(np.flatnonzero(~has_mob)),
        mobile_rows=local[np.flatnonzero(is_mob)].copy(),
    )


def where(lower, h, dim: int, t0: float, centre=0.5) -> Where:
    """Where the reactions of a kernel call happen: the centre of cell j is ``lower + h (j +
    centre)`` on the first ``dim`` axes (``centre`` [3] or a number: the position inside the
    cell, 0.5 its middle; a piece of a co-moving overlap has its own) [length], from time t0."""
    origin, step = np.zeros(3), np.zeros(3)
    c = np.broadcast_to(np.asarray(centre, dtype=np.float64), (3,))
    for a in range(dim):
        origin[a] = lower[a] + h[a] * c[a]
        step[a] = h[a]
    return Where(origin, step, float(t0))
