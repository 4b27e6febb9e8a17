"""The reaction network in the form the finite-volume reaction kernels read."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adrswarm.macro.fv.compiled import ReactionTables

__all__ = ["SplitNetwork", "split_network"]


@dataclass(frozen=True)
class SplitNetwork:
    """The reaction network split by where its reactions happen (species indices are global):
    ``mobile`` holds the reactions with a mobile reactant (they react on robot-cell pieces),
    ``fixed`` those of stationary species alone (they react on fixed cells)."""

    mobile: ReactionTables
    fixed: ReactionTables

    @property
    def n_reactions(self) -> int:
        return int(self.mobile.k.size)


def split_network(network, is_mob: np.ndarray) -> SplitNetwork:
    """Split a CompiledNetwork by ``is_mob`` (bool [n_s]: species on the robot grid)."""
    reactants = network.reactants.astype(np.int64)
    has_mob = np.array([any(is_mob[s] for s in row if s >= 0) for row in reactants], dtype=bool)
    mobile_only = np.array([all(is_mob[s] for s in row if s >= 0) for row in reactants], dtype=bool)
    ptr, ent_s, ent_v = [0], [], []
    for r in range(network.n_reactions):
        for s in np.flatnonzero(network.stoich[r]):
            ent_s.append(int(s))
            ent_v.append(float(network.stoich[r, s]))
        ptr.append(len(ent_s))
    local = np.zeros(len(is_mob), dtype=np.int64)
    local[is_mob] = np.arange(int(is_mob.sum()))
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
    )
    return SplitNetwork(
        mobile=ReactionTables(rx=np.flatnonzero(has_mob).astype(np.int64), **common),
        fixed=ReactionTables(rx=np.flatnonzero(~has_mob).astype(np.int64), **common),
    )
