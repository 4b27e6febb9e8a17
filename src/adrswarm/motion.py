r"""Velocity fields and diffusion: the motion a species follows (docs/model.md 2.1, eq. (1)).

A field is given per axis as numbers or safe expressions of ``x, y, z, t``
(see :mod:`adrswarm.expression`). :class:`VelocityField` evaluates it and its divergence on
arrays, probes where it is not finite, and exposes compiled forms for numba kernels: postfix
programs evaluated point by point (:meth:`VelocityField.compile`) and, for kernels that move
many elements, one register program for several fields evaluated block by block
(:func:`block_program`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adrswarm.expression import N_AXES, VARIABLES, BlockProgram, Expression, padded_programs

__all__ = ["VelocityField", "CompiledField", "block_program"]


@dataclass(frozen=True)
class CompiledField:
    """A velocity field as arrays for kernels.

    uniform : bool; True when every component is a constant (then only ``vector`` matters).
    vector : float64 [d], the constant velocity when uniform [length/time].
    ops, args : int64 [d, n_ops] postfix programs per component (padded with OP_CONST 0 at the
        end; ``lengths`` [d] gives each program's length); consts : float64 [d, n_consts].
    """

    uniform: bool
    vector: np.ndarray
    ops: np.ndarray
    args: np.ndarray
    consts: np.ndarray
    lengths: np.ndarray


@dataclass(frozen=True)
class VelocityField:
    """Velocity ``v(q, t)`` with one expression per axis."""

    components: tuple[Expression, ...]

    @classmethod
    def from_spec(cls, spec, tables=None) -> VelocityField:
        """One component per axis: numbers or expression texts, which may read ``tables``
        (name -> :class:`~adrswarm.tables.Table`)."""
        return cls(tuple(Expression.parse(c, tables) for c in spec))

    @property
    def dim(self) -> int:
        return len(self.components)

    @property
    def is_uniform(self) -> bool:
        return all(c.is_constant for c in self.components)

    @property
    def is_uniform_in_space(self) -> bool:
        """True when no component reads x, y or z (it may still change in time)."""
        return all(not (c.variables() - {"t"}) for c in self.components)

    @property
    def is_time_dependent(self) -> bool:
        return any("t" in c.variables() for c in self.components)

    def tables(self) -> dict:
        """The tables (:class:`~adrswarm.tables.Table`) the components read, by name."""
        return {name: t for c in self.components for name, t in c.tables().items()}

    @property
    def vector(self) -> np.ndarray:
        """The constant velocity [d] of a uniform field."""
        return np.array([c.constant for c in self.components])

    def __call__(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """Velocity at points [n, d], shape [n, d] [length/time]. A field that reads tables is
        evaluated by the kernels' own block code (:func:`adrswarm.interpreter.eval_block`), in
        compiled loops over the points, rather than table by table in numpy."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if self.tables():
            return self._block_values(points, float(t))
        return np.stack([c(points, t) for c in self.components], axis=1)

    def _block_values(self, points: np.ndarray, t: float, block: int = 4096) -> np.ndarray:
        from adrswarm.interpreter import eval_block  # numba only once a table is read on arrays

        program = self.__dict__.get("_all_components")
        if program is None:
            program = BlockProgram.build(list(self.components))
            object.__setattr__(self, "_all_components", program)  # a cache of a frozen field
        n, d = points.shape
        out = np.empty((n, self.dim))
        regs = np.zeros((program.n_rows, max(1, min(n, block))))
        for start in range(0, n, block):
            m = min(block, n - start)
            regs[:d, :m] = points[start : start + m, :N_AXES].T
            eval_block(program.code, 0, len(program.code), program.consts, t, regs, m)
            out[start : start + m] = regs[N_AXES : N_AXES + self.dim, :m].T
        return out

    def divergence_expression(self) -> Expression:
        return Expression.sum([c.derivative(VARIABLES[a]) for a, c in enumerate(self.components)])

    def divergence(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """div v at points [n, d], shape [n] [1/time]."""
        return self.divergence_expression()(points, t)

    @property
    def is_divergence_free(self) -> bool:
        div = self.divergence_expression()
        return div.is_constant and div.constant == 0.0

    def compile(self) -> CompiledField:
        ops, args, consts, lengths, _ = padded_programs(self.components)
        vector = np.array([c.constant if c.is_constant else np.nan for c in self.components])
        return CompiledField(self.is_uniform, vector, ops, args, consts, lengths)


def block_program(fields: Sequence[VelocityField]) -> BlockProgram:
    """One :class:`~adrswarm.expression.BlockProgram` for several fields: field m's component
    a is expression ``N_AXES * m + a``; uniform fields and absent axes have no code (kernels
    use their constant velocity instead)."""
    expressions: list[Expression | None] = []
    for field in fields:
        comps = [None if field.is_uniform else c for c in field.components]
        expressions += comps + [None] * (N_AXES - len(comps))
    return BlockProgram.build(expressions)
