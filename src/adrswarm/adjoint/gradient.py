r"""Value and gradient of a macro-model objective with respect to every control.

    g = Gradient(scenario, controls, "ratio@6.2", fv={"refine": 2})
    value, grad = g.value_and_grad(p)          # grad [controls.size], d value / d p

The objective is a built-in of :mod:`adrswarm.design.objectives` (``eta_poll``, ``eta_waste``,
``ratio``, ``pollinated``, ``robots_lost``, ``mass[A+B]``, each optionally ``@T``; given as text
or as the :class:`~adrswarm.design.objectives.Objective`) or a :class:`GradientObjective`: a
user function of the run's :class:`Trajectory` written with ``jax.numpy`` (masses and, when it
asks for them, the concentrations at the output times). Each is evaluated on the differentiable
flux scheme (:class:`~adrswarm.adjoint.flux.FluxModel`) and differentiated through every step
(docs/optimal-control.md 2): by default by the discrete adjoint written by hand in numba
(:mod:`adrswarm.adjoint.discrete`, ``engine="numba"``), or by reverse-mode automatic
differentiation of the JAX model (``engine="jax"``, its check; 5 to 15 times slower on a CPU).
The objective itself (a function of the outputs) is differentiated by JAX either way.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from adrswarm.adjoint.controls import Controls
from adrswarm.adjoint.discrete import DiscreteAdjoint
from adrswarm.adjoint.flux import FluxModel, jax_module

__all__ = ["Trajectory", "GradientObjective", "as_gradient_objective", "Gradient", "ENGINES"]

#: How the gradient is computed: "numba", the hand-written discrete adjoint
#: (:mod:`adrswarm.adjoint.discrete`); "jax", reverse-mode automatic differentiation of the JAX
#: model (its check). Both differentiate the same discrete model.
ENGINES = ("numba", "jax")

_MASS = re.compile(r"^mass\[([^\]]*)\]$")


class Trajectory:
    """What an objective reads: ``masses`` [n_out, ns] (JAX) at ``times`` [n_out] and, when the
    objective asked for them, ``fields`` [n_out, ns, NZ, NY, NX] on the model's fine grid."""

    def __init__(self, masses, times, species, fields=None, cell_volume=1.0):
        self.masses, self.times, self.species = masses, np.asarray(times), tuple(species)
        self.fields, self.cell_volume = fields, cell_volume

    def index(self, t: float | None) -> int:
        """The output index of time ``t`` (None: the last), as :func:`adrswarm.metrics.time_index`."""
        if t is None:
            return len(self.times) - 1
        i = int(np.argmin(np.abs(self.times - t)))
        scale = max(float(np.ptp(self.times)), abs(float(t)), 1.0)
        if abs(self.times[i] - t) > 1e-6 * scale:
            raise ValueError(f"time={t} is not an output time (outputs span [{self.times[0]:g}, {self.times[-1]:g}])")
        return i

    def _rows(self, species) -> list[int]:
        names = [species] if isinstance(species, str) else list(species)
        missing = [s for s in names if s not in self.species]
        if missing:
            raise ValueError(f"species {missing} not in the scenario (it has {list(self.species)})")
        return [self.species.index(s) for s in names]

    def mass(self, species, t: float | None = None):
        """Summed mass of ``species`` at output time ``t`` [mass] (a JAX scalar)."""
        return self.masses[self.index(t)][np.array(self._rows(species))].sum()

    def concentration(self, species, t: float | None = None):
        """Summed concentration of ``species`` on the fine grid at ``t`` [NZ, NY, NX]; the objective
        must be a :class:`GradientObjective` with ``fields=True``."""
        if self.fields is None:
            raise ValueError("this objective did not ask for fields: GradientObjective(..., fields=True)")
        return self.fields[self.index(t)][np.array(self._rows(species))].sum(axis=0)


@dataclass(frozen=True)
class GradientObjective:
    """A differentiable objective: ``func(trajectory) -> JAX scalar``; ``sense`` "max" or "min";
    ``fields`` whether it reads concentrations (they are then kept at every output time)."""

    name: str
    func: Callable
    sense: str = "max"
    fields: bool = False

    def __post_init__(self):
        if self.sense not in ("max", "min"):
            raise ValueError(f"objective {self.name}: sense must be 'max' or 'min', got {self.sense!r}")

    def signed(self, value):
        return -value if self.sense == "max" else value


def _pollination(kind: str, t):
    def f(tr: Trajectory):
        m0 = tr.mass(("U1", "U2", "P1", "P2"), t)
        if kind == "poll":
            return tr.mass(("P1", "P2"), t) / m0
        if kind == "waste":
            return tr.mass("W", t) / m0
        return tr.mass(("P1", "P2"), t) / tr.mass("W", t)

    return f


def as_gradient_objective(objective, scenario=None) -> GradientObjective:
    """A :class:`GradientObjective` from text (``"ratio@6.2"``), a built-in
    :class:`~adrswarm.design.objectives.Objective` (read by its name) or a GradientObjective."""
    if isinstance(objective, GradientObjective):
        return objective
    from adrswarm.design.objectives import Objective, parse_objective

    obj = objective if isinstance(objective, Objective) else parse_objective(str(objective))
    base, _, t_text = obj.name.partition("@")
    t = float(t_text) if t_text else None
    table = {"eta_poll": "poll", "pollinated": "poll", "eta_waste": "waste", "ratio": "ratio"}
    if base in table:
        return GradientObjective(obj.name, _pollination(table[base], t), obj.sense)
    if (match := _MASS.match(base)) is not None:
        names = tuple(n.strip() for n in match.group(1).split("+"))
        return GradientObjective(obj.name, lambda tr: tr.mass(names, t), obj.sense)
    if base == "robots_lost":
        robots = None if scenario is None else tuple(scenario.mobile_species)

        def lost(tr):
            names = robots if robots is not None else tuple(s for s in tr.species)
            return 1.0 - tr.mass(names, t) / tr.mass(names, 0.0)

        return GradientObjective(obj.name, lost, obj.sense)
    raise ValueError(
        f"objective {obj.name!r} has no differentiable form: use a built-in (eta_poll, eta_waste, ratio, "
        "pollinated, robots_lost, mass[...]) or a GradientObjective written with jax.numpy"
    )


class Gradient:
    """Value and gradient of ``objectives`` (one, or several for constraints) of the macro model
    with respect to the control vector of ``controls``; ``fv``, ``chunk``: as :class:`FluxModel`;
    ``engine``: one of :data:`ENGINES`.

    Values are the objectives themselves (not signed). The first call compiles (numba: once per
    installation, cached on disk; JAX: once per problem, tens of seconds); later calls reuse it.
    """

    def __init__(
        self,
        scenario,
        controls: Controls,
        objectives,
        *,
        fv: dict | None = None,
        chunk=None,
        checkpoint: bool | None = None,
        engine: str = "numba",
    ):
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
        self.engine = engine
        many = isinstance(objectives, Sequence) and not isinstance(objectives, str)
        items = list(objectives) if many else [objectives]
        self.objectives = [as_gradient_objective(o, scenario) for o in items]
        self.model = FluxModel(scenario, controls, fv=fv, chunk=chunk, checkpoint=checkpoint)
        self.controls = self.model.controls
        probe = Trajectory(
            np.ones((len(self.model.times), len(self.model.species))), self.model.times, self.model.species
        )
        for o in self.objectives:  # read each once: unknown species or times fail before any work
            if not o.fields:
                o.func(probe)
        self._fns: dict = {}
        self._fields_at = tuple(range(len(self.model.times))) if any(o.fields for o in self.objectives) else ()
        self.adjoint = DiscreteAdjoint(self.model) if engine == "numba" else None

    def _output_values(self):
        """(masses, fields) -> every objective, in JAX."""
        _, jnp = jax_module()
        times, species, volume = self.model.times, self.model.species, self.model.volume

        def values(masses, fields):
            tr = Trajectory(masses, times, species, fields, volume)
            return jnp.stack([jnp.asarray(o.func(tr), dtype=jnp.float64) for o in self.objectives])

        return values

    def _numba(self, p, rows):
        """The numba engine: every objective and the gradients of those in ``rows``."""
        jax, jnp = jax_module()
        if "outputs" not in self._fns:
            values = self._output_values()
            self._fns["outputs"] = (
                jax.jit(values),
                jax.jit(lambda m, f: (values(m, f), jax.jacrev(values, argnums=(0, 1))(m, f))),
            )
        value_of, with_jac = self._fns["outputs"]
        masses, fields, tape = self.adjoint.run(p, self._fields_at, tape=bool(rows))
        f = None if fields is None else jnp.asarray(fields)
        if not rows:
            return np.asarray(value_of(jnp.asarray(masses), f)), None
        v, (dm, df) = with_jac(jnp.asarray(masses), f)
        grads = [
            self.adjoint.gradient(tape, np.asarray(dm[i]), None if df is None else np.asarray(df[i]), self._fields_at)
            for i in rows
        ]
        return np.asarray(v), np.stack(grads)

    def _values(self):
        jax, jnp = jax_module()
        fields_at = tuple(range(len(self.model.times))) if any(o.fields for o in self.objectives) else ()
        run = self.model.function(fields_at)
        times, species, volume = self.model.times, self.model.species, self.model.volume

        def values(p):
            masses, fields = run(p)
            tr = Trajectory(masses, times, species, fields, volume)
            return jnp.stack([jnp.asarray(o.func(tr), dtype=jnp.float64) for o in self.objectives])

        return values

    def _get(self, kind):
        if kind not in self._fns:
            jax, _ = jax_module()
            values = self._values()
            if kind == "value":
                self._fns[kind] = jax.jit(values)
            elif kind == "grad":
                self._fns[kind] = jax.jit(jax.value_and_grad(lambda p: values(p)[0]))
            else:  # all values and their Jacobian, by one forward and one backward pass per objective

                def vj(p):
                    v, pullback = jax.vjp(values, p)
                    rows = [pullback(np.eye(len(self.objectives))[i])[0] for i in range(len(self.objectives))]
                    return v, jax.numpy.stack(rows)

                self._fns[kind] = jax.jit(vj)
        return self._fns[kind]

    def _p(self, p):
        _, jnp = jax_module()
        p = self.controls.vector() if p is None else np.asarray(p, dtype=np.float64)
        if p.shape != (self.controls.size,):
            raise ValueError(f"the control vector must have shape ({self.controls.size},), got {p.shape}")
        return jnp.asarray(p)

    def value(self, p=None) -> float | np.ndarray:
        """The objective (a float), or every objective (an array) when several were given."""
        if self.engine == "numba":
            v, _ = self._numba(np.asarray(self._p(p)), ())
        else:
            v = np.asarray(self._get("value")(self._p(p)))
        return float(v[0]) if len(self.objectives) == 1 else v

    def value_and_grad(self, p=None) -> tuple[float, np.ndarray]:
        """The first objective and its gradient [controls.size]."""
        if self.engine == "numba":
            v, g = self._numba(np.asarray(self._p(p)), (0,))
            return float(v[0]), g[0]
        v, g = self._get("grad")(self._p(p))
        return float(v), np.asarray(g)

    def values_and_jacobian(self, p=None) -> tuple[np.ndarray, np.ndarray]:
        """Every objective [n] and the Jacobian [n, controls.size]."""
        if self.engine == "numba":
            return self._numba(np.asarray(self._p(p)), tuple(range(len(self.objectives))))
        v, J = self._get("jac")(self._p(p))
        return np.asarray(v), np.asarray(J)
