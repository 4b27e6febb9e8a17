r"""Reaction networks: species, reactions parsed from text, compiled arrays, mass-action rates.

A task switch of a robot is written as a chemical reaction (docs/model.md section 1)::

    "B2 + U1 -> B3 + P1"      bimolecular: a B2 robot meeting a U1 flower
    "B1 + U1 -> B1 + U1 + W"  W appears on the right only: created where the reaction happens
    "A -> B"                  unimolecular: a spontaneous switch

The :class:`CompiledNetwork` holds the same network as integer and float arrays so that numba
kernels can use it without touching Python objects.

A rate constant is a number or a safe expression of ``x, y, z, t`` (:mod:`adrswarm.expression`),
e.g. ``"2.0 * (y < 20)"``: then ``k_expr`` holds the expression and ``k`` its largest value over
the domain and the run (the bound that step-size and probability checks read; the scenario
computes it), and the models evaluate ``k_expr`` where and when the reaction happens
(:meth:`CompiledNetwork.rate_constants`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from adrswarm.expression import Expression

__all__ = ["Reaction", "CompiledNetwork", "parse_equation", "compile_network", "NetworkError", "MAX_COEFFICIENT"]

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_TERM = re.compile(rf"^\s*(?:(\d+)\s*\*?\s*)?({_NAME})\s*$")

#: Largest stoichiometric coefficient of one term (``"3 W"``): at most two reactants are allowed,
#: and a product coefficient beyond this is a typo, not a task switch.
MAX_COEFFICIENT = 16


class NetworkError(ValueError):
    """A reaction equation that cannot be parsed or does not fit its network."""


def _parse_side(text: str, equation: str) -> tuple[str, ...]:
    text = text.strip()
    if text in ("", "0", "∅"):
        return ()
    names: list[str] = []
    for term in text.split("+"):
        match = _TERM.match(term)
        if match is None:
            raise NetworkError(
                f"cannot parse {term.strip()!r} in {equation!r}: expected a species name, "
                "optionally preceded by an integer coefficient (e.g. '2 A')"
            )
        digits = match.group(1) or "1"
        count = int(digits) if len(digits) <= 6 else MAX_COEFFICIENT + 1
        if not 1 <= count <= MAX_COEFFICIENT:
            raise NetworkError(
                f"coefficient of {match.group(2)!r} in {equation!r} must be between 1 and {MAX_COEFFICIENT}, "
                f"got {digits if len(digits) <= 20 else digits[:20] + '...'}"
            )
        names.extend([match.group(2)] * count)
    return tuple(names)


def parse_equation(equation: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Split ``"A + B -> C + D"`` into reactant and product name tuples.

    Coefficients expand into repeated names (``"2 A -> B"`` gives ``("A", "A")``). An empty side
    (or ``0``) means nothing. At most two reactants are allowed: robots switch spontaneously or on
    meeting one other element.
    """
    if equation.count("->") != 1:
        raise NetworkError(f"{equation!r} must contain exactly one '->'")
    left, right = equation.split("->")
    reactants = _parse_side(left, equation)
    products = _parse_side(right, equation)
    if not 1 <= len(reactants) <= 2:
        raise NetworkError(
            f"{equation!r} has {len(reactants)} reactants; only unimolecular (1) and "
            "bimolecular (2) reactions are supported"
        )
    return reactants, products


@dataclass(frozen=True)
class Reaction:
    """One reaction: reactant and product species names and a rate constant.

    k : float [1/time for unimolecular, volume/(mass time) for bimolecular]; with ``k_expr``
        (a rate that depends on position or time) the largest value of ``k_expr`` over the
        domain and the run, or NaN while it is unknown.
    """

    reactants: tuple[str, ...]
    products: tuple[str, ...]
    k: float
    k_expr: Expression | None = None

    @classmethod
    def parse(cls, equation: str, k: float | str, k_max: float = math.nan, tables=None) -> Reaction:
        """k: a number, or the text of an expression of x, y, z, t and the names of ``tables``
        (name -> :class:`~adrswarm.tables.Table`; raises ExpressionError); ``k_max`` is an
        expression's largest value (an expression that folds to a number is that number)."""
        reactants, products = parse_equation(equation)
        if isinstance(k, str):
            expr = Expression.parse(k, tables)
            if not expr.is_constant:
                return cls(reactants, products, float(k_max), expr)
            k = expr.constant
        return cls(reactants, products, float(k))

    @property
    def order(self) -> int:
        return len(self.reactants)

    @property
    def equation(self) -> str:
        return f"{' + '.join(self.reactants)} -> {' + '.join(self.products) or '0'}"


@dataclass(frozen=True)
class CompiledNetwork:
    r"""A reaction network as arrays (n_s species, n_r reactions).

    Attributes
    ----------
    species : tuple of str, [n_s]
    mobile : bool array [n_s]; False for stationary species (v = 0, D = 0)
    k : float64 [n_r], rate constants
    reactants : int64 [n_r, 2], species indices, -1 where a unimolecular reaction has none
    products : int64 [n_r, max_products], species indices, -1 padding
    stoich : float64 [n_r, n_s], net change of each species per reaction event
    order : int64 [n_r], 1 or 2
    k_expr : tuple [n_r] of Expression or None: the rates that depend on position or time
        (``k`` holds their largest values)
    """

    species: tuple[str, ...]
    mobile: np.ndarray
    k: np.ndarray
    reactants: np.ndarray
    products: np.ndarray
    stoich: np.ndarray
    order: np.ndarray
    k_expr: tuple = ()

    @property
    def n_species(self) -> int:
        return len(self.species)

    @property
    def n_reactions(self) -> int:
        return len(self.k)

    def index(self, name: str) -> int:
        return self.species.index(name)

    @property
    def variable(self) -> np.ndarray:
        """bool [n_r]: the reactions whose k depends on position or time."""
        return np.array([e is not None for e in self.k_expr] or [False] * self.n_reactions, dtype=bool)

    def rate_constants(self, t: float = 0.0, points: np.ndarray | None = None) -> np.ndarray:
        """k of every reaction at time ``t`` [time]: float64 [n_r], or [n_r, n] at ``points``
        [n, d] [length]. Without points, a rate that reads x, y or z is evaluated at the origin."""
        if points is None:
            out = self.k.astype(np.float64).copy()
            for r, e in enumerate(self.k_expr):
                if e is not None:
                    out[r] = e(np.zeros((1, 1)), t)[0]
            return out
        points = np.atleast_2d(points)
        out = np.repeat(self.k.astype(np.float64)[:, None], len(points), axis=1)
        for r, e in enumerate(self.k_expr):
            if e is not None:
                out[r] = e(points, t)
        return out

    def reaction_rates(self, x: np.ndarray, k: np.ndarray | None = None) -> np.ndarray:
        r"""Mass-action rate of every reaction, ``k_r x_A (x_B)``.

        x : concentrations, shape [n_s, ...] [mass/volume]; returns shape [n_r, ...].
        k : rate constants [n_r] or [n_r, ...] broadcasting against x's trailing shape (default
            ``self.k``: only right when no rate depends on position or time).
        """
        x = np.asarray(x, dtype=np.float64)
        k = self.k if k is None else k
        out = np.empty((self.n_reactions,) + x.shape[1:])
        for r in range(self.n_reactions):
            a, b = self.reactants[r]
            out[r] = k[r] * x[a]
            if b >= 0:
                out[r] *= x[b]
        return out

    def rates(self, x: np.ndarray, k: np.ndarray | None = None) -> np.ndarray:
        r"""Net mass-action source ``R_s(K, x)`` of eq. (7) for every species.

        x : concentrations, shape [n_s, ...] (any trailing shape); returns the same shape.
        k : as :meth:`reaction_rates`.
        """
        x = np.asarray(x, dtype=np.float64)
        if x.shape[0] != self.n_species:
            raise ValueError(f"x must have {self.n_species} species on axis 0, got {x.shape[0]}")
        w = self.reaction_rates(x, k)
        return np.tensordot(self.stoich.T, w, axes=(1, 0))


def compile_network(
    species: list[str] | tuple[str, ...],
    mobile: list[bool] | tuple[bool, ...],
    reactions: list[Reaction] | tuple[Reaction, ...],
) -> CompiledNetwork:
    """Compile named species and reactions to arrays; every name must be a known species."""
    species = tuple(species)
    if len(set(species)) != len(species):
        raise NetworkError("species names must be unique")
    index = {name: i for i, name in enumerate(species)}
    n_r = len(reactions)
    max_p = max([len(r.products) for r in reactions] + [1])
    reactants = np.full((n_r, 2), -1, dtype=np.int64)
    products = np.full((n_r, max_p), -1, dtype=np.int64)
    stoich = np.zeros((n_r, len(species)))
    for r, reaction in enumerate(reactions):
        for name in reaction.reactants + reaction.products:
            if name not in index:
                raise NetworkError(f"{reaction.equation!r} names unknown species {name!r}")
        for j, name in enumerate(reaction.reactants):
            reactants[r, j] = index[name]
            stoich[r, index[name]] -= 1
        for j, name in enumerate(reaction.products):
            products[r, j] = index[name]
            stoich[r, index[name]] += 1
    # Put a mobile reactant first in bimolecular reactions: kernels treat slot 0 as the mover.
    mobile_arr = np.asarray(mobile, dtype=bool)
    for r in range(n_r):
        a, b = reactants[r]
        if b >= 0 and not mobile_arr[a] and mobile_arr[b]:
            reactants[r] = (b, a)
    return CompiledNetwork(
        species=species,
        mobile=mobile_arr,
        k=np.array([r.k for r in reactions], dtype=np.float64),
        reactants=reactants,
        products=products,
        stoich=stoich,
        order=np.array([r.order for r in reactions], dtype=np.int64),
        k_expr=tuple(r.k_expr for r in reactions),
    )
