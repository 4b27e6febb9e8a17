r"""Rate constants that depend on position and time, in the form numba kernels read.

A reaction's k may be an expression of ``x, y, z, t`` (:mod:`adrswarm.network`). Kernels keep
their constant fast path: :class:`RatePrograms` flags the variable reactions (``var``), and only
for those :func:`rate_at` runs the reaction's postfix program (:func:`adrswarm.interpreter.eval_program`)
at the point and time where the reaction happens; for the others it returns ``k[r]``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from adrswarm._jit import jit
from adrswarm.expression import padded_programs
from adrswarm.interpreter import eval_program

__all__ = ["RatePrograms", "rate_programs", "rate_at", "rate_of", "fill_rates", "mass_action"]


class RatePrograms(NamedTuple):
    """Per reaction (n_r): ``k`` float64 [n_r] the constant (or, for a variable rate, its largest
    value), ``var`` bool [n_r], postfix programs ``ops``/``args`` int64 [n_r, L] of which the
    first ``lengths[r]`` entries count, ``consts`` float64 [n_r, C]; ``any_var`` bool;
    ``stack`` is the scratch size a program needs (>= L)."""

    k: np.ndarray
    var: np.ndarray
    ops: np.ndarray
    args: np.ndarray
    consts: np.ndarray
    lengths: np.ndarray
    any_var: bool
    stack: int


def rate_programs(network) -> RatePrograms:
    """The kernel form of a CompiledNetwork's rate constants."""
    exprs = list(network.k_expr) or [None] * network.n_reactions
    ops, args, consts, lengths, n_ops = padded_programs(exprs)
    var = np.array([e is not None for e in exprs], dtype=np.bool_)
    return RatePrograms(
        k=network.k.astype(np.float64),
        var=var,
        ops=ops,
        args=args,
        consts=consts,
        lengths=lengths,
        any_var=bool(var.any()),
        stack=int(n_ops) + 1,
    )


@jit(inline=True)
def mass_action(k_r, x_a, x_b, b):
    """The mass-action rate ``k_r x_A x_B`` of a reaction (``k_r x_A`` when it has one reactant,
    ``b < 0``; x_b is then not read) [mass/(volume time)], the one form every compiled kernel
    uses (:meth:`adrswarm.network.CompiledNetwork.reaction_rates` is its array twin)."""
    rate = k_r * x_a
    if b >= 0:
        rate *= x_b
    return rate


@jit(inline=True)
def rate_of(r, k, var, ops, args, consts, lengths, q, t, stack):
    """:func:`rate_at` with the fields of :class:`RatePrograms` as arguments (for parallel loop
    bodies, which take arrays, not tuples)."""
    if not var[r]:
        return k[r]
    n = lengths[r]
    return eval_program(ops[r, :n], args[r, :n], consts[r], q, t, stack)


@jit(inline=True)
def rate_at(r, rates, q, t, stack):
    """k of reaction r at point q float64 [d] [length] and time t [time]; ``stack`` float64
    [>= rates.stack] is scratch."""
    return rate_of(r, rates.k, rates.var, rates.ops, rates.args, rates.consts, rates.lengths, q, t, stack)


@jit
def fill_rates(out, rates, q, t, stack):
    """out float64 [n_r] = k of every reaction at q [d] and t (constants copied)."""
    for r in range(out.shape[0]):
        out[r] = rate_at(r, rates, q, t, stack)
